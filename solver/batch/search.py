# SPDX-License-Identifier: BSD-3-Clause
"""The batch search (compiled): a piecewise-uniform grid per scenario, every channel's brackets, their refinement."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from ..linalg.types import B1, B2, C2, C3, F1, F2, F3
from .brackets import add_bracket, bracket_newton, dip_brackets, exp_sample, mark_steps, row_value
from .scalar import cabs, cexp, rexp

_NEGLIGIBLE = 1e-15  # relative to a channel's envelope: below rounding
_SINGLE = 2.7  # radians of |mu| a search step where one mode is live (its derivative vanishes once per pi)


@njit(
    types.boolean(
        types.complex128[::1],
        types.float64[:, ::1],
        types.int64,
        types.int64,
        types.float64,
        types.float64[::1],
        types.float64[::1],
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _above(
    mu: NDArray[np.complex128],
    amp: NDArray[np.float64],
    K: int,
    nch: int,
    t: float,
    need: NDArray[np.float64],
    decay: NDArray[np.float64],
) -> bool:  # pragma: no cover - compiled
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


# numba kernel: its scratch arrays come flat from search, so that nothing is allocated per scenario
@njit(
    types.int64(
        types.complex128[::1],
        types.float64[:, :],
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        types.boolean,
        types.float64[::1],
        types.float64[::1],
        types.float64[::1],
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _segments(
    mu: NDArray[np.complex128],
    amp: NDArray[np.float64],
    length: float,
    spacing: float,
    coarser: float,
    split: float,
    plain: bool,
    seg_n: NDArray[np.float64],
    seg_d: NDArray[np.float64],
    work: NDArray[np.float64],
) -> int:  # pragma: no cover - compiled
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
    cut = work[K : 2 * K]
    size = work[2 * K : 3 * K]
    top = work[3 * K : 3 * K + nch]
    for c in range(nch):
        t = 0.0
        for k in range(K):
            t = max(t, amp[c, k])
        top[c] = max(t, 1e-300)
    for k in range(K):
        size[k] = cabs(mu[k])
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


# 22 flat arguments, 360 lines: numba's code for it is sensitive to restructuring (timed -8 % to +20 %)
@njit(
    types.void(
        C2,
        C3,
        F2,
        F2,
        types.int64[::1],
        types.int64[::1],
        types.int64[::1],
        F1,
        F1,
        B2,
        types.boolean,
        F1,
        types.int64,
        types.int64,
        F1,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        F3,
        F3,
        B1,
    ),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def search(
    mu: NDArray[np.complex128],
    coef: NDArray[np.complex128],
    cst: NDArray[np.float64],
    lin: NDArray[np.float64],
    vrow: NDArray[np.int64],
    drow: NDArray[np.int64],
    srow: NDArray[np.int64],
    start: NDArray[np.float64],
    length: NDArray[np.float64],
    want: NDArray[np.bool_],
    free: bool,
    first: NDArray[np.float64],
    uniform: int,
    grid: int,
    horizon: NDArray[np.float64],
    spacing: float,
    coarser: float,
    split: float,
    max_search: float,
    bv: NDArray[np.float64],
    bt: NDArray[np.float64],
    bad: NDArray[np.bool_],
) -> None:  # pragma: no cover - compiled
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
    those where it dips across zero and back (``mark_steps``, ``dip_brackets``). The piece's ends and the samples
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
    flags = np.empty(8 * (mcap // 8 + 2), np.uint8)  # per sample (mark_steps), read eight at a time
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
                amp[c, k] = cabs(hc[vrow[c], k])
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
        ET = e_buf[: M * Kc].reshape((M, Kc))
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
                    ET[i, k] = rexp(x * times[i])
                r = rexp(x * (d_first / uniform))
                pw = 1.0
                for i in range(n_oct + 1, F):
                    pw = pw * r
                    ET[i, k] = pw
                continue
            ki = im[k]
            ET[0, ki] = 0.0
            for i in range(1, n_oct + 1):
                e = cexp(z * times[i])
                ET[i, k] = e.real
                ET[i, ki] = e.imag
            rz = cexp(z * (d_first / uniform))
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
        C = c_buf[: J * Kc].reshape((J, Kc))
        for r in range(J):
            for k in range(K):
                z = hc[r, k]
                C[r, k] = z.real
                if im[k] >= 0:
                    C[r, im[k]] = -z.imag
            C[r, Ke] = cst[s, r]
            C[r, Ke + 1] = lin[s, r]
        Y = y_buf[: J * M].reshape((J, M))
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
                v[0] = row_value(C, ET, vr, 0)
                v[M - 1] = row_value(C, ET, vr, M - 1)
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
                envd += cabs(hc[dr, k])
            mark_steps(y, yp, flags, M)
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
                        v[i - 1] = row_value(C, ET, vr, i - 1)
                        v[i] = row_value(C, ET, vr, i)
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
                            nb = add_bracket(
                                br_i, br_f, nb, i - 1, c, g, 0.0, w, ya, yb, yp[i - 1], yp[i], v[i - 1], v[i]
                            )
                    else:
                        nb = dip_brackets(
                            br_i,
                            br_f,
                            nb,
                            i - 1,
                            c,
                            vr,
                            dr,
                            hm,
                            hc,
                            ET,
                            im,
                            K,
                            times,
                            v,
                            y,
                            yp,
                            cst[s, vr],
                            lin[s, vr],
                            cst[s, dr],
                            lin[s, dr],
                            envd,
                            want,
                        )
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
                el = exp_sample(ET, im, k, i)
                if off > 0:
                    el = el * np.exp(hm[k] * off)
                cdv[k] = hc[dr, k] * el
                cvv[k] = hc[vr, k] * el
            # the usual search step of the modes live here (a single mode's is wider)
            om = 0.0
            for k in range(K):
                if seg_w[k] > tl:
                    om = max(om, cabs(hm[k]))
            tw = min(wd, spacing / om) if om > 0 else wd
            bracket_newton(
                K,
                hm,
                im,
                cdv,
                cvv,
                ek,
                sgn,
                wd,
                tw,
                gl,
                gr,
                sgn * br_f[b, 4],
                sgn * br_f[b, 5],
                tl,
                cst[s, dr],
                lin[s, dr],
                vals,
            )
            tau = vals[0]
            v = sgn * (vals[1] + cst[s, vr] + lin[s, vr] * (tl + tau))
            if v > bv[g, s, c]:
                bv[g, s, c] = v
                bt[g, s, c] = t0 + tl + tau
