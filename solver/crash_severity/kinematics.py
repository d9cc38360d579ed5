# SPDX-License-Identifier: BSD-3-Clause
"""Kinematics of a crash pulse: a simulated body's forward pulse, and the exact velocity and displacement of a
piecewise-linear acceleration from t = 0."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..signal import checked_array
from .interpolant import quadratic_roots

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


def forward_pulse(acceleration: ArrayLike, velocity: ArrayLike) -> tuple[Array, float]:
    """A simulated body's forward acceleration and impact speed, the inputs of :func:`severity`.

    The solver's kinematics are positive rearward (the direction of the applied force); a crash pulse is
    the forward acceleration ``-acceleration``, and the speed toward the obstacle is ``-velocity[0]``.

    Parameters
    ----------
    acceleration : array_like, shape (n,)
        Body acceleration [m/s^2], positive rearward.
    velocity : array_like, shape (n,) or scalar
        Body velocity [m/s], positive rearward (only its first value is used).

    Returns
    -------
    a_forward : ndarray, shape (n,)
        Forward acceleration [m/s^2].
    impact_speed : float
        [m/s].

    Examples
    --------
    >>> a, v0 = forward_pulse([0.0, 300.0], [-15.6, -15.57])
    >>> a.tolist(), v0
    ([-0.0, -300.0], 15.6)
    """
    acc = checked_array("acceleration", acceleration)
    try:
        vel = np.atleast_1d(np.asarray(velocity, dtype=float))
    except (TypeError, ValueError) as exc:
        raise ValueError("velocity must be a number or a 1-D array of numbers") from exc
    vel = checked_array("velocity", vel)
    if vel.size == 0:
        raise ValueError("velocity must not be empty")
    if vel.size not in (1, acc.size):
        raise ValueError(f"velocity must be a scalar or have the length of acceleration ({acc.size}), got {vel.size}")
    return -acc, float(-vel[0])


def from_zero(t: Array, x: Array) -> tuple[Array, Array]:
    """The record from ``t = 0`` on, with the interpolated sample at 0 inserted when it is not a sample."""
    k = int(np.searchsorted(t, 0.0, side="left"))
    if t[k] == 0.0:
        return t[k:], x[k:]
    x0 = x[k - 1] + (x[k] - x[k - 1]) * (0.0 - t[k - 1]) / (t[k] - t[k - 1])
    return np.concatenate(([0.0], t[k:])), np.concatenate(([x0], x[k:]))


@dataclass
class Kinematics:
    """Exact piecewise-quadratic velocity and piecewise-cubic displacement of a piecewise-linear ``a``."""

    t: Array
    a: Array
    v: Array
    x: Array

    def __post_init__(self) -> None:
        self.h = np.diff(self.t)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.beta = np.where(self.h > 0, np.diff(self.a) / self.h, 0.0)

    def v_at(self, k: IntArray, s: Array) -> Array:
        """Velocity at offsets ``s`` into cells ``k``."""
        return self.v[k] + self.a[k] * s + 0.5 * self.beta[k] * s * s

    def x_at(self, k: IntArray, s: Array) -> Array:
        """Displacement at offsets ``s`` into cells ``k``."""
        return self.x[k] + self.v[k] * s + 0.5 * self.a[k] * s * s + self.beta[k] * s**3 / 6

    def a_zeros(self) -> tuple[IntArray, Array]:
        """Cells and offsets where ``a`` crosses zero strictly inside (the interior extrema of ``v``)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -self.a[:-1] / self.beta
        ok = (self.beta != 0) & (s > 0) & (s < self.h)
        k = np.flatnonzero(ok)
        return k, s[k]

    def v_zeros(self) -> tuple[IntArray, Array]:
        """Cells and offsets of every root of ``v`` in ``[0, h]``."""
        r1, r2 = quadratic_roots(0.5 * self.beta, self.a[:-1], self.v[:-1])
        ks, ss = [], []
        for r in (r1, r2):
            ok = np.isfinite(r) & (r >= 0) & (r <= self.h) & (self.h > 0)
            ks.append(np.flatnonzero(ok))
            ss.append(r[ok])
        return np.concatenate(ks), np.concatenate(ss)

    def v_min(self, after: float = -np.inf) -> tuple[float, float]:
        """Exact minimum of ``v`` over ``t >= after`` and the earliest time of it."""
        k, s = self.a_zeros()
        times = np.concatenate((self.t, self.t[k] + s))
        vals = np.concatenate((self.v, self.v_at(k, s)))
        ok = times >= after
        times, vals = times[ok], vals[ok]
        if times.size == 0:
            return math.inf, after
        order = np.lexsort((times, vals))
        return float(vals[order[0]]), float(times[order[0]])

    def first_zero(self, tol: float) -> float | None:
        """First time ``v`` reaches 0 (``v <= tol`` at a sample or inside a cell), the exact root."""
        if self.v[0] <= tol:
            return float(self.t[0])
        k, s = self.a_zeros()
        cell_min = np.minimum(self.v[:-1], self.v[1:])
        np.minimum.at(cell_min, k, self.v_at(k, s))
        hit = np.flatnonzero(cell_min <= tol)
        if hit.size == 0:
            return None
        c = int(hit[0])
        ki = np.array([c])
        r1, r2 = quadratic_roots(0.5 * self.beta[ki], self.a[ki], self.v[ki])
        roots = [float(r[0]) for r in (r1, r2) if np.isfinite(r[0]) and -1e-12 * self.h[c] <= r[0] <= self.h[c]]
        if roots:
            return float(self.t[c] + max(min(roots), 0.0))
        # within tol of zero without a root: where v is smallest in the cell
        inside = s[k == c]
        if inside.size and float(self.v_at(ki, inside[:1])[0]) < self.v[c + 1]:
            return float(self.t[c] + inside[0])
        return float(self.t[c + 1])

    def x_max(self) -> tuple[float, float]:
        """Exact maximum of ``x`` and the earliest time at which it is reached (to 1e-12 relative)."""
        k, s = self.v_zeros()
        times = np.concatenate((self.t, self.t[k] + s))
        vals = np.concatenate((self.x, self.x_at(k, s)))
        top = float(vals.max())
        near = vals >= top - 1e-12 * float(np.abs(vals).max())
        return top, float(times[near].min())
