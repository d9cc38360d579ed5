"""Measured crash pulses: uploads, storage and crash-severity metrics."""
