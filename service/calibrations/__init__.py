# SPDX-License-Identifier: BSD-3-Clause
"""Calibrations: fitting scenario parameters to a stored pulse."""
