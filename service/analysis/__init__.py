# SPDX-License-Identifier: BSD-3-Clause
"""Analysis of a scenario's model without a simulation (modal properties)."""
