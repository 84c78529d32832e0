"""The RNN-HN baseline."""
