"""The VI-HN baseline."""
