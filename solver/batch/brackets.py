# SPDX-License-Identifier: BSD-3-Clause
"""Brackets of the batch search (compiled): step flags, derivative dips, and safeguarded Newton on a bracket."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from ..extrema import cubic_turn
from .scalar import cexp, rexp


@njit(
    types.float64(types.float64[:, ::1], types.float64[:, ::1], types.int64, types.int64),
    cache=True,
    nogil=True,
    error_model="numpy",
    inline="always",
)
def row_value(C: NDArray[np.float64], ET: NDArray[np.float64], r: int, i: int) -> float:  # pragma: no cover - compiled
    """Row ``r`` of the grid product at sample ``i``, for a row left out of it."""
    acc = 0.0
    for k in range(C.shape[1]):
        acc += C[r, k] * ET[i, k]
    return acc


@njit(
    types.complex128(types.float64[:, ::1], types.int64[::1], types.int64, types.int64),
    cache=True,
    nogil=True,
    error_model="numpy",
    inline="always",
)
def exp_sample(
    ET: NDArray[np.float64], im: NDArray[np.int64], k: int, i: int
) -> complex:  # pragma: no cover - compiled
    """``e_k`` at grid sample ``i``."""
    return complex(ET[i, k], ET[i, im[k]] if im[k] >= 0 else 0.0)


# numba kernel inlined into search: a bracket's numbers as scalars, written into the flat bracket arrays
@njit(
    types.int64(
        types.int64[:, ::1],
        types.float64[:, ::1],
        types.int64,
        types.int64,
        types.int64,
        types.int64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
    inline="always",
)
def add_bracket(
    br_i: NDArray[np.int64],
    br_f: NDArray[np.float64],
    nb: int,
    i: int,
    c: int,
    g: int,
    off: float,
    w: float,
    gl: float,
    gr: float,
    hl: float,
    hr: float,
    vl: float,
    vr: float,
) -> int:  # pragma: no cover - compiled
    """Append a bracket; returns the new count."""
    br_i[nb, 0], br_i[nb, 1], br_i[nb, 2] = i, c, g
    br_f[nb, 0], br_f[nb, 1], br_f[nb, 2], br_f[nb, 3] = off, w, gl, gr
    br_f[nb, 4], br_f[nb, 5], br_f[nb, 6], br_f[nb, 7] = hl, hr, vl, vr
    return nb + 1


@njit(
    types.void(types.float64[::1], types.float64[::1], types.uint8[::1], types.int64),
    cache=True,
    nogil=True,
    error_model="numpy",
    inline="always",
)
def mark_steps(
    y: NDArray[np.float64], yp: NDArray[np.float64], flags: NDArray[np.uint8], M: int
) -> None:  # pragma: no cover - compiled
    """``flags[i]``, 0 < i < M, for the step from sample i - 1 to i: bit 0 if y changes sign (``y <= 0``),
    bit 1 if it does not but its slope ``yp`` points towards zero at i - 1 and away from it at i (y may
    dip across zero and back)."""
    for i in range(1, M):
        na = y[i - 1] <= 0
        ch = na != (y[i] <= 0)
        side = -1.0 if na else 1.0
        dp = (not ch) & (side * yp[i - 1] < 0) & (side * yp[i] > 0)
        flags[i] = np.uint8(ch) | (np.uint8(dp) << np.uint8(1))


# numba kernel inlined into search: it reads search's arrays and scalars flat
@njit(
    types.int64(
        types.int64[:, ::1],
        types.float64[:, ::1],
        types.int64,
        types.int64,
        types.int64,
        types.int64,
        types.int64,
        types.complex128[::1],
        types.complex128[:, ::1],
        types.float64[:, ::1],
        types.int64[::1],
        types.int64,
        types.float64[::1],
        types.float64[::1],
        types.float64[::1],
        types.float64[::1],
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.boolean[:, ::1],
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
    inline="always",
)
def dip_brackets(
    br_i: NDArray[np.int64],
    br_f: NDArray[np.float64],
    nb: int,
    i: int,
    c: int,
    vr: int,
    dr: int,
    hm: NDArray[np.complex128],
    hc: NDArray[np.complex128],
    ET: NDArray[np.float64],
    im: NDArray[np.int64],
    K: int,
    times: NDArray[np.float64],
    v: NDArray[np.float64],
    y: NDArray[np.float64],
    yp: NDArray[np.float64],
    vc: float,
    vl: float,
    d0: float,
    d1: float,
    envd: float,
    want: NDArray[np.bool_],
) -> int:  # pragma: no cover - compiled
    """Brackets of a derivative that dips across zero and back inside step (i, i + 1); returns the new count.

    The step's samples have the same sign and its slope points towards zero at i and away from it at
    i + 1 (``mark_steps``); the cubic through the four numbers locates the dip; if it comes within 1 % of the
    envelope ``envd`` of zero the derivative is evaluated there exactly, and where it has crossed the
    step is split in two.
    """
    ya, yb = y[i], y[i + 1]
    ypa, ypb = yp[i], yp[i + 1]
    w = times[i + 1] - times[i]
    side = 1.0 if ya > 0 else -1.0
    u, pmin = cubic_turn(ya, yb, w * ypa, w * ypb)
    if side * pmin >= 0.01 * envd:
        return nb
    tm = times[i] + u * w
    gm = d0 + d1 * tm
    gpm = d1
    vm = vc + vl * tm
    for k in range(K):
        if im[k] < 0:
            x = hm[k].real
            er = ET[i, k] * math.exp(x * (u * w))
            r = hc[dr, k].real * er
            gm += r
            gpm += r * x
            vm += hc[vr, k].real * er
        else:
            e = exp_sample(ET, im, k, i) * np.exp(hm[k] * (u * w))
            z = hc[dr, k] * e
            gm += z.real
            gpm += (z * hm[k]).real
            vm += (hc[vr, k] * e).real
    if (gm <= 0) == (ya <= 0):
        return nb
    g = 0 if ya > 0 else 1
    if want[c, g]:
        nb = add_bracket(br_i, br_f, nb, i, c, g, 0.0, u * w, ya, gm, ypa, gpm, v[i], vm)
    if want[c, 1 - g]:
        nb = add_bracket(br_i, br_f, nb, i, c, 1 - g, u * w, (1 - u) * w, gm, yb, gpm, ypb, vm, v[i + 1])
    return nb


# numba kernel: a bracket's data as scalars and flat arrays, one Newton-Halley loop with its bisection fallback
@njit(
    types.float64(
        types.int64,
        types.complex128[::1],
        types.int64[::1],
        types.complex128[::1],
        types.complex128[::1],
        types.complex128[::1],
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.float64[::1],
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def bracket_newton(
    K: int,
    mu: NDArray[np.complex128],
    im: NDArray[np.int64],
    cd: NDArray[np.complex128],
    cv: NDArray[np.complex128],
    ek: NDArray[np.complex128],
    sgn: float,
    width: float,
    tw: float,
    gl: float,
    gr: float,
    hl: float,
    hr: float,
    tl: float,
    d0: float,
    d1: float,
    vals: NDArray[np.float64],
) -> float:  # pragma: no cover - compiled
    """Safeguarded Newton on a bracket's derivative; ``vals`` gets (local time, value).

    ``cd`` and ``cv`` are the derivative's and the value's coefficients at the bracket's start, so that
    ``d(tau) = Re(sum cd e^{mu tau}) + d0 + d1 (tl + tau)``; ``sgn d`` is ``gl`` > 0 at the start and
    ``gr`` <= 0 at ``width``, with slopes ``hl`` and ``hr``. The first guess is the root of the cubic
    that matches those four numbers. ``ek`` is scratch for the exponentials: after the first iterate
    each is updated by the exponential of the small Newton step. A real exponent (``im[k] < 0``) only
    needs the real part of its coefficient, in real arithmetic. The derivative's coefficients are the
    value's times ``mu`` (to rounding), so the value's Taylor terms are the derivative's sums. A step is
    small enough for them below ``1e-3 tw``: ``tw`` is the width, or less where the bracket is wider than
    the usual search step of the live modes.
    """
    u = gl / (gl - gr)
    a, b = width * hl, width * hr
    for _it in range(3):  # Newton on the cubic Hermite interpolant, kept in [0, 1]
        u2 = u * u
        u3 = u2 * u
        p = (2 * u3 - 3 * u2 + 1) * gl + (u3 - 2 * u2 + u) * a + (3 * u2 - 2 * u3) * gr + (u3 - u2) * b
        dp = (6 * u2 - 6 * u) * (gl - gr) + (3 * u2 - 4 * u + 1) * a + (3 * u2 - 2 * u) * b
        nu = u - p / dp
        if not (nu > 0.0 and nu < 1.0):
            break
        u = nu
    tau = u * width
    if not math.isfinite(tau):
        tau = 0.5 * width
    tau = min(max(tau, 0.0), width)
    lo, hi = 0.0, width
    # the usual exit is the Halley step below; where the iterates leave the bracket, bisection ends once
    # the bracket is narrower than tol, and the value is then evaluated there exactly
    tol = 1e-6 * width
    v = 0.0
    at = math.nan
    for _it in range(60):
        g = 0.0
        dg = 0.0
        ddg = 0.0
        v = 0.0
        step_from = tau - at
        small = True
        for k in range(K):
            small = small and abs(mu[k].real * step_from) + abs(mu[k].imag * step_from) < 0.00390625
        for k in range(K):
            if im[k] < 0:
                x = mu[k].real
                e = ek[k].real * rexp(x * step_from) if small else math.exp(x * tau)
                ek[k] = e
                ce = cd[k].real * e
                g += ce
                ce = ce * x
                dg += ce
                ddg += ce * x
                v += cv[k].real * e
            else:
                ec = ek[k] * cexp(mu[k] * step_from) if small else np.exp(mu[k] * tau)
                ek[k] = ec
                cz = cd[k] * ec
                g += cz.real
                cz = cz * mu[k]
                dg += cz.real
                ddg += (cz * mu[k]).real
                v += (cv[k] * ec).real
        at = tau
        v1, v2, v3 = g, dg, ddg
        g = sgn * (g + d0 + d1 * (tl + tau))
        dg = sgn * (dg + d1)
        ddg = sgn * ddg
        if g > 0:
            lo = tau
        else:
            hi = tau
        step = 0.0 if g == 0 else g / dg
        # Halley's correction: from the cubic's first guess (good to about 1e-3 of the width on the search
        # grid) one step leaves about 1e-9 of it, and the value's Taylor series to third order 2e-14
        h = 0.5 * step * ddg / dg
        if abs(h) < 0.5:
            step = step / (1.0 - h)
        new = tau - step
        if abs(step) <= 1e-3 * tw and lo <= new <= hi:
            dt = new - tau
            v += dt * (v1 + dt * (0.5 * v2 + dt * v3 / 6.0))
            tau = new
            break
        if not math.isfinite(new) or new <= lo or new >= hi:
            new = 0.5 * (lo + hi)
        if hi - lo <= tol:
            v = 0.0
            for k in range(K):
                if im[k] < 0:
                    v += cv[k].real * ek[k].real * math.exp(mu[k].real * (new - tau))
                else:
                    v += (cv[k] * ek[k] * np.exp(mu[k] * (new - tau))).real
            tau = new
            break
        tau = new
    vals[0] = tau
    vals[1] = v
    return tau
