# SPDX-License-Identifier: BSD-3-Clause
"""CSV of sampled channels: a header row ``time,<channel>,...`` and one row per sample."""

from __future__ import annotations

import csv
import io

import numpy as np


def to_csv(t: np.ndarray, channels: dict[str, np.ndarray]) -> str:
    """Shortest round-trip floats, one row per sample."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time", *channels])
    cols = np.column_stack([t, *channels.values()]) if channels else t[:, None]
    for row in cols:
        w.writerow([repr(float(x)) for x in row])
    return buf.getvalue()
