# SPDX-License-Identifier: BSD-3-Clause
"""Phases of the event solver: settling at an instant, propagation on a search grid to the next guard crossing,
and the crossing's exact time from the Taylor series of the state."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..exosystem import ExoPiece
from ..extrema import MAX_SEARCH_SAMPLES, TAYLOR_RADIUS
from ..laws import NonlinearModel
from ..linalg.expm import doubling
from .config import Config, transition
from .kernels import first_roots, guard_scan, leading_sign
from .system import System, assemble

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
Hit = tuple[float, Array, IntArray | None]  # time, state and fired guards of a crossing (None: no crossing)
CHUNK = 128  # search-grid points propagated at first, growing fourfold to 8192
_SIG = np.arange(17) / 16.0


@functools.lru_cache(maxsize=64)
def _sample_powers(p: int) -> Array:
    """``sigma_i ** k`` for the bracketing samples sigma = 0, 1/16, .., 1, shape (17, p+1)."""
    return np.ascontiguousarray(_SIG[:, None] ** np.arange(p + 1.0)[None, :])


@dataclass
class Phase:
    """One interval between events, with its configuration, system and search grid."""

    start: float
    end: float
    A: Array  # the system matrix on [x, v, w, 1]
    config: Config
    system: System
    z_start: Array  # state at ``start``
    z_end: Array  # state at ``end`` (left limit)
    grid_t: Array  # interior search-grid times
    grid_z: Array  # states there, (Na, k)
    first: int = 0  # index of the first output sample in the phase
    count: int = 0  # number of output samples in the phase
    block: Array | None = None  # states on the output samples, time-major
    energy_points: Array | None = None  # absorbed energy per element and external work at the search points


def _leading_sign(sys: System, z: Array) -> Array:
    """Sign of every guard just after the instant of state ``z`` (first significant derivative)."""
    if sys.guards.shape[0] == 0:
        return np.zeros(0)
    return leading_sign(sys.guards, sys.abs_guards, sys.A, sys.abs_A, np.ascontiguousarray(z, dtype=float))


def settle(
    model: NonlinearModel, cfg: Config, z: Array, ex: ExoPiece, cache: dict[tuple[object, ...], System]
) -> tuple[Config, System]:
    """Switch elements until no guard is violated just after the current instant."""
    for _ in range(4 * len(model.elements) + 8):
        key = (cfg.key(), id(ex))
        if key not in cache:
            cache[key] = assemble(model, cfg, ex, cache)  # type: ignore[arg-type]
        sys = cache[key]
        fire = np.nonzero(_leading_sign(sys, z) > 0)[0]
        if fire.size == 0:
            return cfg, sys
        cfg = cfg.copy()
        done = set()
        for g in fire:
            j, tag = sys.tags[g]
            if j not in done:
                transition(model, cfg, j, tag, z)
                done.add(j)
    raise RuntimeError("element modes did not settle")


def _grid_ratio(sys: System, h: float, n_samples: int) -> int:
    """Search steps per output interval (one extremum per step, Taylor-exact); sets the system's propagator."""
    r = max(1, math.ceil(sys.omega * h / (math.pi / 4)), math.ceil(sys.rho * h / TAYLOR_RADIUS))
    r = min(r, max(1, MAX_SEARCH_SAMPLES // n_samples))
    hs = h / r
    if sys.step is None or sys.hs != hs:
        sys.hs = hs
        sys.step = np.ascontiguousarray(sys.propagator(hs).T)
    return r


def _first_index(t: float, hs: float) -> int:
    """Index of the first search-grid point at or after ``t``."""
    j = math.ceil(t / hs - 1e-9)
    if j * hs < t:
        j += 1
    return j


def _scan(sys: System, z: Array, t: float, j: int, last_j: int) -> tuple[list[Array], list[Array], Hit]:
    """Propagate on the search grid from index ``j`` to ``last_j`` until a guard crosses.

    Returns the grid times and states before the crossing (or all of them), and the crossing (time, state,
    fired guards), or the last state reached with no guard.
    """
    hs = sys.hs
    assert sys.step is not None
    tl: list[Array] = []
    zl: list[Array] = []
    z_prev, t_prev = z, t
    chunk = CHUNK
    while j <= last_j:
        k = min(chunk, last_j - j + 1)
        chunk = min(4 * chunk, 8192)
        blk = np.empty((k, z.size))
        if zl:
            np.dot(z_prev, sys.step, out=blk[0])
        else:
            s0 = j * hs - t
            blk[0] = z if s0 <= 1e-15 * max(1.0, t) else sys.state(z, s0)
        doubling(sys.step, blk)
        times = np.arange(j, j + k, dtype=float) * hs
        hit = _search(sys, z_prev, t_prev, blk, times)
        if hit is not None:
            i, tau, gi = hit
            t_left, z_left = (t_prev, z_prev) if i == 0 else (times[i - 1], blk[i - 1])
            tl.append(times[:i])
            zl.append(blk[:i])
            return tl, zl, (t_left + tau, sys.state(z_left, tau), gi)
        tl.append(times)
        zl.append(blk)
        z_prev, t_prev = blk[-1], times[-1]
        j += k
    return tl, zl, (t_prev, z_prev, None)


def run_phase(
    sys: System, cfg: Config, z: Array, t: float, stop: float, h: float, n_samples: int, t_final: float | None
) -> tuple[Phase, Array, float, IntArray | None]:
    """Propagate from ``(t, z)`` to the first event or ``stop``; returns the phase, end state and time.

    ``t_final`` (the last output time, on the last pulse piece) makes the phase run to the end of the grid.
    """
    r = _grid_ratio(sys, h, n_samples)
    hs = sys.hs
    j_first = _first_index(t, hs)
    last_j = math.floor(stop / hs + 1e-9)
    if t_final is not None:
        last_j = (n_samples - 1) * r
    elif last_j * hs >= stop:
        last_j -= 1
    tl, zl, (t_end, z_end, fired) = _scan(sys, z, t, j_first, last_j)
    if fired is None and t_final is None:
        # the rest of the pulse piece after the last grid point
        t_prev, z_prev = t_end, z_end
        tau = stop - t_prev
        hit = _search_tail(sys, z_prev, tau)
        if hit is not None:
            tau, fired = hit
            t_end, z_end = t_prev + tau, sys.state(z_prev, tau)
        else:
            t_end, z_end = stop, z_prev if tau <= 0 else sys.state(z_prev, tau)
    grid_t = (tl[0] if len(tl) == 1 else np.concatenate(tl)) if tl else np.zeros(0)
    grid_z = (zl[0] if len(zl) == 1 else np.concatenate(zl)) if zl else np.zeros((0, z.size))
    if t_final is not None and fired is None and grid_t.size:
        grid_t, grid_z = grid_t[:-1], grid_z[:-1]  # the final sample is the phase end
    skip = 1 if grid_t.size and grid_t[0] <= t else 0  # a grid point at the phase start
    ph = Phase(
        start=t,
        end=t_end,
        A=sys.A,
        config=cfg,
        system=sys,
        z_start=z,
        z_end=z_end,
        grid_t=grid_t[skip:],
        grid_z=grid_z[skip:].T,
    )
    _output_samples(ph, grid_t, grid_z, j_first, r, h, t_final is not None and fired is None)
    return ph, z_end, t_end, fired


def _output_samples(ph: Phase, grid_t: Array, grid_z: Array, j_first: int, r: int, h: float, last: bool) -> None:
    """The phase's output samples: grid indices that are multiples of ``r``, and its end if it is the ``last``."""
    if r == 1:
        out_t, out_z = grid_t, grid_z
    else:
        keep = (np.arange(j_first, j_first + grid_t.size) % r) == 0
        out_t, out_z = grid_t[keep], grid_z[keep]
    if last:
        out_t = np.append(out_t, ph.end)
        out_z = np.vstack([out_z, ph.z_end[None, :]])
    ph.first = int(round(out_t[0] / h)) if out_t.size else 0
    ph.count = int(out_t.size)
    ph.block = out_z


def _search(sys: System, z_prev: Array, t_prev: float, blk: Array, times: Array) -> tuple[int, float, IntArray] | None:
    """First guard crossing in the intervals [t_prev, times[0]], [times[0], times[1]], ..."""
    if sys.guards.shape[0] == 0:
        return None
    ng = sys.guards.shape[0]
    S = np.concatenate((z_prev[None, :], blk))
    YY = np.ascontiguousarray(S @ sys.guards_both)
    ts = np.concatenate(((t_prev,), times))
    tol = np.empty(ng)
    cand = np.empty((S.shape[0] - 1, ng), dtype=bool)
    for i in guard_scan(YY, sys.abs_guards, S, ts, tol, cand):
        width = float(ts[i + 1] - ts[i])
        if width <= 0:
            continue
        # with the candidates, guards within rounding of crossing too (a symmetric twin)
        gi = np.nonzero(cand[i] | (YY[i + 1, :ng] > -1e4 * tol))[0]
        tau = _first_roots(sys, S[i], width, gi, tol[gi])
        fin = tau == tau
        if fin.any():
            best = float(tau[fin].min())
            fired = gi[fin & (tau <= best + 1e-12 * width)]
            return int(i), best, fired
    return None


def _search_tail(sys: System, z: Array, width: float) -> tuple[float, IntArray] | None:
    """Guard crossing in the last partial interval of a pulse piece."""
    if sys.guards.shape[0] == 0 or width <= 0:
        return None
    gi = np.arange(sys.guards.shape[0])
    tol = 1e-13 * (np.abs(sys.guards) @ np.abs(z))
    tau = _first_roots(sys, z, width, gi, tol)
    if np.any(np.isfinite(tau)):
        best = float(np.nanmin(tau))
        return best, gi[np.isfinite(tau) & (tau <= best + 1e-12 * width)]
    return None


def _first_roots(sys: System, z: Array, width: float, gi: IntArray, tol: Array) -> Array:
    """Earliest ``tau`` in (0, width] where guards ``gi`` exceed ``tol`` (nan if none), from the exact series.

    A guard that rises above its threshold and falls back between two of the 16 bracketing samples is found
    from the maxima of its polynomial (where the derivative changes sign); see :func:`first_roots`.
    """
    p = sys.series(width)
    out = np.empty(gi.size)
    first_roots(
        sys.gk,
        np.ascontiguousarray(z, dtype=float),
        width / sys.ak_width,
        p,
        np.ascontiguousarray(gi, dtype=np.int64),
        np.ascontiguousarray(tol, dtype=float),
        width,
        _sample_powers(p),
        out,
    )
    return out
