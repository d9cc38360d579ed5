# SPDX-License-Identifier: BSD-3-Clause
"""Measured crash pulses: uploads, storage and crash-severity metrics."""
