# SPDX-License-Identifier: BSD-3-Clause
"""Presets: the named scenarios."""
