# SPDX-License-Identifier: BSD-3-Clause
"""crashlpm HTTP service: scenario API, worker pool and durable result store."""
