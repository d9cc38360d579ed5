# SPDX-License-Identifier: BSD-3-Clause
"""The acceleration severity index (EN 1317-1) of one vehicle axis, and standard gravity."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..signal import checked_scalar, checked_series
from .interpolant import cumulative

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Standard gravity [m/s^2].
G0 = 9.80665

#: EN 1317-1 ASI limit accelerations per vehicle axis [m/s^2].
ASI_LIMITS: dict[str, float] = {"x": 12 * G0, "y": 9 * G0, "z": 10 * G0}

#: EN 1317-1 impact severity classes: (class, largest ASI).
ASI_CLASSES: tuple[tuple[str, float], ...] = (("A", 1.0), ("B", 1.4), ("C", 1.9))

#: EN 1317-1:2010 low pass for the ASI: a four-pole phaseless Butterworth (two passes of a two-pole) [Hz].
ASI_FILTER_HZ = 13.0

ASI_METHODS = ("en1317-2010", "en1317-1998")


@dataclass(frozen=True)
class ASI:
    """Single-axis acceleration severity index.

    Attributes
    ----------
    value : float
        ``max |a_bar(t)| / limit`` [-].
    time : float
        Where the maximum is [s]: the start of the averaging window, or the sample time without averaging.
    class_ : str or None
        EN 1317-1 severity class "A" (ASI <= 1.0), "B" (<= 1.4), "C" (<= 1.9), or None above.
    """

    value: float
    time: float
    class_: str | None


def _asi_class(value: float) -> str | None:
    """The EN 1317-1 class of an ASI, None above the last."""
    for name, top in ASI_CLASSES:
        if value <= top:
            return name
    return None


def _cum_at(t: Array, a: Array, c: Array, tq: Array) -> Array:
    """Running integral of the interpolant at arbitrary times."""
    k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    s = tq - t[k]
    h = t[k + 1] - t[k]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(h > 0, s / h, 0.0)
    return c[k] + s * (2 * a[k] + (a[k + 1] - a[k]) * frac) * 0.5


def _a_in(t: Array, a: Array, k: IntArray, tq: Array) -> Array:
    """The interpolant at times ``tq`` in cells ``k``."""
    h = t[k + 1] - t[k]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(h > 0, (tq - t[k]) / h, 0.0)
    return a[k] + (a[k + 1] - a[k]) * frac


def _max_moving_average(t: Array, a: Array, delta: float) -> tuple[float, float]:
    """Exact ``max |1/delta int_s^(s+delta) a|`` over window starts ``s`` (piecewise quadratic in ``s``)."""
    c = cumulative(t, a)
    s_end = t[-1] - delta
    pts = np.concatenate((t, t - delta, [t[0], s_end]))
    pts = np.unique(pts[(pts >= t[0]) & (pts <= s_end)])
    span = max(abs(t[0]), abs(t[-1]), delta)
    pts = pts[np.concatenate(([True], np.diff(pts) > 1e-13 * span))]
    cands = [pts]
    if pts.size > 1:
        mid = 0.5 * (pts[:-1] + pts[1:])
        k1 = np.clip(np.searchsorted(t, mid, side="right") - 1, 0, t.size - 2)
        k2 = np.clip(np.searchsorted(t, mid + delta, side="right") - 1, 0, t.size - 2)
        lo, hi = pts[:-1], pts[1:]
        glo = _a_in(t, a, k2, lo + delta) - _a_in(t, a, k1, lo)
        ghi = _a_in(t, a, k2, hi + delta) - _a_in(t, a, k1, hi)
        sign = glo * ghi < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            root = lo + (hi - lo) * glo / (glo - ghi)
        cands.append(root[sign])
    s = np.concatenate(cands)
    mean = np.abs(_cum_at(t, a, c, s + delta) - _cum_at(t, a, c, s)) / delta
    m = int(np.argmax(mean))
    return float(mean[m]), float(s[m])


def acceleration_severity_index(
    t: ArrayLike, a: ArrayLike, *, limit: float = ASI_LIMITS["x"], average: float | None = 0.05
) -> ASI:
    """Single-axis acceleration severity index (EN 1317-1): ``max_t |a_bar(t)| / limit``.

    ``a_bar(s) = 1/average int_s^(s + average) a`` is the moving average of EN 1317-1:1998 (``average`` =
    50 ms), maximised exactly over window starts (it is piecewise quadratic for a piecewise-linear ``a``).
    EN 1317-1:2010 replaced the moving average by a 13 Hz four-pole phaseless Butterworth low pass on
    CFC 180 data; pass the filtered signal with ``average=None`` (as :func:`severity` does).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing.
    a : array_like, shape (n,)
        Acceleration along one vehicle axis [m/s^2].
    limit : float
        The axis' limit acceleration [m/s^2]: ``ASI_LIMITS`` ``x`` 12 g (default), ``y`` 9 g, ``z`` 10 g.
    average : float or None
        Moving-average duration [s]; None takes ``a`` as it is.

    Returns
    -------
    ASI

    Examples
    --------
    >>> r = acceleration_severity_index([0.0, 0.1], [-6 * G0, -6 * G0])
    >>> round(r.value, 12), r.class_
    (0.5, 'A')
    """
    tt, aa = checked_series(t, a, "a")
    lim = checked_scalar("limit", limit, positive=True)
    if average is None:
        k = int(np.argmax(np.abs(aa)))
        value, time = float(abs(aa[k])) / lim, float(tt[k])
    else:
        delta = checked_scalar("average", average, positive=True)
        if tt[-1] - tt[0] < delta:
            raise ValueError(f"t must span at least average = {delta:g} s, got {tt[-1] - tt[0]:g} s")
        mean, time = _max_moving_average(tt, aa, delta)
        value = mean / lim
    return ASI(value, time, _asi_class(value))
