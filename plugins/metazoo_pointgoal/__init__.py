"""The point-goal task families: PEARL's and VariBAD's 2-D point robot, dense and sparse rewards."""
