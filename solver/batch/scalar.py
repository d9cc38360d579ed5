# SPDX-License-Identifier: BSD-3-Clause
"""Compiled scalar helpers of the batch kernels: complex magnitude, complex and real exponentials."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types


@njit(types.complex128(types.complex128), cache=True, nogil=True, error_model="numpy")
def cexp(z: complex) -> complex:  # pragma: no cover - compiled
    """e**z; by its series where abs(z) < 1/256 (seven terms leave 3e-21)."""
    if abs(z.real) + abs(z.imag) < 0.00390625:
        return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6 + z * (1.0 / 24 + z * (1.0 / 120 + z * (1.0 / 720))))))
    return np.exp(z)


@njit(types.float64(types.complex128), cache=True, nogil=True, error_model="numpy", inline="always")
def cabs(z: complex) -> float:  # pragma: no cover - compiled
    """``abs(z)`` without ``hypot``'s care for overflow (the search's magnitudes are far from it)."""
    return math.sqrt(z.real * z.real + z.imag * z.imag)


@njit(types.float64(types.float64), cache=True, nogil=True, error_model="numpy")
def rexp(x: float) -> float:  # pragma: no cover - compiled
    """``cexp`` of a real argument: the same series, in real arithmetic (so the same rounding)."""
    if abs(x) < 0.00390625:
        return 1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6 + x * (1.0 / 24 + x * (1.0 / 120 + x * (1.0 / 720))))))
    return math.exp(x)
