"""Calibrations: fitting scenario parameters to a stored pulse."""
