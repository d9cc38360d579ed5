# SPDX-License-Identifier: BSD-3-Clause
"""The occupant load criterion (Kübler et al.) of a vehicle's velocity and displacement."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq

from ..signal import checked_scalar, checked_series
from .interpolant import EPS

Array = NDArray[np.float64]


@dataclass(frozen=True)
class OLC:
    """Occupant load criterion of the virtual occupant (Kübler et al.).

    Attributes
    ----------
    value : float
        The occupant's constant deceleration in the restrained phase [m/s^2].
    t1 : float
        End of the free flight [s].
    t2 : float
        Time at which the occupant's velocity meets the vehicle's [s].
    """

    value: float
    t1: float
    t2: float


def occupant_load_criterion(
    t: ArrayLike, v: ArrayLike, x: ArrayLike, *, v0: float, free_flight: float = 0.065, restrained: float = 0.235
) -> OLC | None:
    """Occupant load criterion (Kübler et al.) of a vehicle's velocity and displacement.

    A virtual occupant moves on at ``v0`` until it has moved ``free_flight`` relative to the vehicle
    (``v0 (t1 - t0) - (x(t1) - x(t0)) = free_flight``), then decelerates at the constant OLC until its
    velocity meets the vehicle's at ``t2`` after a further ``restrained`` of relative travel:
    ``(v0 + v(t2)) / 2 (t2 - t1) - (x(t2) - x(t1)) = restrained``, ``OLC = (v0 - v(t2)) / (t2 - t1)``.

    ``x`` and ``v`` are interpolated by the cubic Hermite spline of ``(x, v)``, which is exactly the
    kinematics of a piecewise-linear acceleration (the output of :func:`solver.integrate`); both times are
    roots (brentq) in the first cell where the condition is reached at a sample.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing; ``t[0]`` is the start (first contact).
    v : array_like, shape (n,)
        Vehicle velocity toward the obstacle [m/s].
    x : array_like, shape (n,)
        Vehicle displacement toward the obstacle [m].
    v0 : float
        Occupant (and vehicle) velocity at ``t[0]`` [m/s].
    free_flight, restrained : float
        Relative displacements [m] (defaults 0.065 and 0.235).

    Returns
    -------
    OLC or None
        None if the record ends before ``t1`` or ``t2``.

    Examples
    --------
    >>> from solver import integrate
    >>> t = np.linspace(0.0, 0.2, 201)
    >>> v, x = integrate(t, np.full(201, -200.0), v0=15.0)
    >>> round(occupant_load_criterion(t, v, x, v0=15.0).value, 6)
    255.319149
    """
    tt, vv = checked_series(t, v, "v")
    _, xx = checked_series(tt, x, "x")
    v_0 = checked_scalar("v0", v0)
    ff = checked_scalar("free_flight", free_flight, positive=True)
    rs = checked_scalar("restrained", restrained, positive=True)
    keep = np.concatenate(([True], np.diff(tt) > 0))
    tt, vv, xx = tt[keep], vv[keep], xx[keep]
    if tt.size < 2:
        raise ValueError("t must have at least 2 distinct times")
    spline = CubicHermiteSpline(tt, xx, vv)
    vel = spline.derivative()

    def first_root(fun: Callable[[float], float], values: Array, lo: float) -> float | None:
        hit = np.flatnonzero(values >= 0)
        if hit.size == 0:
            return None
        k = int(hit[0])
        if values[k] == 0 or k == 0:
            return float(tt[k])
        return float(brentq(fun, max(lo, float(tt[k - 1])), float(tt[k]), xtol=1e-15, rtol=4 * EPS))

    def rel1(s: float) -> float:
        return float(v_0 * (s - tt[0]) - (spline(s) - xx[0]) - ff)

    t1 = first_root(rel1, v_0 * (tt - tt[0]) - (xx - xx[0]) - ff, float(tt[0]))
    if t1 is None:
        return None
    x1 = float(spline(t1))

    def rel2(s: float) -> float:
        return float((v_0 + vel(s)) / 2 * (s - t1) - (spline(s) - x1) - rs)

    after = tt > t1
    vals = np.where(after, (v_0 + vv) / 2 * (tt - t1) - (xx - x1) - rs, -1.0)
    t2 = first_root(rel2, vals, t1)
    if t2 is None or t2 <= t1:
        return None
    return OLC(float((v_0 - vel(t2)) / (t2 - t1)), t1, t2)
