# SPDX-License-Identifier: BSD-3-Clause
"""Simulations: the scenario schema, its map to solver parameters, jobs, metrics and histories."""
