# SPDX-License-Identifier: BSD-3-Clause
"""Plots, report pages, offline docs, unit systems and decimation of what the service computes."""
