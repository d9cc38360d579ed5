"""Presets: the named scenarios."""
