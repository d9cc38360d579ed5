# SPDX-License-Identifier: BSD-3-Clause
"""The piecewise-linear interpolant of a sampled signal: its running integral and the real roots of quadratics."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
EPS = float(np.finfo(float).eps)


def cumulative(t: Array, a: Array) -> Array:
    """Running integral of the piecewise-linear interpolant at the samples."""
    c = np.zeros_like(a)
    np.cumsum(np.diff(t) * (a[:-1] + a[1:]) * 0.5, out=c[1:])
    return c


def quadratic_roots(qa: Array, qb: Array, qc: Array) -> tuple[Array, Array]:
    """Real roots of ``qa x^2 + qb x + qc`` (nan where none), stable; linear where ``qa == 0``."""
    with np.errstate(all="ignore"):
        disc = qb * qb - 4.0 * qa * qc
        sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
        q = -0.5 * (qb + np.copysign(sq, qb))
        linear = qa == 0.0
        r1 = np.where(linear, -qc / qb, q / qa)
        r2 = np.where(linear, np.nan, qc / q)
    return r1, r2
