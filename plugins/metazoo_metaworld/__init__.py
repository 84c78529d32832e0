"""Meta-World ML1 / ML10 task families."""
