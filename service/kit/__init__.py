# SPDX-License-Identifier: BSD-3-Clause
"""What the domains share: settings, database, problems, paging, the codec, and the job runner with its pool."""
