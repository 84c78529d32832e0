"""YAML defaults per (method, family), shipped inside metazoo as `metazoo.configs`."""
