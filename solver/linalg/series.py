# SPDX-License-Identifier: BSD-3-Clause
"""Taylor series of matrix exponentials: the terms ``A^k / k!`` and their sum by Horner's rule (compiled)."""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from .types import F1, F2, F3


@njit(F3(F2, types.int64), cache=True, nogil=True, error_model="numpy")
def scaled_powers(A: NDArray[np.float64], count: int) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """``A^k / k!`` for k < count, each from the previous one (the terms of ``expm(A)``'s series)."""
    n = A.shape[0]
    out = np.empty((count, n, n))
    out[0] = np.eye(n)
    for k in range(1, count):
        np.dot(out[k - 1], A, out[k])
        out[k] /= k
    return out


@njit(F1(F3, types.int64, types.float64, F1), cache=True, nogil=True, error_model="numpy")
def taylor_apply(
    ak: NDArray[np.float64], p: int, r: float, z: NDArray[np.float64]
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """``sum_k r^k ak[k] z`` for k = 0..p, by Horner's rule in ``r``."""
    Na = z.shape[0]
    out = np.dot(ak[p], z)
    for k in range(p - 1, -1, -1):
        term = np.dot(ak[k], z)
        for i in range(Na):
            out[i] = out[i] * r + term[i]
    return out
