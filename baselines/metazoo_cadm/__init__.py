"""The CaDM baseline."""
