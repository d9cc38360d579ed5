# SPDX-License-Identifier: BSD-3-Clause
"""The ``crashlpm`` command line."""
