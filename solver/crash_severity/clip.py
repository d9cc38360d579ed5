# SPDX-License-Identifier: BSD-3-Clause
"""Clip levels of a deceleration (the 3 ms clip), continuous and cumulative, exact for the interpolant."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..signal import checked_scalar, checked_series

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class Clip:
    """Clip levels of a deceleration: exceeded over a continuous interval, or cumulatively, of ``duration``.

    Attributes
    ----------
    continuous : float
        Highest level ``c`` with ``d >= c`` over some interval of length ``duration`` [unit of d].
    t_start : float
        Start of the first such interval at that level [s].
    cumulative : float
        Highest level exceeded for a total time of ``duration`` [unit of d].
    duration : float
        [s].
    """

    continuous: float
    t_start: float
    cumulative: float
    duration: float


@dataclass
class _Level:
    """Superlevel set ``{d >= c}`` of the interpolant: its structure for levels between two sample values."""

    full: NDArray[np.bool_]
    part: NDArray[np.bool_]
    starts_in: NDArray[np.bool_]
    cont: NDArray[np.bool_]
    h: Array
    hi: Array
    lo: Array

    def lengths(self, level: float) -> Array:
        """Covered length of each cell, linear in ``level`` for a fixed structure."""
        with np.errstate(all="ignore"):  # cells that are not partial discard their quotient (may overflow)
            frac = (self.hi - level) / (self.hi - self.lo)
            return np.where(self.full, self.h, np.where(self.part, self.h * frac, 0.0))

    def slopes(self) -> Array:
        """Rate of change of each cell's covered length with the level."""
        with np.errstate(all="ignore"):
            return np.where(self.part, -self.h / (self.hi - self.lo), 0.0)

    def run_ids(self) -> IntArray:
        """Index of the connected run of every cell (a run continues where the shared sample is >= c)."""
        return np.concatenate(([0], np.cumsum(~self.cont[:-1]))).astype(np.intp)


def _level(t: Array, d: Array, level: float) -> _Level:
    """The superlevel-set structure of ``d >= level``."""
    d0, d1 = d[:-1], d[1:]
    h = np.diff(t)
    ge0, ge1 = d0 >= level, d1 >= level
    return _Level(ge0 & ge1, (ge0 != ge1) & (h > 0), ge0, ge1, h, np.maximum(d0, d1), np.minimum(d0, d1))


def _longest(lv: _Level, ell: Array) -> float:
    """Length of the longest run of covered cells."""
    return float(np.bincount(lv.run_ids(), weights=ell).max())


def _clip_level(t: Array, d: Array, duration: float, continuous: bool) -> float:
    """Highest level whose superlevel set has (longest run / total) length >= duration, exactly."""

    def measure(lv: _Level, ell: Array) -> float:
        return _longest(lv, ell) if continuous else float(ell.sum())

    def feasible(level: float) -> bool:
        lv = _level(t, d, level)
        return measure(lv, lv.lengths(level)) >= duration

    levels = np.unique(d)
    if feasible(float(levels[-1])):
        return float(levels[-1])
    lo, hi = 0, levels.size - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if feasible(float(levels[mid])):
            lo = mid
        else:
            hi = mid
    vlo, vhi = float(levels[lo]), float(levels[hi])
    # between two consecutive sample values the structure is fixed and every length is linear in the level
    lv = _level(t, d, 0.5 * (vlo + vhi))
    ell, slope = lv.lengths(vlo), lv.slopes()
    if continuous:
        ids = lv.run_ids()
        run_len, run_slope = np.bincount(ids, weights=ell), np.bincount(ids, weights=slope)
    else:
        run_len, run_slope = np.array([ell.sum()]), np.array([slope.sum()])
    best = vlo
    with np.errstate(divide="ignore", invalid="ignore"):
        cand = np.where(run_slope < 0, vlo + (run_len - duration) / -run_slope, vhi)
    cand = np.where(run_len >= duration, np.minimum(cand, vhi), -np.inf)
    if cand.size:
        best = max(best, float(cand.max()))
    return best


def clip(t: ArrayLike, d: ArrayLike, *, duration: float = 0.003) -> Clip:
    """Continuous and cumulative clip levels (e.g. the 3 ms clip) of the piecewise-linear interpolant.

    The continuous clip is the highest level ``c`` such that ``d >= c`` over a continuous interval of
    length ``duration``; the cumulative clip the highest level exceeded for a total of ``duration``.
    Both are exact: the lengths of ``{d >= c}`` come from the crossing point in every cell, a binary search
    over the sample values brackets the level, and inside the bracket every length is linear in ``c``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing (a repeated time is a jump), spanning at least ``duration``.
    d : array_like, shape (n,)
        Deceleration (any unit; the levels are in it).
    duration : float
        [s] (default 3 ms).

    Returns
    -------
    Clip

    Examples
    --------
    >>> r = clip([0.0, 0.005, 0.01], [0.0, 100.0, 0.0])
    >>> round(r.continuous, 9), round(r.cumulative, 9)
    (70.0, 70.0)
    """
    tt, dd = checked_series(t, d, "d")
    dur = checked_scalar("duration", duration, positive=True)
    if tt[-1] - tt[0] < dur:
        raise ValueError(f"t must span at least duration = {dur:g} s, got {tt[-1] - tt[0]:g} s")
    cont = _clip_level(tt, dd, dur, True)
    cum = _clip_level(tt, dd, dur, False)
    lv = _level(tt, dd, cont)
    ell = lv.lengths(cont)
    ids = lv.run_ids()
    runs = np.bincount(ids, weights=ell)
    first = int(np.flatnonzero(ids == int(np.argmax(runs)))[0])
    start = float(tt[first] + (0.0 if lv.starts_in[first] else lv.h[first] - ell[first]))
    return Clip(cont, start, cum, dur)
