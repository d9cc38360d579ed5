# SPDX-License-Identifier: BSD-3-Clause
"""The exact event-driven solver of piecewise-linear networks (crush and contact elements, a rigid barrier).

Between two switching events every element law is affine in the state, so the augmented state
``[x, v, w, 1]`` (``w`` the pulse exosystem) follows ``expm(A s)`` exactly. Switching functions
(guards) are linear in that state; each is located between search-grid points from the exact
degree-34 Taylor series of the state (``rho(A) * width <= 2``), to rounding.

- ``config``: element modes, transitions, the modes at t = 0;
- ``system``: the assembled affine system of a configuration on a pulse piece;
- ``phases``: settling at an instant, propagation to the next guard crossing;
- ``energy``, ``impact``, ``peaks``: what a result computes on access;
- ``kernels``: the compiled kernels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..exosystem import exo_pieces
from ..laws import ELASTIC, LOCKED, PLASTIC, STATE_NAMES, Event, NonlinearModel, event_kind
from ..linear import grid_size
from ..results import Analysis, HybridResult
from .config import Config, initial_config, transition
from .energy import energy_history
from .impact import impact_metrics
from .peaks import result_extrema, result_peaks
from .phases import Phase, run_phase, settle
from .system import System

Array = NDArray[np.float64]
ANALYSIS = Analysis(peaks=result_peaks, energy=energy_history, extrema=result_extrema, impact=impact_metrics)


def _changes(model: NonlinearModel, t: float, before: Config, after: Config, events: list[Event]) -> None:
    """Record every element whose state or backbone segment differs between two configurations at time ``t``."""
    for j, e in enumerate(model.elements):
        a, b = before.modes[j], after.modes[j]
        if a != b or (after.segs[j] != before.segs[j] and b in (ELASTIC, PLASTIC)):
            events.append(Event(float(t), e.name, STATE_NAMES[a], STATE_NAMES[b], event_kind(a, b), after.segs[j]))


def _simultaneous(sys: System, cfg: Config, fired: NDArray[np.intp]) -> list[tuple[int, str]]:
    """The switches to apply for guards that cross at one instant.

    A locked element opens when the force that holds it would have to become tensile. When its force falls to
    zero together with another element's (a body at rest against the wall as the belt behind it goes slack), that
    other switch is applied first and the locked element is left to :func:`settle`, which opens it only if holding
    it still needs tension.
    """
    tags = [sys.tags[int(g)] for g in fired]
    locked_opens = [(j, tag) for j, tag in tags if tag == "open" and cfg.modes[j] == LOCKED]
    if len(locked_opens) == len(tags):
        return tags
    return [jt for jt in tags if jt not in locked_opens]


def hold(model: NonlinearModel, cfg: Config, z: Array) -> None:
    """Give every locked element zero deformation rate (in place): the momentum-conserving projection of the
    velocities onto the locked constraints, which the lock's located instant meets only to rounding."""
    locked = [j for j, md in enumerate(cfg.modes) if md == LOCKED]
    if not locked:
        return
    n = len(model.bodies)
    G = model.D[locked]
    minv = 1.0 / model.masses
    v = z[n : 2 * n]
    impulse = np.linalg.lstsq(G @ (minv[:, None] * G.T), G @ v, rcond=None)[0]
    z[n : 2 * n] = v - minv * (G.T @ impulse)


def simulate_events(
    model: NonlinearModel,
    end_time: float,
    output_interval: float,
    *,
    max_samples: int = 10_000_000,
    max_events: int = 100_000,
) -> HybridResult:
    """Exact event-driven response on the grid ``0, h, ..., end_time`` (see :func:`solver.simulate`)."""
    h = float(output_interval)
    n_samples = grid_size(end_time, h)
    if n_samples > max_samples:
        raise ValueError(f"grid of {n_samples} samples exceeds max_samples={max_samples}")
    n = len(model.bodies)
    exos = exo_pieces(model.loads, end_time)
    cache: dict[tuple[object, ...], System] = {}
    cfg = initial_config(model)
    z = np.concatenate([model.x0, model.v0, exos[0].w0, [1.0]])
    t = 0.0
    phases: list[Phase] = []
    events: list[Event] = []
    status, message = 0, "exact solution"
    T_last = (n_samples - 1) * h
    for xi, ex in enumerate(exos):
        last_piece = xi == len(exos) - 1
        if xi > 0:
            z = np.concatenate([z[: 2 * n], ex.w0, [1.0]])
        while True:
            try:
                new_cfg, sys = settle(model, cfg, z, ex, cache)
            except RuntimeError as exc:
                status, message = -2, str(exc)
                break
            hold(model, new_cfg, z)
            _changes(model, t, cfg, new_cfg, events)
            cfg = new_cfg
            if len(events) > max_events:
                status, message = -3, f"more than {max_events} switching events (chattering)"
                break
            ph, z, t, fired = run_phase(sys, cfg, z, t, ex.end, h, n_samples, T_last if last_piece else None)
            phases.append(ph)
            if not np.all(np.isfinite(z)):
                status, message = -1, "response is not finite"
                break
            if fired is None:
                break
            before = cfg
            cfg = cfg.copy()
            for j, tag in _simultaneous(sys, before, fired):
                transition(model, cfg, j, tag, z)
            hold(model, cfg, z)
            _changes(model, t, before, cfg, events)
        if status != 0:
            break
    return _collect(model, phases, events, n_samples, h, status, message)


def _collect(
    model: NonlinearModel, phases: list[Phase], events: list[Event], n_samples: int, h: float, status: int, message: str
) -> HybridResult:
    """The result: every channel and state on the output grid from the phases' output samples."""
    n, m = len(model.bodies), len(model.elements)
    nc = 3 * n + 2 * m
    Y = np.full((nc, n_samples), np.nan)
    state = np.zeros((m, n_samples), dtype=np.int8)
    U = np.zeros((len(model.loads), n_samples))
    for ph in phases:
        if ph.count == 0:
            continue
        assert ph.block is not None
        sl = slice(ph.first, ph.first + ph.count)
        Y[:, sl] = ph.system.C @ ph.block.T
        state[:, sl] = np.array(ph.config.modes, dtype=np.int8)[:, None]
        U[:, sl] = ph.system.loads @ ph.block.T
    if status == 0 and not np.all(np.isfinite(Y)):
        status, message = -1, "response is not finite"
    rows = 3 * n + m + np.array(model.no_tension, dtype=int)
    Y[rows] = np.maximum(Y[rows], 0.0)  # no tension: rounding below zero is zero force
    return HybridResult(
        model=model,
        t=np.arange(n_samples, dtype=float) * h,
        displacement=Y[:n],
        velocity=Y[n : 2 * n],
        acceleration=Y[2 * n : 3 * n],
        deformation=Y[3 * n : 3 * n + m],
        force=Y[3 * n + m :],
        state=state,
        applied_force=U,
        status=status,
        message=message,
        phases=phases,
        analysis=ANALYSIS,
        events=events,
    )
