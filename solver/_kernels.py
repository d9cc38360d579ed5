"""Compiled search loop of the batch evaluator (numba, compiled once at import and cached on disk)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

_NEGLIGIBLE = 1e-15  # relative to a channel's envelope: below rounding
_SHORT_RAMP = 1e-2  # |lambda| times a ramp piece's length below which modal sums cancel (see modal_piece)
_SINGLE = 2.7  # radians of |mu| a search step where one mode is live (its derivative vanishes once per pi)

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


@njit(types.float64(types.complex128), cache=True, nogil=True, error_model="numpy", inline="always")
def _cabs(z):  # pragma: no cover - compiled
    """``abs(z)`` without ``hypot``'s care for overflow (the search's magnitudes are far from it)."""
    return math.sqrt(z.real * z.real + z.imag * z.imag)


@njit(types.float64(types.float64), cache=True, nogil=True, error_model="numpy")
def _rexp(x):  # pragma: no cover - compiled
    """``_exp`` of a real argument: the same series, in real arithmetic (so the same rounding)."""
    if abs(x) < 0.00390625:
        return 1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6 + x * (1.0 / 24 + x * (1.0 / 120 + x * (1.0 / 720))))))
    return math.exp(x)


@njit(types.float64(types.int64, types.complex128[::1], types.int64[::1], types.complex128[::1],
                    types.complex128[::1], types.complex128[::1], types.float64, types.float64, types.float64,
                    types.float64, types.float64, types.float64, types.float64, types.float64, types.float64,
                    types.float64, types.float64[::1]),
      cache=True, nogil=True, error_model="numpy")
def _newton(K, mu, im, cd, cv, ek, sgn, width, tw, gl, gr, hl, hr, tl, d0, d1, vals):  # pragma: no cover - compiled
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
                e = ek[k].real * _rexp(x * step_from) if small else math.exp(x * tau)
                ek[k] = e
                ce = cd[k].real * e
                g += ce
                ce = ce * x
                dg += ce
                ddg += ce * x
                v += cv[k].real * e
            else:
                ec = ek[k] * _exp(mu[k] * step_from) if small else np.exp(mu[k] * tau)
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


@njit(types.boolean(types.complex128[::1], types.float64[:, ::1], types.int64, types.int64, types.float64,
                    types.float64[::1], types.float64[::1]), cache=True, nogil=True, error_model="numpy")
def _above(mu, amp, K, nch, t, need, decay):  # pragma: no cover - compiled
    """Whether the envelope ``sum_k amp[c, k] e^{Re(mu_k) t}`` of some channel c reaches ``need[c]``."""
    for k in range(K):
        decay[k] = math.exp(mu[k].real * t)
    for c in range(nch):
        e = 0.0
        for k in range(K):
            e += amp[c, k] * decay[k]
        if e >= need[c]:
            return True
    return False


@njit(types.int64(types.complex128[::1], types.float64[:, :], types.float64, types.float64, types.float64,
                  types.float64, types.boolean, types.float64[::1], types.float64[::1], types.float64[::1]),
      cache=True, nogil=True, error_model="numpy")
def _segments(mu, amp, length, spacing, coarser, split, plain, seg_n, seg_d, work):  # pragma: no cover - compiled
    """Piecewise-uniform search steps over [0, length]; returns the number of segments in ``seg_n``/``seg_d``.

    Within each segment the step follows the fastest live time scale ``|mu|`` (not only oscillation: a
    sum of real exponentials also has extrema), ``spacing`` radians a step. A mode is live until its
    largest share of any channel (``amp``, channels by exponents) has decayed below 1e-12 of that
    channel's largest modal amplitude. Where a segment's step is over ``coarser`` times the previous
    one's (a fast mode has just died), its first step is split into ``split``: the slow motion left
    behind can turn twice within it. Not so where nothing is live, nor, where the derivatives are
    ``plain`` (no polynomial part), where a single mode is: a real one is monotone and a complex one's
    derivative vanishes once per pi / Im(mu), so there the step is ``_SINGLE`` radians (one sign change
    a step). A constant in a derivative (a ramp's velocity) would move those zeros arbitrarily close.
    ``work`` is scratch of at least ``3 K + nch`` floats.
    """
    K = mu.shape[0]
    nch = amp.shape[0]
    death = work[:K]
    cut = work[K:2 * K]
    size = work[2 * K:3 * K]
    top = work[3 * K:3 * K + nch]
    for c in range(nch):
        t = 0.0
        for k in range(K):
            t = max(t, amp[c, k])
        top[c] = max(t, 1e-300)
    for k in range(K):
        size[k] = _cabs(mu[k])
        r = 0.0
        for c in range(nch):
            r = max(r, amp[c, k] / top[c])
        life = max(math.log(max(r, 1e-300) / 1e-12), 0.0)
        rate = -mu[k].real
        if rate > 0:
            death[k] = life / rate
        else:
            death[k] = math.inf if r > 0 else 0.0
        # insertion into the sorted cut times
        x = min(death[k], length)
        j = k
        while j > 0 and cut[j - 1] > x:
            cut[j] = cut[j - 1]
            j -= 1
        cut[j] = x
    nseg = 0
    prev = 0.0
    lo = 0.0
    for j in range(K + 1):
        hi = cut[j] if j < K else length
        span = hi - lo
        if span > 0:
            om = 0.0
            live = 0
            for k in range(K):
                if death[k] > lo:
                    om = max(om, size[k])
                    live += 1
            one = live == 0 or (live == 1 and plain)
            n = max(math.ceil(span * om / (_SINGLE if one else spacing)), 1.0)
            d = span / n
            if prev > 0 and d > coarser * prev and not one:
                seg_n[nseg] = split
                seg_d[nseg] = d / split
                nseg += 1
                n -= 1
            if n > 0:
                seg_n[nseg] = n
                seg_d[nseg] = d
                nseg += 1
            prev = d
        lo = hi
    return nseg


@njit(types.float64(types.float64[:, ::1], types.float64[:, ::1], types.int64, types.int64),
      cache=True, nogil=True, error_model="numpy", inline="always")
def _value(C, ET, r, i):  # pragma: no cover - compiled
    """Row ``r`` of the grid product at sample ``i``, for a row left out of it."""
    acc = 0.0
    for k in range(C.shape[1]):
        acc += C[r, k] * ET[i, k]
    return acc


@njit(types.complex128(types.float64[:, ::1], types.int64[::1], types.int64, types.int64),
      cache=True, nogil=True, error_model="numpy",
      inline="always")
def _sample(ET, im, k, i):  # pragma: no cover - compiled
    """``e_k`` at grid sample ``i``."""
    return complex(ET[i, k], ET[i, im[k]] if im[k] >= 0 else 0.0)


@njit(types.int64(types.int64[:, ::1], types.float64[:, ::1], types.int64, types.int64, types.int64, types.int64,
                  types.float64, types.float64, types.float64, types.float64, types.float64, types.float64,
                  types.float64, types.float64), cache=True, nogil=True, error_model="numpy",
      inline="always")
def _bracket(br_i, br_f, nb, i, c, g, off, w, gl, gr, hl, hr, vl, vr):  # pragma: no cover - compiled
    """Append a bracket; returns the new count."""
    br_i[nb, 0], br_i[nb, 1], br_i[nb, 2] = i, c, g
    br_f[nb, 0], br_f[nb, 1], br_f[nb, 2], br_f[nb, 3] = off, w, gl, gr
    br_f[nb, 4], br_f[nb, 5], br_f[nb, 6], br_f[nb, 7] = hl, hr, vl, vr
    return nb + 1


@njit(types.UniTuple(types.float64, 2)(types.float64, types.float64, types.float64, types.float64),
      cache=True, nogil=True, error_model="numpy",
      inline="always")
def _cubic_turn(a, b, da, db):  # pragma: no cover - compiled
    """Turning point u in (0, 1) and value of the cubic with p(0) = a, p(1) = b, p'(0) = da, p'(1) = db.

    The slopes have opposite signs, so the quadratic p' has exactly one root in (0, 1).
    """
    c2 = 3 * (b - a) - 2 * da - db
    c3 = 2 * (a - b) + da + db
    # p'(u) = da + 2 c2 u + 3 c3 u**2; the root of the stable quadratic formula that lies in (0, 1)
    qa, qb, qc = 3 * c3, 2 * c2, da
    disc = max(qb * qb - 4 * qa * qc, 0.0)
    q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
    u = 0.5
    for r in (q / qa if qa != 0 else math.inf, qc / q if q != 0 else math.inf):
        if 0.0 < r < 1.0:
            u = r
    return u, a + u * (da + u * (c2 + u * c3))


@njit(types.void(types.float64[::1], types.float64[::1], types.uint8[::1], types.int64), cache=True, nogil=True,
      error_model="numpy", inline="always")
def _flags(y, yp, flags, M):  # pragma: no cover - compiled
    """``flags[i]``, 0 < i < M, for the step from sample i - 1 to i: bit 0 if y changes sign (``y <= 0``),
    bit 1 if it does not but its slope ``yp`` points towards zero at i - 1 and away from it at i (y may
    dip across zero and back)."""
    for i in range(1, M):
        na = y[i - 1] <= 0
        ch = na != (y[i] <= 0)
        side = -1.0 if na else 1.0
        dp = (not ch) & (side * yp[i - 1] < 0) & (side * yp[i] > 0)
        flags[i] = np.uint8(ch) | (np.uint8(dp) << np.uint8(1))


@njit(types.int64(types.int64[:, ::1], types.float64[:, ::1], types.int64, types.int64, types.int64, types.int64,
                  types.int64, types.complex128[::1], types.complex128[:, ::1], types.float64[:, ::1],
                  types.int64[::1], types.int64, types.float64[::1], types.float64[::1], types.float64[::1],
                  types.float64[::1], types.float64, types.float64, types.float64, types.float64, types.float64,
                  types.boolean[:, ::1]), cache=True, nogil=True, error_model="numpy", inline="always")
def _dip(br_i, br_f, nb, i, c, vr, dr, hm, hc, ET, im, K, times, v, y, yp, vc, vl, d0, d1, envd,
         want):  # pragma: no cover - compiled
    """Brackets of a derivative that dips across zero and back inside step (i, i + 1); returns the new count.

    The step's samples have the same sign and its slope points towards zero at i and away from it at
    i + 1 (``_flags``); the cubic through the four numbers locates the dip; if it comes within 1 % of the
    envelope ``envd`` of zero the derivative is evaluated there exactly, and where it has crossed the
    step is split in two.
    """
    ya, yb = y[i], y[i + 1]
    ypa, ypb = yp[i], yp[i + 1]
    w = times[i + 1] - times[i]
    side = 1.0 if ya > 0 else -1.0
    u, pmin = _cubic_turn(ya, yb, w * ypa, w * ypb)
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
            e = _sample(ET, im, k, i) * np.exp(hm[k] * (u * w))
            z = hc[dr, k] * e
            gm += z.real
            gpm += (z * hm[k]).real
            vm += (hc[vr, k] * e).real
    if (gm <= 0) == (ya <= 0):
        return nb
    g = 0 if ya > 0 else 1
    if want[c, g]:
        nb = _bracket(br_i, br_f, nb, i, c, g, 0.0, u * w, ya, gm, ypa, gpm, v[i], vm)
    if want[c, 1 - g]:
        nb = _bracket(br_i, br_f, nb, i, c, 1 - g, u * w, (1 - u) * w, gm, yb, gpm, ypb, vm, v[i + 1])
    return nb


@njit(types.void(_c2, _c3, _f2, _f2, types.int64[::1], types.int64[::1], types.int64[::1], _f1, _f1, _b2,
                 types.boolean, _f1, types.int64, types.int64, _f1, types.float64,
                 types.float64, types.float64, types.float64, _f3, _f3, _b1),
      cache=True, nogil=True, error_model="numpy")
def search(mu, coef, cst, lin, vrow, drow, srow, start, length, want, free, first, uniform, grid, horizon,
           spacing, coarser, split, max_search, bv, bt, bad):  # pragma: no cover - compiled
    """Raise the running extrema ``bv``/``bt`` (sign, scenario, channel) with one piece of each scenario.

    Row j of the piece is the function ``Re(sum_k coef[s, j, k] e^{mu[s, k] t}) + cst[s, j] + lin[s, j] t``
    of local time t in [0, length]; channel c's value is row ``vrow[c]``, its derivative row ``drow[c]``
    and the derivative's slope row ``srow[c]`` (channels of one body share rows). The spectrum comes in exact
    conjugate pairs with conjugate coefficients (``eigenvalues`` and ``modal_vectors`` return them so): one
    exponent of each pair is kept, its coefficient doubled. In a ``free`` piece (no load) the search ends
    where the envelope of every channel, sampled at ``length * horizon``, stays below what is already found.

    The derivative and its slope are sampled (one matrix product over the first ``grid`` rows; a row that
    is only ever a value is evaluated where it counts) at 0, at the points ``first`` (fractions 2**-k of
    the first step), at ``uniform`` equal steps of the first step, and on along piecewise-uniform segments
    (``_segments``): a channel that starts at rest can turn twice within its first step, at a time scale
    set by the load and the initial state rather than by any mode, and so can one whose piece is a single
    step. Brackets are the steps where the derivative changes sign, and
    those where it dips across zero and back (``_flags``, ``_dip``). The piece's ends and the samples
    beside every bracket count as candidates; a bracket whose bound (best end sample plus width times
    the larger end slope) can beat the channel's best by more than rounding is refined by safeguarded
    Newton. ``bv`` holds
    ``sign * value`` (sign 0 is the maximum, 1 the minimum) at ``bt``, the piece's absolute time
    ``start + t``. Scenarios already ``bad`` are left alone; those needing more than ``max_search``
    steps become ``bad``.
    """
    S, Kmax = mu.shape
    nch = vrow.shape[0]
    J = coef.shape[1]
    n_oct = first.shape[0]
    F = n_oct + uniform + 1
    H = horizon.shape[0]
    hm = np.empty(Kmax, np.complex128)
    hc = np.empty((J, Kmax), np.complex128)
    amp = np.empty((nch, Kmax))
    seg_n = np.empty(2 * Kmax + 2)
    seg_d = np.empty(2 * Kmax + 2)
    seg_w = np.empty(3 * Kmax + nch)
    env = np.empty(nch)
    need = np.empty(nch)
    rel = np.empty(Kmax)  # scratch
    cdv = np.empty(Kmax, np.complex128)
    cvv = np.empty(Kmax, np.complex128)
    vals = np.empty(2)
    im = np.empty(Kmax, np.int64)  # the column of ET holding each exponential's imaginary part; -1 for a real one
    # per-scenario work arrays, allocated once and grown to the longest grid met (not to max_search)
    mcap = F + 512
    br_i = np.empty((2 * nch * mcap, 3), np.int64)  # brackets: left grid sample, channel, sign (0 max, 1 min)
    # and its offset from that sample, width, derivative, slope and value at both ends, best end value
    br_f = np.empty((2 * nch * mcap, 9))
    flags = np.empty(8 * (mcap // 8 + 2), np.uint8)  # per sample (_flags), read eight at a time
    fw = flags.view(np.uint64)
    e_buf = np.empty((2 * Kmax + 2) * mcap)
    t_buf = np.empty(mcap)
    c_buf = np.empty(J * (2 * Kmax + 2))
    ek = np.empty(Kmax, np.complex128)
    wmag = np.empty((mcap // 8 + 2, Kmax))
    rr = np.empty(Kmax)
    ri = np.empty(Kmax)
    cr = np.empty(Kmax)
    ci = np.empty(Kmax)
    y_buf = np.empty(J * mcap)
    for s in range(S):
        if bad[s]:
            continue
        t0 = start[s]
        K = 0
        for k in range(Kmax):
            z = mu[s, k]
            if z.imag < 0:
                continue
            w = 2.0 if z.imag > 0 else 1.0
            nz = False
            for j in range(J):
                hc[j, K] = w * coef[s, j, k]
                nz = nz or hc[j, K] != 0
            if nz:
                hm[K] = z
                K += 1
        for c in range(nch):
            for k in range(K):
                amp[c, k] = _cabs(hc[vrow[c], k])
        L = length[s]
        passive = False
        if free:
            for c in range(nch):
                hi, lo = bv[0, s, c], bv[1, s, c]
                x = min(hi, lo) if want[c, 0] and want[c, 1] else (hi if want[c, 0] else lo)
                need[c] = max(x, 0.0) * (1 - 1e-12)
            # a passive model's envelope never grows (every rate >= 0): bisect for the last point above;
            # otherwise scan back from the end
            grows = False
            for k in range(K):
                grows = grows or hm[k].real > 0
            passive = not grows
            lo_i, hi_i = 0, H  # horizon[lo_i] is above (or lo_i == 0); none from hi_i on is
            while hi_i - lo_i > 1:
                i = hi_i - 1 if grows else (lo_i + hi_i) // 2
                if _above(hm, amp, K, nch, L * horizon[i], need, rel):
                    lo_i = i
                    if grows:
                        break
                else:
                    hi_i = i
            last = lo_i
            L = min(L, L * horizon[min(last + 1, H - 1)])
        for c in range(nch):
            a = abs(cst[s, vrow[c]]) + abs(lin[s, vrow[c]]) * L
            for k in range(K):
                a += amp[c, k]
            env[c] = a
        plain = True
        for c in range(nch):
            plain = plain and cst[s, drow[c]] == 0 and lin[s, drow[c]] == 0
        nseg = _segments(hm[:K], amp[:, :K], L, spacing, coarser, split, plain, seg_n, seg_d, seg_w)
        total = 0.0
        for j in range(nseg):
            total += seg_n[j]
        if total > max_search:
            bad[s] = True
            continue
        # the first step's points, then the segments' after their first step: one run of positive steps
        M = F + int(total) - 1
        if M > mcap:
            mcap = 2 * M
            br_i = np.empty((2 * nch * mcap, 3), np.int64)
            br_f = np.empty((2 * nch * mcap, 9))
            flags = np.empty(8 * (mcap // 8 + 2), np.uint8)
            fw = flags.view(np.uint64)
            e_buf = np.empty((2 * Kmax + 2) * mcap)
            t_buf = np.empty(mcap)
            y_buf = np.empty(J * mcap)
        d_first = seg_d[0]
        # a real exponent's imaginary column would be zeros: only complex ones get one (the products below
        # are then real ones, with the same rounding as complex products with zero imaginary parts)
        Ke = K
        for k in range(K):
            if hm[k].imag != 0:
                im[k] = Ke
                Ke += 1
            else:
                im[k] = -1
        # sample by sample: real parts of the exponentials, imaginary parts, then 1 and t (which carry the
        # polynomial part through the same product)
        Kc = Ke + 2
        ET = e_buf[:M * Kc].reshape((M, Kc))
        times = t_buf[:M]
        # at 0, at the octaves toward 0 (series where the exponent is small) and uniform (by products);
        # then along the segments
        times[0] = 0.0
        for i in range(1, n_oct + 1):
            times[i] = d_first * first[i - 1]
        for i in range(n_oct + 1, F):
            times[i] = d_first * ((i - n_oct) / uniform)
        m = F - 1
        t = d_first
        for j in range(nseg):
            ds = seg_d[j]
            for _i in range(int(seg_n[j]) - (1 if j == 0 else 0)):
                m += 1
                t += ds
                times[m] = t
        for i in range(M):
            ET[i, Ke] = 1.0
            ET[i, Ke + 1] = times[i]
        for k in range(K):
            z = hm[k]
            ET[0, k] = 1.0
            if im[k] < 0:
                x = z.real
                for i in range(1, n_oct + 1):
                    ET[i, k] = _rexp(x * times[i])
                r = _rexp(x * (d_first / uniform))
                c = 1.0
                for i in range(n_oct + 1, F):
                    c = c * r
                    ET[i, k] = c
                continue
            ki = im[k]
            ET[0, ki] = 0.0
            for i in range(1, n_oct + 1):
                e = _exp(z * times[i])
                ET[i, k] = e.real
                ET[i, ki] = e.imag
            rz = _exp(z * (d_first / uniform))
            cz = 1.0 + 0j
            for i in range(n_oct + 1, F):
                cz = cz * rz
                ET[i, k] = cz.real
                ET[i, ki] = cz.imag
        # along the segments, all exponentials at once (independent products: no chain of latencies); a
        # real one's products have zero imaginary parts, so the same rounding as real products
        m = F - 1
        for j in range(nseg):
            for k in range(K):
                rz = np.exp(hm[k] * seg_d[j])
                rr[k] = rz.real
                ri[k] = rz.imag
            for _i in range(int(seg_n[j])):
                if j == 0 and _i == 0:
                    for k in range(K):
                        cr[k] = rr[k]
                        ci[k] = ri[k]
                    m += 1
                    continue
                row = ET[m]
                for k in range(K):
                    a, b = cr[k], ci[k]
                    a, b = a * rr[k] - b * ri[k], a * ri[k] + b * rr[k]
                    cr[k] = a
                    ci[k] = b
                    row[k] = a
                    if im[k] >= 0:
                        row[im[k]] = b
                m += 1
        # each channel's value, its derivative and the derivative's slope on the grid (one matrix product)
        C = c_buf[:J * Kc].reshape((J, Kc))
        for r in range(J):
            for k in range(K):
                z = hc[r, k]
                C[r, k] = z.real
                if im[k] >= 0:
                    C[r, im[k]] = -z.imag
            C[r, Ke] = cst[s, r]
            C[r, Ke + 1] = lin[s, r]
        Y = y_buf[:J * M].reshape((J, M))
        np.dot(C[:grid], ET.T, Y[:grid])
        mw = (M + 7) // 8
        for i in range(M, 8 * mw):
            flags[i] = 0
        if passive:
            # each mode's magnitude at the last sample before each group of eight: in a passive free piece a
            # channel's scan ends at the first group from which its envelope cannot beat what it has found
            if mw + 1 > wmag.shape[0]:
                wmag = np.empty((2 * mw + 2, Kmax))
            for wi in range(1, mw):
                i = 8 * wi - 1
                for k in range(K):
                    re = ET[i, k]
                    wmag[wi, k] = math.sqrt(re * re + ET[i, im[k]] ** 2) if im[k] >= 0 else abs(re)
        nb = 0
        for c in range(nch):
            vr, dr = vrow[c], drow[c]
            v = Y[vr]
            y = Y[dr]
            yp = Y[srow[c]]
            lazy = vr >= grid
            if lazy:
                v[0] = _value(C, ET, vr, 0)
                v[M - 1] = _value(C, ET, vr, M - 1)
            # the piece's ends
            for g in range(2):
                sgn = 1.0 if g == 0 else -1.0
                if sgn * v[M - 1] > sgn * v[0]:
                    vb, tb = sgn * v[M - 1], t0 + times[M - 1]
                else:
                    vb, tb = sgn * v[0], t0
                if vb > bv[g, s, c]:
                    bv[g, s, c] = vb
                    bt[g, s, c] = tb
            envd = abs(cst[s, dr]) + abs(lin[s, dr]) * L
            for k in range(K):
                envd += _cabs(hc[dr, k])
            _flags(y, yp, flags, M)
            flags[0] = 0
            lim = min(bv[0, s, c] if want[c, 0] else math.inf, bv[1, s, c] if want[c, 1] else math.inf)
            floor = abs(cst[s, vr]) + abs(lin[s, vr]) * L
            for wi in range(mw):
                if passive and wi > 0 and lim > 0:
                    e = floor
                    for k in range(K):
                        e += amp[c, k] * wmag[wi, k]
                    if e < lim * (1 - 1e-12):
                        break
                    lim = min(bv[0, s, c] if want[c, 0] else math.inf, bv[1, s, c] if want[c, 1] else math.inf)
                if fw[wi] == 0:
                    continue
                for i in range(8 * wi, 8 * wi + 8):
                    f = flags[i]
                    if f == 0:
                        continue
                    if lazy:
                        v[i - 1] = _value(C, ET, vr, i - 1)
                        v[i] = _value(C, ET, vr, i)
                    if f & 1:
                        ya, yb = y[i - 1], y[i]
                        g = 0 if ya > 0 else 1
                        if not want[c, g]:
                            continue
                        # the samples beside it count at once; it is kept only if its bound can still win
                        sgn = 1.0 if g == 0 else -1.0
                        vl, vh = sgn * v[i - 1], sgn * v[i]
                        vs = max(vl, vh)
                        if vs > bv[g, s, c]:
                            bv[g, s, c] = vs
                            bt[g, s, c] = t0 + (times[i - 1] if vl >= vh else times[i])
                        w = times[i] - times[i - 1]
                        if vs + w * max(sgn * ya, -sgn * yb) >= bv[g, s, c] + _NEGLIGIBLE * env[c]:
                            nb = _bracket(br_i, br_f, nb, i - 1, c, g, 0.0, w, ya, yb, yp[i - 1], yp[i], v[i - 1],
                                          v[i])
                    else:
                        nb = _dip(br_i, br_f, nb, i - 1, c, vr, dr, hm, hc, ET, im, K, times, v, y, yp, cst[s, vr],
                                  lin[s, vr], cst[s, dr], lin[s, dr], envd, want)
        # the samples beside each bracket first, so that refinement only runs where it can win
        for b in range(nb):
            c, g = br_i[b, 1], br_i[b, 2]
            sgn = 1.0 if g == 0 else -1.0
            i = br_i[b, 0]
            off, w = br_f[b, 0], br_f[b, 1]
            vl, vr = sgn * br_f[b, 6], sgn * br_f[b, 7]
            vs = max(vl, vr)
            br_f[b, 8] = vs
            if vs > bv[g, s, c]:
                bv[g, s, c] = vs
                bt[g, s, c] = t0 + times[i] + (off if vl >= vr else off + w)
        for b in range(nb):
            i, c, g = br_i[b, 0], br_i[b, 1], br_i[b, 2]
            sgn = 1.0 if g == 0 else -1.0
            off, wd = br_f[b, 0], br_f[b, 1]
            gl, gr = sgn * br_f[b, 2], sgn * br_f[b, 3]
            if not (gl > 0 and gr <= 0) or br_f[b, 8] + wd * max(gl, -gr) < bv[g, s, c] + _NEGLIGIBLE * env[c]:
                continue
            vr, dr = vrow[c], drow[c]
            tl = times[i] + off
            for k in range(K):
                el = _sample(ET, im, k, i)
                if off > 0:
                    el = el * np.exp(hm[k] * off)
                cdv[k] = hc[dr, k] * el
                cvv[k] = hc[vr, k] * el
            # the usual search step of the modes live here (a single mode's is wider)
            om = 0.0
            for k in range(K):
                if seg_w[k] > tl:
                    om = max(om, _cabs(hm[k]))
            tw = min(wd, spacing / om) if om > 0 else wd
            _newton(K, hm, im, cdv, cvv, ek, sgn, wd, tw, gl, gr, sgn * br_f[b, 4], sgn * br_f[b, 5], tl, cst[s, dr],
                    lin[s, dr], vals)
            tau = vals[0]
            v = sgn * (vals[1] + cst[s, vr] + lin[s, vr] * (tl + tau))
            if v > bv[g, s, c]:
                bv[g, s, c] = v
                bt[g, s, c] = t0 + tl + tau


@njit(types.void(_c2, _f1, _b1), cache=True, nogil=True, error_model="numpy")
def spectrum_check(lam, scale, bad):  # pragma: no cover - compiled
    """Flag spectra with a zero or a repeated eigenvalue (a Jordan block modal sums cannot represent).

    LAPACK returns such a block split by about sqrt(eps) with a modest condition number, so the test is
    relative to ``scale = max |lam| + 1``, which is written too.
    """
    S, N = lam.shape
    for s in range(S):
        top = 0.0
        for i in range(N):
            top = max(top, _cabs(lam[s, i]))
        sc = top + 1.0
        scale[s] = sc
        for i in range(N):
            if _cabs(lam[s, i]) < 1e-7 * sc:
                bad[s] = True
            for j in range(i + 1, N):
                if _cabs(lam[s, i] - lam[s, j]) < 1e-7 * sc:
                    bad[s] = True


@njit(types.void(_c2, _f2, _f3, _f3, _c3), cache=True, nogil=True, error_model="numpy")
def modal_vectors(lam, mass, K, C, V):  # pragma: no cover - compiled
    """Unit eigenvectors of the first-order form of each scenario, from its second-order form.

    Column i of ``V`` is ``[phi; lam_i phi]`` scaled to unit norm, with ``phi`` spanning the null space of
    ``P = lam^2 diag(mass) + lam C + K`` (n x n): LU with complete pivoting leaves the vanishing pivot
    last, and back substitution with the last unknown set to 1 gives ``phi``. The second eigenvalue of a
    conjugate pair gets the conjugate vector, so that the pair's modal coefficients stay exact conjugates.
    (The left eigenvectors ``[(lam M + C) phi; M phi]`` would give ``V^-1`` without an inverse, but only
    as accurately as the vectors are biorthogonal: 4e-10 off on a stiff light body, where the inverse
    is good to 5e-14.)
    """
    S, N = lam.shape
    n = N // 2
    P = np.empty((n, n), np.complex128)
    pc = np.empty(n, np.int64)
    x = np.empty(n, np.complex128)
    for s in range(S):
        for i in range(N):
            la = lam[s, i]
            if i > 0 and la.imag < 0 and lam[s, i - 1] == la.conjugate():
                for r in range(N):
                    V[s, r, i] = V[s, r, i - 1].conjugate()
                continue
            for r in range(n):
                for c in range(n):
                    P[r, c] = la * C[s, r, c] + K[s, r, c]
                P[r, r] += la * la * mass[s, r]
            for c in range(n):
                pc[c] = c
            for k in range(n - 1):
                best, br, bc = -1.0, k, k
                for r in range(k, n):
                    for c in range(k, n):
                        a = P[r, c].real ** 2 + P[r, c].imag ** 2
                        if a > best:
                            best, br, bc = a, r, c
                if br != k:
                    for c in range(n):
                        P[k, c], P[br, c] = P[br, c], P[k, c]
                if bc != k:
                    for r in range(n):
                        P[r, k], P[r, bc] = P[r, bc], P[r, k]
                    pc[k], pc[bc] = pc[bc], pc[k]
                if best == 0:
                    continue
                inv = 1.0 / P[k, k]
                for r in range(k + 1, n):
                    f = P[r, k] * inv
                    for c in range(k + 1, n):
                        P[r, c] -= f * P[k, c]
            x[n - 1] = 1.0
            for k in range(n - 2, -1, -1):
                acc = 0j
                for c in range(k + 1, n):
                    acc += P[k, c] * x[c]
                x[k] = -acc / P[k, k] if P[k, k] != 0 else 0j
            nrm = 0.0
            for k in range(n):
                nrm += x[k].real ** 2 + x[k].imag ** 2
            nrm = 1.0 / math.sqrt(nrm * (1.0 + la.real ** 2 + la.imag ** 2))
            for k in range(n):
                ph = x[k] * nrm
                V[s, pc[k], i] = ph
                V[s, n + pc[k], i] = la * ph


@njit(types.void(_c2, _c3, _c3, _b1), cache=True, nogil=True, error_model="numpy")
def modal_inverse(lam, V, Vinv, bad):  # pragma: no cover - compiled
    """``Vinv = V^-1`` through the real form ``W = V P^-1`` (LU with partial pivoting, real arithmetic).

    ``V``'s columns come as ``modal_vectors`` writes them: a real eigenvalue's vector is real and a
    conjugate pair's second vector is the first one's conjugate, so ``W`` holds ``v`` for the first
    and ``Re v``, ``Im v`` for a pair, and the pair's rows of ``V^-1`` are ``(w_1 -+ i w_2) / 2`` from
    rows ``w_1, w_2`` of ``W^-1``. ``W`` has ``V``'s condition number. Scenarios already ``bad`` are left
    alone; an exactly singular ``W`` gives NaN (``modal_start`` then flags the scenario).
    """
    S, N = lam.shape
    W = np.empty((N, N))
    X = np.empty((N, N))
    piv = np.empty(N, np.int64)
    pair = np.empty(N, np.bool_)  # column i is the second of a conjugate pair
    for s in range(S):
        if bad[s]:
            continue
        for i in range(N):
            pair[i] = i > 0 and lam[s, i].imag < 0 and lam[s, i - 1] == lam[s, i].conjugate()
        for i in range(N):
            # a complex eigenvalue without its exact conjugate beside it has no real form (nor does search
            # represent it)
            if lam[s, i].imag != 0 and not pair[i] and not (i + 1 < N and pair[i + 1]):
                bad[s] = True
        if bad[s]:
            continue
        for r in range(N):
            for i in range(N):
                W[r, i] = V[s, r, i - 1].imag if pair[i] else V[s, r, i].real
        singular = False
        for k in range(N):
            p, best = k, abs(W[k, k])
            for r in range(k + 1, N):
                if abs(W[r, k]) > best:
                    p, best = r, abs(W[r, k])
            piv[k] = p
            if best == 0:
                singular = True
                break
            if p != k:
                for c in range(N):
                    W[k, c], W[p, c] = W[p, c], W[k, c]
            inv = 1.0 / W[k, k]
            for r in range(k + 1, N):
                f = W[r, k] * inv
                W[r, k] = f
                for c in range(k + 1, N):
                    W[r, c] -= f * W[k, c]
        if singular:
            for r in range(N):
                for c in range(N):
                    Vinv[s, r, c] = complex(math.nan, math.nan)
            continue
        # W^-1 column by column: P W = L U, so W^-1 e_j solves L U x = P e_j
        for j in range(N):
            for r in range(N):
                X[r, j] = 1.0 if r == j else 0.0
        for k in range(N):
            p = piv[k]
            if p != k:
                for j in range(N):
                    X[k, j], X[p, j] = X[p, j], X[k, j]
        for k in range(N):
            for r in range(k + 1, N):
                f = W[r, k]
                if f != 0:
                    for j in range(N):
                        X[r, j] -= f * X[k, j]
        for k in range(N - 1, -1, -1):
            inv = 1.0 / W[k, k]
            for j in range(N):
                acc = X[k, j]
                for c in range(k + 1, N):
                    acc -= W[k, c] * X[c, j]
                X[k, j] = acc * inv
        for i in range(N):
            if pair[i]:
                for c in range(N):
                    a, b = 0.5 * X[i - 1, c], 0.5 * X[i, c]
                    Vinv[s, i - 1, c] = complex(a, -b)
                    Vinv[s, i, c] = complex(a, b)
            elif not (i + 1 < N and pair[i + 1]):
                for c in range(N):
                    Vinv[s, i, c] = X[i, c]


@njit(types.void(_c3, _f3, _f2, types.float64, _c3, _c2, _b1), cache=True, nogil=True, error_model="numpy")
def modal_start(Vinv, Bn, z0, cond_limit, beta, q, bad):  # pragma: no cover - compiled
    """Modal load and initial-state coefficients ``beta = Vinv[:, n:] Bn``, ``q = Vinv z0``.

    A scenario whose Frobenius condition number ``sqrt(N) ||Vinv||_F`` (the eigenvectors have unit
    norm, so ``||V||_F = sqrt(N)``; never below the 2-norm one) is over ``cond_limit`` or not finite
    becomes ``bad``.
    """
    S, N, _ = Vinv.shape
    n, L = Bn.shape[1], Bn.shape[2]
    for s in range(S):
        fro = 0.0
        for i in range(N):
            for j in range(N):
                z = Vinv[s, i, j]
                fro += z.real * z.real + z.imag * z.imag
        cond = math.sqrt(N) * math.sqrt(fro)
        if not (cond <= cond_limit):
            bad[s] = True
        for i in range(N):
            for ld in range(L):
                acc = 0j
                for j in range(n):
                    acc += Vinv[s, i, n + j] * Bn[s, j, ld]
                beta[s, i, ld] = acc
            acc = 0j
            for j in range(N):
                acc += Vinv[s, i, j] * z0[s, j]
            q[s, i] = acc


@njit(types.void(_c2, _c3, _c3, _c3, _c2, _c2, _c3, _f2, _f2, _f1, _f1, types.boolean, types.boolean,
                 types.int64[::1], types.int64[::1], types.int64[::1], types.int64[::1], _c2, _c3, _f2, _f2, _b1),
      cache=True, nogil=True, error_model="numpy")
def modal_piece(lam, V, Vinv, beta, q, nu, g, p0, p1, length, scale, poly, advance, base, power, cst_at, lin_at,
                mu, coef, cst, lin, bad):  # pragma: no cover - compiled
    """One load piece of every scenario as exponential sums for :func:`search`, and the state at its end.

    On the piece the load is ``Re(sum_r g[:, r] e^{nu_r t}) + p0 + p1 t``; the state is
    ``z(t) = Re(V (qh e^{lam t} + qr e^{nu t} + a0 + a1 t))`` with ``q`` the modal state at its start.
    Row j of ``coef`` is state row ``base[j]`` times ``mu**power[j]`` term by term (a derivative of the
    velocity rows through ``A V = V diag(lam)``, which keeps the rounding of ``M^-1 K x + M^-1 C v`` out
    of small accelerations); ``cst``/``lin`` pick the polynomial part (``[Re V a0, Re V a1, 0]``).
    Forcing at an eigenvalue (resonance) or a polynomial load on a zero eigenvalue makes a scenario
    ``bad``, and so does a ramp on a piece shorter than ``_SHORT_RAMP / |lam|`` of a mode it loads: the
    ramp's particular solution (``P1 / lam**2``) and the modal response cancel there, and the peaks lose
    ``1e-15 / (|lam| length)**2`` of their scale. With ``advance``, ``q`` becomes the modal state at the
    piece's end.
    """
    S, N = lam.shape
    R = nu.shape[1]
    Ld = beta.shape[2]
    J = base.shape[0]
    qr = np.empty((N, R), np.complex128)
    qh = np.empty(N, np.complex128)
    a0 = np.empty(N, np.complex128)
    a1 = np.empty(N, np.complex128)
    poly_terms = np.empty(2 * N + 1)
    pw = np.empty((4, N + R), np.complex128)
    vq = np.empty((N, R), np.complex128)
    w = np.empty(N, np.complex128)
    zL = np.empty(N)
    for s in range(S):
        if bad[s]:
            continue
        sc = scale[s]
        for i in range(N):
            P0 = 0j
            P1 = 0j
            for ld in range(Ld):
                P0 += beta[s, i, ld] * p0[s, ld]
                P1 += beta[s, i, ld] * p1[s, ld]
            la = lam[s, i]
            if poly:
                if _cabs(la) < 1e-9 * sc or (P1 != 0 and _cabs(la) * length[s] < _SHORT_RAMP):
                    bad[s] = True
                a1[i] = -P1 / la
                a0[i] = -P0 / la - P1 / (la * la)
            else:
                a1[i] = 0j
                a0[i] = 0j
            tot = 0j
            for r in range(R):
                den = nu[s, r] - la
                if _cabs(den) < 1e-6 * sc:
                    bad[s] = True
                acc = 0j
                for ld in range(Ld):
                    acc += beta[s, i, ld] * g[s, ld, r]
                qr[i, r] = acc / den
                tot += qr[i, r]
            qh[i] = q[s, i] - tot - a0[i]
        if bad[s]:
            continue
        for k in range(N):
            mu[s, k] = lam[s, k]
        for r in range(R):
            mu[s, N + r] = nu[s, r]
        for b in range(N):
            z0 = 0j
            z1 = 0j
            for i in range(N):
                z0 += V[s, b, i] * a0[i]
                z1 += V[s, b, i] * a1[i]
            poly_terms[b] = z0.real
            poly_terms[N + b] = z1.real
        poly_terms[2 * N] = 0.0
        # the exponents' powers 0..3 and each state row's load terms, shared by the rows built on them
        for k in range(N):
            m = lam[s, k]
            pw[0, k] = 1.0
            pw[1, k] = m
            pw[2, k] = m * m
            pw[3, k] = m * m * m
        for r in range(R):
            m = nu[s, r]
            pw[0, N + r] = 1.0
            pw[1, N + r] = m
            pw[2, N + r] = m * m
            pw[3, N + r] = m * m * m
        for b in range(N):
            for r in range(R):
                acc = 0j
                for i in range(N):
                    acc += V[s, b, i] * qr[i, r]
                vq[b, r] = acc
        for j in range(J):
            b = base[j]
            p = power[j]
            for k in range(N):
                coef[s, j, k] = V[s, b, k] * qh[k] * pw[p, k]
            for r in range(R):
                coef[s, j, N + r] = vq[b, r] * pw[p, N + r]
            cst[s, j] = poly_terms[cst_at[j]]
            lin[s, j] = poly_terms[lin_at[j]]
        if advance:
            Lp = length[s]
            for i in range(N):
                acc = qh[i] * np.exp(lam[s, i] * Lp) + a0[i] + a1[i] * Lp
                for r in range(R):
                    acc += qr[i, r] * np.exp(nu[s, r] * Lp)
                w[i] = acc
            for b in range(N):
                acc = 0j
                for i in range(N):
                    acc += V[s, b, i] * w[i]
                zL[b] = acc.real
            for i in range(N):
                acc = 0j
                for b in range(N):
                    acc += Vinv[s, i, b] * zL[b]
                q[s, i] = acc


@njit(types.void(_f2, _f2), cache=True, nogil=True)
def doubling(step, out):  # pragma: no cover - compiled
    """Fill rows ``out[k] = out[0] @ step**k`` in O(log k) matrix products (``step`` is the transposed propagator)."""
    count = out.shape[0]
    filled = 1
    Q = step.copy()
    while filled < count:
        k = min(filled, count - filled)
        np.dot(out[:k], Q, out[filled:filled + k])
        filled += k
        if filled < count:
            Q = np.dot(Q, Q)


_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
           10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


@njit(types.float64(_f2), cache=True, nogil=True)
def _norm1(A):  # pragma: no cover - compiled
    """Largest column sum of absolute values."""
    out = 0.0
    for j in range(A.shape[1]):
        col = 0.0
        for i in range(A.shape[0]):
            col += abs(A[i, j])
        out = max(out, col)
    return out


@njit(_f2(_f2), cache=True, nogil=True)
def expm(A):  # pragma: no cover - compiled
    """Matrix exponential: Pade [13/13] with scaling and squaring (Higham 2005).

    Degree 13 after scaling to 1-norm <= theta_13 has a backward error below the unit roundoff for
    every matrix; Higham's lower degrees for small norms only save time.
    """
    n = A.shape[0]
    norm = _norm1(A)
    if not math.isfinite(norm):
        return np.full((n, n), np.nan)
    s = max(int(math.ceil(math.log2(norm / _THETA13))), 0) if norm > _THETA13 else 0
    X = A * (0.5 ** s)
    b = _PADE13
    eye = np.eye(n)
    X2 = np.dot(X, X)
    X4 = np.dot(X2, X2)
    X6 = np.dot(X4, X2)
    U = np.dot(X, np.dot(X6, b[13] * X6 + b[11] * X4 + b[9] * X2) + b[7] * X6 + b[5] * X4 + b[3] * X2 + b[1] * eye)
    V = np.dot(X6, b[12] * X6 + b[10] * X4 + b[8] * X2) + b[6] * X6 + b[4] * X4 + b[2] * X2 + b[0] * eye
    R = np.ascontiguousarray(np.linalg.solve(V - U, V + U))
    for _ in range(s):
        R = np.dot(R, R)
    return R


@njit(_f2(_f2, types.float64), cache=True, nogil=True)
def exo_exp(S, tau):  # pragma: no cover - compiled
    """``expm(S tau)`` of an exosystem: 2x2 blocks ``[[0, a], [b, 0]]`` (a ramp or a rotation), in closed form."""
    q = S.shape[0]
    out = np.zeros((q, q))
    for i in range(0, q, 2):
        a, b = S[i, i + 1], S[i + 1, i]
        if a * b < 0:
            w = math.sqrt(-a * b)
            c, s = math.cos(w * tau), math.sin(w * tau)
            out[i, i], out[i, i + 1], out[i + 1, i], out[i + 1, i + 1] = c, a * s / w, b * s / w, c
        else:
            out[i, i], out[i, i + 1], out[i + 1, i], out[i + 1, i + 1] = 1.0, a * tau, b * tau, 1.0
    return out


@njit(types.Tuple((_f2, _f1))(_f2), cache=True, nogil=True)
def balance(A):  # pragma: no cover - compiled
    """``(D^-1 A D, diag D)`` with D a diagonal of powers of two evening out row and column norms (LAPACK gebal).

    An exact similarity: the exponential of the balanced matrix, scaled back, is that of A with far
    fewer digits lost where the units of the states differ by many orders of magnitude.
    """
    n = A.shape[0]
    B = A.copy()
    d = np.ones(n)
    for _sweep in range(100):
        done = True
        for i in range(n):
            c = 0.0
            r = 0.0
            for j in range(n):
                if j != i:
                    c += B[j, i] * B[j, i]
                    r += B[i, j] * B[i, j]
            c, r = math.sqrt(c), math.sqrt(r)
            if c == 0.0 or r == 0.0:
                continue
            f = 1.0
            s = c + r
            g = r / 2.0
            while c < g and f < 1e150:
                f *= 2.0
                c *= 2.0
                r /= 2.0
                g /= 2.0
            g = c / 2.0
            while g >= r and f > 1e-150:
                f /= 2.0
                c /= 2.0
                g /= 2.0
                r *= 2.0
            if c + r >= 0.95 * s:
                continue
            d[i] *= f
            done = False
            for j in range(n):
                B[i, j] /= f
                B[j, i] *= f
        if done:
            break
    return B, d


@njit(types.boolean(_f2, types.float64[::1], types.float64[::1]), cache=True, nogil=True, error_model="numpy")
def _hqr(a, wr, wi):  # pragma: no cover - compiled
    """Eigenvalues of the upper Hessenberg matrix ``a[1:, 1:]`` (1-based, destroyed) into ``wr``/``wi`` by the
    Francis double-shift QR algorithm (Numerical Recipes ``hqr``, exceptional shifts after 10 and 20
    iterations); a complex pair is stored with its positive imaginary part first. False if an
    eigenvalue took more than 30 iterations."""
    n = a.shape[0] - 1
    anorm = 0.0
    for i in range(1, n + 1):
        for j in range(max(i - 1, 1), n + 1):
            anorm += abs(a[i, j])
    nn = n
    t = 0.0
    p = q = r = x = y = z = w = 0.0
    while nn >= 1:
        its = 0
        while True:
            l = 1  # noqa: E741
            for ll in range(nn, 1, -1):
                s = abs(a[ll - 1, ll - 1]) + abs(a[ll, ll])
                if s == 0.0:
                    s = anorm
                if abs(a[ll, ll - 1]) + s == s:
                    a[ll, ll - 1] = 0.0
                    l = ll  # noqa: E741
                    break
            x = a[nn, nn]
            if l == nn:
                wr[nn] = x + t
                wi[nn] = 0.0
                nn -= 1
                break
            y = a[nn - 1, nn - 1]
            w = a[nn, nn - 1] * a[nn - 1, nn]
            if l == nn - 1:
                p = 0.5 * (y - x)
                q = p * p + w
                z = math.sqrt(abs(q))
                x += t
                if q >= 0.0:
                    z = p + math.copysign(z, p)
                    wr[nn - 1] = wr[nn] = x + z
                    if z != 0.0:
                        wr[nn] = x - w / z
                    wi[nn - 1] = wi[nn] = 0.0
                else:
                    wr[nn - 1] = wr[nn] = x + p
                    wi[nn - 1] = z
                    wi[nn] = -z
                nn -= 2
                break
            if its == 30:
                return False
            if its == 10 or its == 20:
                t += x
                for i in range(1, nn + 1):
                    a[i, i] -= x
                s = abs(a[nn, nn - 1]) + abs(a[nn - 1, nn - 2])
                x = y = 0.75 * s
                w = -0.4375 * s * s
            its += 1
            m = nn - 2
            while m >= l:
                z = a[m, m]
                r = x - z
                s = y - z
                p = (r * s - w) / a[m + 1, m] + a[m, m + 1]
                q = a[m + 1, m + 1] - z - r - s
                r = a[m + 2, m + 1]
                s = abs(p) + abs(q) + abs(r)
                p /= s
                q /= s
                r /= s
                if m == l:
                    break
                u = abs(a[m, m - 1]) * (abs(q) + abs(r))
                v = abs(p) * (abs(a[m - 1, m - 1]) + abs(z) + abs(a[m + 1, m + 1]))
                if u + v == v:
                    break
                m -= 1
            for i in range(m + 2, nn + 1):
                a[i, i - 2] = 0.0
                if i != m + 2:
                    a[i, i - 3] = 0.0
            for k in range(m, nn):
                if k != m:
                    p = a[k, k - 1]
                    q = a[k + 1, k - 1]
                    r = 0.0
                    if k != nn - 1:
                        r = a[k + 2, k - 1]
                    x = abs(p) + abs(q) + abs(r)
                    if x != 0.0:
                        p /= x
                        q /= x
                        r /= x
                s = math.copysign(math.sqrt(p * p + q * q + r * r), p)
                if s != 0.0:
                    if k == m:
                        if l != m:
                            a[k, k - 1] = -a[k, k - 1]
                    else:
                        a[k, k - 1] = -s * x
                    p += s
                    x = p / s
                    y = q / s
                    z = r / s
                    q /= p
                    r /= p
                    for j in range(k, nn + 1):
                        p = a[k, j] + q * a[k + 1, j]
                        if k != nn - 1:
                            p += r * a[k + 2, j]
                            a[k + 2, j] -= p * z
                        a[k + 1, j] -= p * y
                        a[k, j] -= p * x
                    mmin = nn if nn < k + 3 else k + 3
                    for i in range(l, mmin + 1):
                        p = x * a[i, k] + y * a[i, k + 1]
                        if k != nn - 1:
                            p += z * a[i, k + 2]
                            a[i, k + 2] -= p * r
                        a[i, k + 1] -= p * q
                        a[i, k] -= p
            if l >= nn - 1:
                break
    return True


@njit(types.void(_f3, _c2, _b1), cache=True, nogil=True, error_model="numpy")
def eigenvalues(A, lam, bad):  # pragma: no cover - compiled
    """Eigenvalues of each ``A[s]``: balancing (``balance``), reduction to Hessenberg form by stabilised
    elementary similarities (Numerical Recipes ``elmhes``) and double-shift QR (``_hqr``); ``bad[s]`` where
    the QR iteration does not converge. For the 8 x 8 matrices of a four-body model this is about a
    third of the time of LAPACK's ``geev`` without vectors, most of which is call overhead."""
    S, N, _ = A.shape
    a = np.zeros((N + 1, N + 1))
    wr = np.zeros(N + 1)
    wi = np.zeros(N + 1)
    for s in range(S):
        B, _d = balance(np.ascontiguousarray(A[s]))
        for i in range(N):
            for j in range(N):
                a[i + 1, j + 1] = B[i, j]
        for m in range(2, N):
            x = 0.0
            i = m
            for j in range(m, N + 1):
                if abs(a[j, m - 1]) > abs(x):
                    x = a[j, m - 1]
                    i = j
            if i != m:
                for j in range(m - 1, N + 1):
                    a[i, j], a[m, j] = a[m, j], a[i, j]
                for j in range(1, N + 1):
                    a[j, i], a[j, m] = a[j, m], a[j, i]
            if x != 0.0:
                for i in range(m + 1, N + 1):
                    y = a[i, m - 1]
                    if y != 0.0:
                        y /= x
                        a[i, m - 1] = y
                        for j in range(m, N + 1):
                            a[i, j] -= y * a[m, j]
                        for j in range(1, N + 1):
                            a[j, m] += y * a[j, i]
        if not _hqr(a, wr, wi):
            bad[s] = True
        for i in range(N):
            lam[s, i] = complex(wr[i + 1], wi[i + 1])


@njit(types.Tuple((types.int64[::1], types.int64[::1], _f1))(_f2, _f2, _f1, types.float64),
      cache=True, nogil=True, error_model="numpy")
def plateau_candidates(Yd, Ydd, dt, frac):  # pragma: no cover - compiled
    """Steps where a derivative (rows of ``Yd``, slopes ``Ydd``) may dip across zero and back unseen.

    The derivative keeps its sign at both ends of the step, its slope turns toward zero and away, and
    the cubic through the two values and slopes comes within ``frac`` of the row's largest
    ``|Yd|`` of zero. Returns the rows, the steps and the cubic's turn as a fraction of the step.
    """
    R, M = Yd.shape
    rows = np.empty(64, np.int64)
    cols = np.empty(64, np.int64)
    us = np.empty(64)
    n = 0
    for r in range(R):
        top = 0.0
        for i in range(M):
            top = max(top, abs(Yd[r, i]))
        for i in range(M - 1):
            if (Ydd[r, i] < 0) == (Ydd[r, i + 1] < 0):  # the slope keeps its sign: most steps, cheaply
                continue
            a, b = Yd[r, i], Yd[r, i + 1]
            na = a <= 0
            side = -1.0 if na else 1.0
            if (na != (b <= 0)) | (not dt[i] > 0) | (side * Ydd[r, i] >= 0) | (side * Ydd[r, i + 1] <= 0):
                continue
            u, p = _cubic_turn(a, b, dt[i] * Ydd[r, i], dt[i] * Ydd[r, i + 1])
            if side * p >= frac * top:
                continue
            if n == rows.shape[0]:
                rows = np.concatenate((rows, np.empty(n, np.int64)))
                cols = np.concatenate((cols, np.empty(n, np.int64)))
                us = np.concatenate((us, np.empty(n)))
            rows[n], cols[n], us[n] = r, i, u
            n += 1
    return rows[:n].copy(), cols[:n].copy(), us[:n].copy()


# event solver (solver/_hybrid.py) -------------------------------------------------------------------------


@njit(types.int64[::1](_f2, _f2, _f2, _f1, _f1, _b2), cache=True, nogil=True, error_model="numpy")
def guard_scan(YY, absG, S, ts, tol, cand):  # pragma: no cover - compiled
    """Grid steps where a guard may cross its threshold; fills ``tol`` and ``cand``, returns the steps.

    ``YY`` holds the guards, then their rates, at the states ``S`` (rows) at times ``ts``. A guard's
    threshold is 1e-13 of its absolute row times the largest absolute state. Step i (from row i to
    i + 1) is a candidate for a guard that is above its threshold at the step's end, or that has a
    maximum inside the step (rate from + to -) which the tangent from the start lifts above it.
    """
    k1, Na = S.shape
    ng = absG.shape[0]
    top = np.zeros(Na)
    for i in range(k1):
        for j in range(Na):
            top[j] = max(top[j], abs(S[i, j]))
    for g in range(ng):
        acc = 0.0
        for j in range(Na):
            acc += absG[g, j] * top[j]
        tol[g] = 1e-13 * acc
    rows = np.empty(k1, np.int64)
    n = 0
    for i in range(k1 - 1):
        dt = ts[i + 1] - ts[i]
        hit = False
        for g in range(ng):
            c = YY[i + 1, g] > tol[g] or (YY[i, ng + g] > 0 and YY[i + 1, ng + g] < 0
                                          and YY[i, g] + dt * YY[i, ng + g] > tol[g])
            cand[i, g] = c
            hit = hit or c
        if hit:
            rows[n] = i
            n += 1
    return rows[:n].copy()


@njit(types.UniTuple(types.float64, 2)(_f1, types.float64), cache=True, nogil=True, error_model="numpy")
def _horner1(c, x):  # pragma: no cover - compiled
    """Value and first derivative of the polynomial with coefficients ``c`` (highest degree first)."""
    f = 0.0
    df = 0.0
    for a in c:
        df = df * x + f
        f = f * x + a
    return f, df


@njit(types.UniTuple(types.float64, 2)(_f1, types.float64), cache=True, nogil=True, error_model="numpy")
def _horner12(c, x):  # pragma: no cover - compiled
    """First and second derivatives of the polynomial with coefficients ``c`` (highest degree first)."""
    f = 0.0
    df = 0.0
    d2 = 0.0
    for a in c:
        d2 = d2 * x + 2.0 * df
        df = df * x + f
        f = f * x + a
    return df, d2


@njit(types.float64(_f1, types.float64, types.float64, types.int64, types.float64),
      cache=True, nogil=True, error_model="numpy")
def _poly_root(c, lo, hi, order, start):  # pragma: no cover - compiled
    """Root in [lo, hi] of the polynomial (``order=0``, negative at ``lo``) or of its derivative (``order=1``,
    a maximum): safeguarded Newton to 1e-14 from ``start`` (the midpoint if outside)."""
    sign = 1.0 if order == 0 else -1.0
    x = start if lo <= start <= hi else 0.5 * (lo + hi)
    for _ in range(100):
        if order == 0:
            f, df = _horner1(c, x)
        else:
            f, df = _horner12(c, x)
        if f == 0.0:
            break
        if sign * f < 0:
            lo = x
        else:
            hi = x
        new = x - f / df if df != 0.0 else math.nan
        if not lo <= new <= hi:
            new = 0.5 * (lo + hi)
        elif abs(new - x) <= 1e-14:
            return new
        x = new
        if hi - lo <= 1e-14:
            break
    return x


@njit(types.float64(types.float64, types.float64, types.float64, types.float64),
      cache=True, nogil=True, error_model="numpy")
def _secant(lo, hi, f_lo, f_hi):  # pragma: no cover - compiled
    """Where the chord through (lo, f_lo) and (hi, f_hi) crosses zero (the midpoint if it does not)."""
    d = f_hi - f_lo
    x = lo - f_lo * (hi - lo) / d if d != 0.0 else math.nan
    return x if lo < x < hi else 0.5 * (lo + hi)


@njit(types.void(_f3, _f1, types.float64, types.int64, types.int64[::1], _f1, types.float64, _f2, _f1),
      cache=True, nogil=True, error_model="numpy")
def first_roots(gk, z, ratio, p, gi, tol, width, spow, out):  # pragma: no cover - compiled
    """Earliest ``tau`` in (0, width] where guards ``gi`` exceed ``tol`` (NaN if none), from the exact series.

    ``gk[k]`` are the guards times ``(A w)^k / k!``; with ``ratio = width / w`` the guard's polynomial in
    ``sigma = tau / width`` has coefficients ``(gk[k] z) ratio^k``. It is sampled (with its slope) at
    sigma = 0, 1/16, ..., 1 (``spow[i, k] = (i / 16)^k``); a guard positive at a sample, or with a
    maximum between samples before that which rises above zero, is refined by safeguarded Newton.
    """
    ng = gi.shape[0]
    Na = z.shape[0]
    cy = np.empty((p + 1, ng))
    for k in range(p + 1):
        rk = ratio ** k
        for j in range(ng):
            acc = 0.0
            row = gi[j]
            for a in range(Na):
                acc += gk[k, row, a] * z[a]
            cy[k, j] = acc * rk
    c = np.empty(p + 1)
    vals = np.empty(17)
    slopes = np.empty(17)
    for j in range(ng):
        out[j] = math.nan
        cy[0, j] -= tol[j]
        vals[0] = cy[0, j]
        slopes[0] = cy[1, j] if p >= 1 else 0.0
        for i in range(1, 17):
            v = 0.0
            for k in range(p + 1):
                v += spow[i, k] * cy[k, j]
            vals[i] = v
            d = 0.0
            for k in range(1, p + 1):
                d += spow[i, k - 1] * (cy[k, j] * k)
            slopes[i] = d
        first = 16
        for i in range(16):
            if vals[i + 1] > 0:
                first = i
                break
        for k in range(p + 1):
            c[k] = cy[p - k, j]  # highest degree first, for Horner
        for k in range(first):
            if not (slopes[k] > 0 and slopes[k + 1] <= 0):
                continue
            lo, hi = k / 16.0, (k + 1) / 16.0
            xm = _poly_root(c, lo, hi, 1, _secant(lo, hi, slopes[k], slopes[k + 1]))
            vm = _horner1(c, xm)[0]
            if vm > 0:
                out[j] = _poly_root(c, lo, xm, 0, _secant(lo, xm, vals[k], vm)) * width
                break
        if math.isnan(out[j]) and first < 16:
            lo, hi = first / 16.0, (first + 1) / 16.0
            out[j] = _poly_root(c, lo, hi, 0, _secant(lo, hi, vals[first], vals[first + 1])) * width


@njit(_f1(_f2, _f2, _f2, _f2, _f1), cache=True, nogil=True, error_model="numpy")
def leading_sign(G, absG, A, absA, z):  # pragma: no cover - compiled
    """Sign of every guard row of ``G`` just after the instant of state ``z``: of its first derivative
    ``G A^k z`` (k < 4) that stands out of rounding (1e-12 of ``|G| |A|^k |z|``); 0 if none does."""
    ng, Na = G.shape
    out = np.zeros(ng)
    undecided = np.ones(ng, np.bool_)
    v = z.copy()
    s = np.abs(z)
    left = ng
    for k in range(4):
        if k > 0:
            v = np.dot(A, v)
            s = np.dot(absA, s)
        for g in range(ng):
            if not undecided[g]:
                continue
            val = 0.0
            scale = 0.0
            for j in range(Na):
                val += G[g, j] * v[j]
                scale += absG[g, j] * s[j]
            if abs(val) > 1e-12 * scale + 1e-300:
                out[g] = 1.0 if val > 0 else -1.0
                undecided[g] = False
                left -= 1
        if left == 0:
            break
    return out


@njit(_f3(_f2, types.int64), cache=True, nogil=True, error_model="numpy")
def scaled_powers(A, count):  # pragma: no cover - compiled
    """``A^k / k!`` for k < count, each from the previous one (the terms of ``expm(A)``'s series)."""
    n = A.shape[0]
    out = np.empty((count, n, n))
    out[0] = np.eye(n)
    for k in range(1, count):
        np.dot(out[k - 1], A, out[k])
        out[k] /= k
    return out


@njit(_f1(_f3, types.int64, types.float64, _f1), cache=True, nogil=True, error_model="numpy")
def taylor_apply(ak, p, r, z):  # pragma: no cover - compiled
    """``sum_k r^k ak[k] z`` for k = 0..p, by Horner's rule in ``r``."""
    Na = z.shape[0]
    out = np.dot(ak[p], z)
    for k in range(p - 1, -1, -1):
        term = np.dot(ak[k], z)
        for i in range(Na):
            out[i] = out[i] * r + term[i]
    return out


@njit(types.UniTuple(types.float64, 2)(_f2, types.int64), cache=True, nogil=True, error_model="numpy")
def gershgorin(A, n):  # pragma: no cover - compiled
    """(bound on the spectral radius, on the largest frequency) of ``A`` on ``[x, v, w, 1]`` with ``n`` bodies.

    Gershgorin on the acceleration block: ``|omega|^2`` is at most a row sum of ``|M^-1 K|`` and a decay
    rate at most one of ``|M^-1 C|``; the pulse exosystem adds its own frequencies.
    """
    Na = A.shape[0]
    w2 = 0.0
    cr = 0.0
    for i in range(n, 2 * n):
        sk = 0.0
        sc = 0.0
        for j in range(n):
            sk += abs(A[i, j])
            sc += abs(A[i, n + j])
        w2 = max(w2, sk)
        cr = max(cr, sc)
    wx = 0.0
    for i in range(2 * n, Na - 1):
        for j in range(2 * n, Na - 1):
            wx = max(wx, abs(A[i, j]))
    w = max(math.sqrt(w2) + 0.5 * cr, wx)
    return max(w, cr), w


@njit(types.Tuple((_f3, _f3))(_f3, _f1, _f2), cache=True, nogil=True, error_model="numpy")
def series_terms(P, f, G):  # pragma: no cover - compiled
    """Taylor terms ``(A w)^k / k!`` of ``A = [[L, f / w], [0, 0]]`` from those of ``L w`` (``P``), and ``G``
    times them.

    The affine column of term k is ``P[k - 1] f / k``; ``f`` is the constant column times ``w``.
    """
    count, Na, _ = P.shape
    ng = G.shape[0]
    ak = P.copy()
    for k in range(1, count):
        col = np.dot(P[k - 1], f)
        for i in range(Na):
            ak[k, i, Na - 1] = col[i] / k
    gk = np.empty((count, ng, Na))
    for k in range(count):
        np.dot(G, ak[k], gk[k])
    return ak, gk


@njit(types.UniTuple(_f2, 3)(_f2, _f2), cache=True, nogil=True, error_model="numpy")
def guard_tables(A, G):  # pragma: no cover - compiled
    """``|A|``, ``|G|`` and the guards with their rates as columns, ``[G; G A]^T`` (C order)."""
    ng = G.shape[0]
    GA = np.dot(G, A)
    both = np.empty((A.shape[0], 2 * ng))
    for g in range(ng):
        for j in range(A.shape[0]):
            both[j, g] = G[g, j]
            both[j, ng + g] = GA[g, j]
    return np.abs(A), np.abs(G), both


@njit(_f2(types.int64[::1], _f2, _f2, _f2), cache=True, nogil=True, error_model="numpy")
def guard_matrix(js, coef, D, force):  # pragma: no cover - compiled
    """Guard rows ``p d + r d' + s 1 + f F`` on ``[x, v, w, 1]``: row i of element ``js[i]`` with
    ``coef[i] = (p, r, s, f)``, deformations ``D`` (elements by bodies) and element force rows ``force``."""
    ng = js.shape[0]
    m, Na = force.shape
    n = D.shape[1]
    G = np.zeros((ng, Na))
    for i in range(ng):
        j = js[i]
        for b in range(n):
            G[i, b] = coef[i, 0] * D[j, b]
            G[i, n + b] = coef[i, 1] * D[j, b]
        G[i, Na - 1] = coef[i, 2]
        f = coef[i, 3]
        if f != 0.0:
            for a in range(Na):
                G[i, a] += f * force[j, a]
    return G


@njit(types.UniTuple(_f2, 3)(_f2, _f2, _f1, types.int64[::1], _f2, _f2), cache=True, nogil=True,
      error_model="numpy")
def linear_system(bc, D, minv, load_body, exG, S):  # pragma: no cover - compiled
    """State matrix on ``[x, v, w, 1]`` (affine column zero), element force rows and body forces ``Fz``.

    Element j's force is ``bc[j, 0] d_j + bc[j, 1] d_j'`` with ``d = D x``; load l acts on body
    ``load_body[l]`` as ``exG[l] w``, the exosystem follows ``w' = S w``. The accelerations are
    ``minv Fz`` (no element locked; with locked ones the caller projects them).
    """
    m, n = D.shape
    q = S.shape[0]
    Na = 2 * n + q + 1
    force = np.zeros((m, Na))
    for j in range(m):
        for b in range(n):
            force[j, b] = bc[j, 0] * D[j, b]
            force[j, n + b] = bc[j, 1] * D[j, b]
    Fz = np.zeros((n, Na))
    for b in range(n):
        for a in range(Na):
            acc = 0.0
            for j in range(m):
                acc -= D[j, b] * force[j, a]
            Fz[b, a] = acc
    for ld in range(load_body.shape[0]):
        for r in range(q):
            Fz[load_body[ld], 2 * n + r] += exG[ld, r]
    A = np.zeros((Na, Na))
    for b in range(n):
        A[b, n + b] = 1.0
        for a in range(Na):
            A[n + b, a] = minv[b] * Fz[b, a]
    for i in range(q):
        for r in range(q):
            A[2 * n + i, 2 * n + r] = S[i, r]
    return A, force, Fz
