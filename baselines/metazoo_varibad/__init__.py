"""The VariBAD baseline."""
