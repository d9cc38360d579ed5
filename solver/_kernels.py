"""Compiled search loop of the batch evaluator (numba, compiled once at import and cached on disk)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

_NEGLIGIBLE = 1e-15  # relative to a channel's envelope: below rounding

_c2 = types.complex128[:, ::1]
_c3 = types.complex128[:, :, ::1]
_f1 = types.float64[::1]
_f2 = types.float64[:, ::1]
_f3 = types.float64[:, :, ::1]
_b1 = types.boolean[::1]
_b2 = types.boolean[:, ::1]


@njit(types.complex128(types.complex128), cache=True, nogil=True, error_model="numpy")
def _exp(z):  # pragma: no cover - compiled
    """e**z; by its series where abs(z) < 1/256 (seven terms leave 3e-21)."""
    if abs(z.real) + abs(z.imag) < 0.00390625:
        return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6 + z * (1.0 / 24 + z * (1.0 / 120 + z * (1.0 / 720))))))
    return np.exp(z)


@njit(types.float64(types.int64, types.complex128[::1], types.complex128[::1], types.complex128[::1],
                    types.float64, types.float64, types.float64, types.float64, types.float64, types.float64,
                    types.float64, types.float64, types.float64, types.float64[::1]),
      cache=True, nogil=True, error_model="numpy")
def _newton(K, mu, cd, cv, sgn, width, gl, gr, hl, hr, tl, d0, d1, vals):  # pragma: no cover - compiled
    """Safeguarded Newton on a bracket's derivative; ``vals`` gets (local time, value).

    ``cd`` and ``cv`` are the derivative's and the value's coefficients at the bracket's start, so that
    ``d(tau) = Re(sum cd e^{mu tau}) + d0 + d1 (tl + tau)``; ``sgn d`` is ``gl`` > 0 at the start and
    ``gr`` <= 0 at ``width``, with slopes ``hl`` and ``hr``. The first guess is the root of the cubic
    that matches those four numbers.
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
    tol = 1e-9 * width  # Newton's last step: the time is then good to about tol**2 / width
    for _it in range(60):
        g = 0.0
        dg = 0.0
        for k in range(K):
            ce = cd[k] * np.exp(mu[k] * tau)
            g += ce.real
            dg += (ce * mu[k]).real
        g = sgn * (g + d0 + d1 * (tl + tau))
        dg = sgn * (dg + d1)
        if g > 0:
            lo = tau
        else:
            hi = tau
        step = 0.0 if g == 0 else g / dg
        new = tau - step
        conv = abs(step) <= tol
        if not conv and (not math.isfinite(new) or new <= lo or new >= hi):
            new = 0.5 * (lo + hi)
        done = conv or hi - lo <= tol
        tau = new
        if done:
            break
    v = 0.0
    for k in range(K):
        v += (cv[k] * np.exp(mu[k] * tau)).real
    vals[0] = tau
    vals[1] = v
    return tau


@njit(types.void(_c2, _c3, _f2, _f2, _f2, _f2, _f1, _f1, _b2, _f1, types.int64, _f3, _f3, _b1),
      cache=True, nogil=True, error_model="numpy")
def search(mu, coef, cst, lin, bounds, steps, start, length, want, first, uniform, bv, bt, skip):  # pragma: no cover
    """Raise the running extrema ``bv``/``bt`` (sign, scenario, channel) with one piece of each scenario.

    A channel's value in the piece is ``Re(sum_k coef[s, c, k] e^{mu[s, k] t}) + cst[s, c] + lin[s, c] t``
    for local time t in [0, length]; rows ``nch + c`` hold its derivative. The derivative is sampled on
    the piecewise-uniform grid given by ``bounds`` and ``steps`` (segments of equal steps), preceded by
    0, the points ``first`` (fractions 2**-k of the first step) and ``uniform - 1`` equal steps of it.
    The piece's ends and the samples beside every sign change count as candidates; a bracket whose
    bound (best end sample plus width times the larger end slope) can beat the channel's best by more
    than rounding is refined by safeguarded Newton. ``bv`` holds ``sign * value`` (sign 0 is the
    maximum, 1 the minimum) at ``bt``, the piece's absolute time ``start + t``; scenarios with ``skip``
    are left alone.
    """
    S, Kmax = mu.shape
    nch = coef.shape[1] // 2
    J = steps.shape[1]
    n_oct = first.shape[0]
    F = 1 + n_oct + uniform - 1
    mmax = 0
    for s in range(S):
        tot = 0.0
        for j in range(J):
            tot += steps[s, j]
        mmax = max(mmax, int(tot) + 1)
    size = F + mmax
    er = np.empty((size, Kmax))
    ei = np.empty((size, Kmax))
    times = np.empty(size)
    cdr = np.empty((Kmax, nch))
    cdi = np.empty((Kmax, nch))
    yd = np.empty((size, nch))
    env = np.empty(nch)
    br_k = np.empty(size * nch, np.int64)
    br_c = np.empty(size * nch, np.int64)
    br_s = np.empty(size * nch, np.int64)
    ratio = np.empty(Kmax, np.complex128)
    cur = np.empty(Kmax, np.complex128)
    cdv = np.empty(Kmax, np.complex128)
    cvv = np.empty(Kmax, np.complex128)
    muv = np.empty(Kmax, np.complex128)
    vals = np.empty(2)
    for s in range(S):
        if skip[s]:
            continue
        t0 = start[s]
        K = 0  # exponents in use: the rest of the row is padding with zero coefficients
        for k in range(Kmax):
            for c in range(2 * nch):
                if coef[s, c, k] != 0:
                    K = k + 1
                    break
        for k in range(K):
            muv[k] = mu[s, k]
            for c in range(nch):
                cdr[k, c] = coef[s, nch + c, k].real
                cdi[k, c] = -coef[s, nch + c, k].imag
        for c in range(nch):
            a = abs(cst[s, c]) + abs(lin[s, c]) * length[s]
            for k in range(K):
                a += abs(coef[s, c, k])
            env[c] = a
        # grid: the first step's own points, then the segments
        d_first = 0.0
        for j in range(J):
            if steps[s, j] > 0:
                d_first = (bounds[s, j + 1] - bounds[s, j]) / steps[s, j]
                break
        # at 0, at the octaves toward 0 (series where the exponent is small) and uniform (by products)
        for k in range(K):
            er[0, k] = 1.0
            ei[0, k] = 0.0
        times[0] = 0.0
        for i in range(1, n_oct + 1):
            t = d_first * first[i - 1]
            times[i] = t
            for k in range(K):
                e = _exp(muv[k] * t)
                er[i, k] = e.real
                ei[i, k] = e.imag
        for k in range(K):
            ratio[k] = _exp(muv[k] * (d_first / uniform))
            cur[k] = 1.0
        for i in range(n_oct + 1, F):
            times[i] = d_first * ((i - n_oct) / uniform)
            for k in range(K):
                cur[k] = cur[k] * ratio[k]
                er[i, k] = cur[k].real
                ei[i, k] = cur[k].imag
        m = F
        times[m] = 0.0
        for k in range(K):
            cur[k] = 1.0
            er[m, k] = 1.0
            ei[m, k] = 0.0
        t = 0.0
        for j in range(J):
            n = int(steps[s, j])
            if n == 0:
                continue
            ds = (bounds[s, j + 1] - bounds[s, j]) / steps[s, j]
            for k in range(K):
                ratio[k] = np.exp(muv[k] * ds)
            for _i in range(n):
                m += 1
                t += ds
                times[m] = t
                for k in range(K):
                    cur[k] = cur[k] * ratio[k]
                    er[m, k] = cur[k].real
                    ei[m, k] = cur[k].imag
        last = m
        # the piece's ends
        for c in range(nch):
            vf = cst[s, c]
            vl = cst[s, c] + lin[s, c] * times[last]
            sf = 0.0
            sl = 0.0
            for k in range(K):
                sf += coef[s, c, k].real
                sl += coef[s, c, k].real * er[last, k] - coef[s, c, k].imag * ei[last, k]
            vf += sf
            vl += sl
            for g in range(2):
                sgn = 1.0 if g == 0 else -1.0
                if sgn * vl > sgn * vf:
                    vb, tb = sgn * vl, t0 + times[last]
                else:
                    vb, tb = sgn * vf, t0
                if vb > bv[g, s, c]:
                    bv[g, s, c] = vb
                    bt[g, s, c] = tb
        # derivative on the grid; brackets are sign changes over a positive width
        nb = 0
        for i in range(last + 1):
            ti = times[i]
            row = yd[i]
            for c in range(nch):
                row[c] = cst[s, nch + c] + lin[s, nch + c] * ti
            for k in range(K):
                xr = er[i, k]
                xi = ei[i, k]
                for c in range(nch):
                    row[c] += cdr[k, c] * xr + cdi[k, c] * xi
            if i > 0 and ti > times[i - 1]:
                for c in range(nch):
                    if (yd[i - 1, c] <= 0) != (row[c] <= 0):
                        g = 0 if yd[i - 1, c] > 0 else 1
                        if want[c, g]:
                            br_k[nb] = i - 1
                            br_c[nb] = c
                            br_s[nb] = g
                            nb += 1
        if nb == 0:
            continue
        # the samples beside each bracket first, so that refinement only runs where it can win
        for b in range(nb):
            i, c, g = br_k[b], br_c[b], br_s[b]
            sgn = 1.0 if g == 0 else -1.0
            vl = cst[s, c] + lin[s, c] * times[i]
            vr = cst[s, c] + lin[s, c] * times[i + 1]
            for k in range(K):
                cr, ci = coef[s, c, k].real, coef[s, c, k].imag
                vl += cr * er[i, k] - ci * ei[i, k]
                vr += cr * er[i + 1, k] - ci * ei[i + 1, k]
            vl *= sgn
            vr *= sgn
            vs = max(vl, vr)
            if vs > bv[g, s, c]:
                bv[g, s, c] = vs
                bt[g, s, c] = t0 + (times[i] if vl >= vr else times[i + 1])
        for b in range(nb):
            i, c, g = br_k[b], br_c[b], br_s[b]
            sgn = 1.0 if g == 0 else -1.0
            tl = times[i]
            wd = times[i + 1] - tl
            gl, gr = sgn * yd[i, c], sgn * yd[i + 1, c]
            if not (gl > 0 and gr <= 0):
                continue
            vl = cst[s, c] + lin[s, c] * tl
            vr = cst[s, c] + lin[s, c] * times[i + 1]
            hl = hr = lin[s, nch + c]
            for k in range(K):
                el = complex(er[i, k], ei[i, k])
                ek = complex(er[i + 1, k], ei[i + 1, k])
                cdv[k] = coef[s, nch + c, k] * el
                cvv[k] = coef[s, c, k] * el
                vl += cvv[k].real
                vr += (coef[s, c, k] * ek).real
                hl += (cdv[k] * muv[k]).real
                hr += (coef[s, nch + c, k] * ek * muv[k]).real
            bound = max(sgn * vl, sgn * vr) + wd * max(gl, -gr)
            if bound < bv[g, s, c] + _NEGLIGIBLE * env[c]:
                continue
            _newton(K, muv, cdv, cvv, sgn, wd, gl, gr, sgn * hl, sgn * hr, tl, cst[s, nch + c], lin[s, nch + c],
                    vals)
            tau = vals[0]
            v = sgn * (vals[1] + cst[s, c] + lin[s, c] * (tl + tau))
            if v > bv[g, s, c]:
                bv[g, s, c] = v
                bt[g, s, c] = t0 + tl + tau
