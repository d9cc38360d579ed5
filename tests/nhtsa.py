# SPDX-License-Identifier: BSD-3-Clause
"""Where NHTSA test 10146 is read from: ``CRASHLPM_NHTSA_10146``, else the copy in ``tests/data`` (public domain)."""

from __future__ import annotations

import os
from pathlib import Path

DATA = Path(os.environ.get("CRASHLPM_NHTSA_10146") or Path(__file__).resolve().parent / "data" / "nhtsa-10146")
