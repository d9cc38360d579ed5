# SPDX-License-Identifier: BSD-3-Clause
"""Health and readiness."""
