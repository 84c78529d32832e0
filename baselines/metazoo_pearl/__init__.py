"""The PEARL baseline."""
