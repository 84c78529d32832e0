"""The Stacked baseline."""
