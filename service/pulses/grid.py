# SPDX-License-Identifier: BSD-3-Clause
"""The rule of a pulse's time grid: times never decrease, and a time appears at most twice (a jump)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def time_order_problem(t: Sequence[float] | np.ndarray) -> tuple[int, str, str] | None:
    """The first sample breaking the time order (index, code, message), or None.

    Times must not decrease; one time may appear twice, a jump of the acceleration at that instant.
    """
    steps = np.diff(np.asarray(t, dtype=float))
    back = np.flatnonzero(~(steps >= 0))
    if back.size:
        return int(back[0]) + 1, "non_monotonic", "time decreases"
    flat = steps == 0
    third = np.flatnonzero(flat[1:] & flat[:-1])
    if third.size:
        return int(third[0]) + 2, "repeated_time", "a time appears more than twice (a jump takes two samples)"
    return None
