# SPDX-License-Identifier: BSD-3-Clause
"""The head injury criterion, exact over all windows of the piecewise-linear interpolant, and its sample-window
reference."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..signal import checked_scalar, checked_series
from .interpolant import EPS, cumulative, quadratic_roots

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

_WINDOW_RTOL = 1e-12  # window lengths this close above the limit count (rounded time grids)

_UNIFORM_RTOL = 1e-9  # grids this close to uniform take HIC's fast path

_BOUND_MARGIN = 2e-8  # HIC's candidate threshold below its best sample window: covers the fast path's rounding

_MEAN_RTOL = 1e-9  # a HIC candidate's mean may exceed max |a| by this much (rounding) before it is rejected

_CHUNK = 1 << 16


@dataclass(frozen=True)
class HIC:
    """Head injury criterion of a window ``[t1, t2]``.

    Attributes
    ----------
    value : float
        ``max (t2 - t1) (mean of a over [t1, t2])^2.5`` with ``a`` in g [-]; 0 when ``a`` is zero.
    t1, t2 : float or None
        The maximising window [s] (None when ``value`` is 0).
    window : float
        The largest allowed ``t2 - t1`` [s].
    """

    value: float
    t1: float | None
    t2: float | None
    window: float


def _hic_f(i_int: Array, length: Array) -> Array:
    """HIC of windows of integral ``i_int`` and length ``length``."""
    return i_int * i_int * np.sqrt(i_int) / (length * np.sqrt(length))


def _uniform_step(t: Array) -> float | None:
    """The grid's step if it is uniform (to ``_UNIFORM_RTOL``), else None."""
    h = np.diff(t)
    dt = (t[-1] - t[0]) / (t.size - 1)
    if dt > 0 and np.all(np.abs(h - dt) <= _UNIFORM_RTOL * dt):
        return float(dt)
    return None


def _hic_refine(
    t: Array, a: Array, c: Array, wt: float, amax: float, i: IntArray, k: IntArray
) -> tuple[float, float, float]:
    """Exact maximum over the cell pairs ``(i, i + k)``: every KKT point of the window polygon in each pair.

    A candidate whose mean exceeds ``amax`` (the largest ``a``) is a rounding artefact of a near-empty window
    (its integral and length cancel differently) and is dropped: no true window mean can exceed ``amax``.
    """
    j = i + k
    h1, h2 = t[i + 1] - t[i], t[j + 1] - t[j]
    al1, al2 = a[i], a[j]
    be1, be2 = (a[i + 1] - al1) / h1, (a[j + 1] - al2) / h2
    i0, l0 = c[j] - c[i], t[j] - t[i]
    zero = np.zeros_like(h1)
    us: list[Array] = []
    ws: list[Array] = []

    def add(u: Array, w: Array) -> None:
        us.append(u)
        ws.append(w)

    def p1(u: Array) -> Array:
        return u * (al1 + 0.5 * be1 * u)

    def p2(w: Array) -> Array:
        return w * (al2 + 0.5 * be2 * w)

    for u in (zero, h1):
        for w in (zero, h2):
            add(u, w)
    with np.errstate(all="ignore"):
        # interior: a(t1) = a(t2) = c and c (t2 - t1) = 0.6 I, a quadratic in c
        for lev in quadratic_roots(
            0.7 * (be1 - be2),
            l0 * be1 * be2 + al1 * be2 - al2 * be1,
            -0.6 * (i0 * be1 * be2 + 0.5 * (al1 * al1 * be2 - al2 * al2 * be1)),
        ):
            add((lev - al1) / be1, (lev - al2) / be2)
        for u in (zero, h1):  # t1 at a cell end: a(t2) (t2 - t1) = 0.6 I
            i1, l1 = i0 - p1(u), l0 - u
            for w in quadratic_roots(0.7 * be2, 0.4 * al2 + be2 * l1, al2 * l1 - 0.6 * i1):
                add(u, w)
        for w in (zero, h2):  # t2 at a cell end: a(t1) (t2 - t1) = 0.6 I
            i2, l2 = i0 + p2(w), l0 + w
            for u in quadratic_roots(-0.7 * be1, be1 * l2 - 0.4 * al1, al1 * l2 - 0.6 * i2):
                add(u, w)
        d = wt - l0  # on the cap t2 - t1 = window: a(t1) = a(t2), and the cap's corners with the cell box
        u = (al2 + be2 * d - al1) / (be1 - be2)
        add(u, u + d)
        for u in (zero, h1):
            add(u, u + d)
        for w in (zero, h2):
            add(w - d, w)
        uu, ww = np.stack(us), np.stack(ws)
        tol1, tol2 = 1e-12 * h1, 1e-12 * h2
        ok = np.isfinite(uu) & np.isfinite(ww) & (uu >= -tol1) & (uu <= h1 + tol1) & (ww >= -tol2) & (ww <= h2 + tol2)
        uu = np.clip(np.where(ok, uu, 0.0), 0.0, h1)
        ww = np.clip(np.where(ok, ww, 0.0), 0.0, h2)
        length = l0 - uu + ww
        integral = i0 - p1(uu) + p2(ww)
        ok &= (length > 0) & (length <= wt * (1 + 4 * EPS)) & (integral > 0)
        ok &= integral <= amax * length * (1 + _MEAN_RTOL)
        f = np.where(ok, _hic_f(np.where(ok, integral, 1.0), np.where(ok, length, 1.0)), -np.inf)
    m = int(np.argmax(f))
    r, col = divmod(m, f.shape[1])
    return float(f[r, col]), float(t[i[col]] + uu[r, col]), float(t[j[col]] + ww[r, col])


def _validated_hic(t: ArrayLike, a_g: ArrayLike, window: float) -> tuple[Array, Array, float]:
    """Checked times, ``|a|`` and the window with its rounding allowance."""
    tt, aa = checked_series(t, a_g, "a_g")
    w = checked_scalar("window", window, positive=True)
    return tt, np.abs(aa), w * (1 + _WINDOW_RTOL)


# the exact search in one pass over the candidate windows: its cases (fast path, uniform grid, refinement) read
# best in order
def hic(t: ArrayLike, a_g: ArrayLike, *, window: float = 0.015) -> HIC:  # noqa: C901, PLR0912, PLR0915 (see above)
    """Head injury criterion, the exact maximum over all windows of the piecewise-linear interpolant.

    ``HIC = max (t2 - t1) (1/(t2 - t1) int_t1^t2 a dt)^2.5`` over ``t1 < t2``, ``t2 - t1 <= window``,
    with continuous ``t1, t2``. The interpolant is that of ``|a_g|``.

    Method: every window with sample endpoints (vectorised over offsets) gives a lower bound ``F0``. Each
    pair of cells (``t1`` in one, ``t2`` in another) has the upper bound ``I_max min(I_max / L_min,
    max a)^1.5``; on every pair whose bound exceeds ``F0`` the maximum is found exactly by enumerating the
    stationary points of the window polygon: interior (``a(t1) = a(t2) = 0.6 mean``), cell edges
    (``a = 0.6 mean`` at the free end), the cap (``a(t1) = a(t2)`` at ``t2 - t1 = window``) and vertices,
    each a closed-form root of a quadratic.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing (a repeated time is a jump), n >= 2.
    a_g : array_like, shape (n,)
        Acceleration in g (its magnitude is used).
    window : float
        Largest window [s] (0.015 for HIC15, 0.036 for HIC36). Window lengths up to ``window (1 + 1e-12)``
        count, so that rounded time grids do not lose their last sample.

    Returns
    -------
    HIC

    Examples
    --------
    >>> r = hic([-0.001, 0.0, 0.0, 0.005, 0.005, 0.02], [0, 0, 100, 100, 0, 0])
    >>> round(r.value, 9), r.t1, r.t2
    (500.0, 0.0, 0.005)
    """
    t, a, wt = _validated_hic(t, a_g, window)
    n = t.size
    c = cumulative(t, a)
    amax = float(a.max())
    if amax**1.5 * wt == 0.0:  # no pulse, or one whose HIC is below the smallest float
        return HIC(0.0, None, None, float(window))
    step = _uniform_step(t)
    # sample-window offsets (k <= kmax) and cell-pair offsets (k <= kcell), one offset of slack for rounding
    kmax = min(int(np.max(np.searchsorted(t, t + wt, side="right") - np.arange(n))), n - 1)
    jlast = np.minimum(np.searchsorted(t, t[1:] + wt, side="right"), n - 2)
    kcell = min(int(np.max(jlast - np.arange(n - 1))), n - 2)
    best, bi, bj = 0.0, 0, 0
    imax = np.zeros(kcell + 2)  # fast path: the largest sample-window integral per offset
    if step is not None:
        iarg = np.zeros(kcell + 2, dtype=np.intp)
        for k in range(1, kcell + 2):
            integ = c[k:] - c[:-k]
            iarg[k] = integ.argmax()
            imax[k] = integ[iarg[k]]
        lengths = np.arange(kcell + 2) * step
        sure = (lengths > 0) & (lengths <= wt * (1 - 2 * _UNIFORM_RTOL)) & (imax > 0)  # surely feasible
        if sure.any():
            fk = np.where(sure, _hic_f(np.where(sure, imax, 1.0), np.where(sure, lengths, 1.0)), 0.0)
            kb = int(fk.argmax())
            best, bi, bj = float(fk[kb]), int(iarg[kb]), int(iarg[kb]) + kb
    else:
        for k in range(1, kmax + 1):
            integ = c[k:] - c[:-k]
            length = t[k:] - t[:-k]
            ok = (length > 0) & (length <= wt) & (integ > 0)
            if ok.any():
                fk = np.where(ok, _hic_f(np.where(ok, integ, 1.0), np.where(ok, length, 1.0)), 0.0)
                m = int(fk.argmax())
                if fk[m] > best:
                    best, bi, bj = float(fk[m]), m, m + k
    if best > 0:
        best = float(_hic_f(np.asarray(c[bj] - c[bi]), np.asarray(t[bj] - t[bi])))
    f0 = best * (1 - _BOUND_MARGIN)
    cand_i: list[IntArray] = []
    cand_k: list[IntArray] = []
    h = np.diff(t)
    for k in range(0, kcell + 1):
        if step is not None:
            lmin = (k - 1) * step
            if lmin > wt:
                continue
            if lmin > 0:
                ith = (f0 * lmin**1.5) ** 0.4
                if ith / lmin > amax:
                    ith = f0 / amax**1.5
            else:
                ith = f0 / amax**1.5
            if imax[k + 1] <= ith:
                continue
            imx = c[k + 1 :] - c[: -(k + 1)]
            idx = np.flatnonzero(imx > ith)
        else:
            imx = c[k + 1 :] - c[: -(k + 1)]
            lmins = t[k : n - 1] - t[1 : n - k]
            with np.errstate(divide="ignore", invalid="ignore"):
                mean = np.where(lmins > 0, np.minimum(imx / lmins, amax), amax)
            bound = imx * mean**1.5
            idx = np.flatnonzero((bound > f0) & (lmins <= wt) & (h[: n - 1 - k] > 0) & (h[k:] > 0) & (imx > 0))
        if idx.size:
            cand_i.append(idx)
            cand_k.append(np.full(idx.size, k, dtype=np.intp))
    t1: float | None = float(t[bi]) if best > 0 else None
    t2: float | None = float(t[bj]) if best > 0 else None
    if cand_i:
        ci, ck = np.concatenate(cand_i), np.concatenate(cand_k)
        for s in range(0, ci.size, _CHUNK):
            f, r1, r2 = _hic_refine(t, a, c, wt, amax, ci[s : s + _CHUNK], ck[s : s + _CHUNK])
            if f > best:
                best, t1, t2 = f, r1, r2
    return HIC(float(best), t1, t2, float(window))


def hic_reference(t: ArrayLike, a_g: ArrayLike, *, window: float = 0.015) -> HIC:
    """HIC over windows with sample endpoints only: the direct double loop (for benchmarks and tests).

    A python loop over ``t1`` and numpy over ``t2``; the same inputs and window rule as :func:`hic`. It is
    a lower bound of :func:`hic`.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing.
    a_g : array_like, shape (n,)
        Acceleration in g (its magnitude is used).
    window : float
        Largest window [s].

    Returns
    -------
    HIC
    """
    t, a, wt = _validated_hic(t, a_g, window)
    n = t.size
    c = cumulative(t, a)
    ends = np.minimum(np.searchsorted(t, t + wt, side="right") + 1, n)
    best, t1, t2 = 0.0, None, None
    for i in range(n - 1):
        e = int(ends[i])
        length = t[i + 1 : e] - t[i]
        integ = c[i + 1 : e] - c[i]
        ok = (length > 0) & (length <= wt) & (integ > 0)
        if not ok.any():
            continue
        f = np.where(ok, _hic_f(np.where(ok, integ, 1.0), np.where(ok, length, 1.0)), 0.0)
        m = int(np.argmax(f))
        if f[m] > best:
            best, t1, t2 = float(f[m]), float(t[i]), float(t[i + 1 + m])
    return HIC(best, t1, t2, float(window))
