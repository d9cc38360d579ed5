# SPDX-License-Identifier: BSD-3-Clause
"""The batch evaluator: exact body peaks of many scenarios sharing one topology, by modal exponential sums.

- ``modal``: the compiled modal decomposition (eigenvectors, their inverse, modal coefficients of each piece);
- ``search``, ``brackets``, ``scalar``: the compiled search for every channel's extrema;
- ``layout``: which modal functions the search evaluates per channel.

Eigenvalues come from :mod:`solver.linalg.eigen`; a scenario the modal path cannot represent falls back to the
exact linear solver.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..linalg.eigen import eigenvalues
from ..linear import simulate_linear
from ..model import Body, LinearModel, Load
from ..pulses import SHAPES, ModalPiece, make_pulse
from ..results import BODY_QUANTITIES
from .layout import RowLayout, row_layout
from .modal import modal_inverse, modal_piece, modal_start, modal_vectors, spectrum_check
from .search import search as search_kernel

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]
BATCH_PULSES = tuple(SHAPES)
_COND_LIMIT = 1e6
_MAX_SEARCH = 8192


@dataclass(frozen=True)
class BatchPeaks:
    """Peaks of S scenarios.

    Attributes
    ----------
    channels : tuple of str
        ``<body>.displacement|velocity|acceleration``, in column order.
    max, t_max, min, t_min : ndarray, shape (S, n_channels)
        Exact extrema and their times [s], units of the channel; NaN for an extremum not asked
        for (``extrema``).
    method : ndarray of str, shape (S,)
        ``"modal"`` for the vectorised path, ``"exact-expm"`` where a scenario fell back to
        :func:`simulate`: ill-conditioned eigenvectors, a zero or repeated eigenvalue (a free-floating
        model, say), an eigenvalue iteration that does not converge, resonant forcing, or a search grid
        over ``_MAX_SEARCH`` points in a piece.
    """

    channels: tuple[str, ...]
    max: Array
    t_max: Array
    min: Array
    t_min: Array
    method: NDArray[np.str_]

    def column(self, channel: str) -> int:
        """Column index of a channel."""
        return self.channels.index(channel)


def _pulse_pieces(kind: str, F: Array, T: Array, end: float) -> list[ModalPiece]:
    """The pulse's pieces (its batch form, :meth:`solver.pulses.Shaped.batch_pieces`) and the free piece after it."""
    if kind not in BATCH_PULSES:
        raise ValueError(f"batch evaluation supports pulses {BATCH_PULSES}, not {kind!r}")
    S, L = F.shape
    z = np.zeros((S, L))
    free = ModalPiece(T, end - T, np.zeros((S, 0), complex), np.zeros((S, L, 0), complex), z, z)
    return [*SHAPES[kind].batch_pieces(F, T), free]


def _as_2d(name: str, value: ArrayLike | None, default: Array, S: int | None) -> Array:
    """One row per scenario (or one shared) of a parameter, checked; ``default`` where it is None."""
    if value is None:
        return default[None, :]
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1 and default.size == 1 and arr.shape[0] != 1:
        arr = arr[:, None]
    arr = np.atleast_2d(arr)
    if arr.shape[1] != default.size:
        raise ValueError(f"{name} must have {default.size} columns, got shape {arr.shape}")
    if S is not None and arr.shape[0] not in (1, S):
        raise ValueError(f"{name} has {arr.shape[0]} rows, expected {S}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


# the public API: one keyword-only argument per varied quantity
def batch_peaks(  # noqa: C901, PLR0913 (see above)
    model: LinearModel,
    *,
    masses: ArrayLike | None = None,
    stiffness: ArrayLike | None = None,
    damping: ArrayLike | None = None,
    initial_displacement: ArrayLike | None = None,
    initial_velocity: ArrayLike | None = None,
    peak_force: ArrayLike | None = None,
    duration: ArrayLike | None = None,
    end_time: float = 2.0,
    channels: Sequence[str] | None = None,
    extrema: Sequence[str] | None = None,
) -> BatchPeaks:
    """Exact body peaks of many variants of ``model`` in one vectorised evaluation.

    Every argument is an array with one row per scenario (or one row shared by all);
    omitted ones take ``model``'s values. All loads share one pulse kind (one of
    ``BATCH_PULSES``) and one duration per scenario.

    Parameters
    ----------
    model : LinearModel
        The shared topology and default values.
    masses : array_like, shape (S, n_bodies)
        Body masses [kg].
    stiffness, damping : array_like, shape (S, n_elements)
        Element spring rates [N/m] and dashpot coefficients [N s/m].
    initial_displacement, initial_velocity : array_like, shape (S, n_bodies)
        Initial conditions [m], [m/s].
    peak_force : array_like, shape (S, n_loads)
        Peak force of each load [N].
    duration : array_like, shape (S,)
        Pulse duration [s], shared by the loads of a scenario, < end_time.
    end_time : float
        End of the time window [s].
    channels : sequence of str, optional
        Only these ``<body>.displacement|velocity|acceleration`` channels (default all); fewer
        channels cost proportionally less.
    extrema : sequence of str, optional
        Per channel ``"both"`` (default), ``"max"`` or ``"min"``: an extremum not asked for is NaN,
        and the search stops as soon as the ones asked for are settled.

    Returns
    -------
    BatchPeaks
        Extrema of every body displacement, velocity and acceleration over [0, end_time].

    Examples
    --------
    >>> from solver import paper_model
    >>> bp = batch_peaks(paper_model(), peak_force=[[72000.0], [36000.0]])
    >>> [round(float(v), 5) for v in bp.max[:, bp.column("chassis.displacement")]]
    [0.33708, 0.16854]
    """
    if not model.loads:
        raise ValueError("batch evaluation needs at least one load")
    kinds = {ld.pulse.kind for ld in model.loads}
    if len(kinds) != 1 or next(iter(kinds)) not in BATCH_PULSES:
        raise ValueError(f"all loads must share one pulse kind among {BATCH_PULSES}, got {sorted(kinds)}")
    kind = next(iter(kinds))
    durs = {float(getattr(ld.pulse, "duration")) for ld in model.loads}  # noqa: B009
    if len(durs) != 1:
        raise ValueError("all loads must share one pulse duration")
    forces = np.array([float(getattr(ld.pulse, "peak_force")) for ld in model.loads])  # noqa: B009
    args = {
        "masses": (masses, np.diag(model.M).copy()),
        "stiffness": (stiffness, model.stiffnesses),
        "damping": (damping, model.dampings),
        "initial_displacement": (initial_displacement, model.x0),
        "initial_velocity": (initial_velocity, model.v0),
        "peak_force": (peak_force, forces),
        "duration": (duration, np.array([durs.pop()])),
    }
    rows = [_as_2d(k, v, d, None).shape[0] for k, (v, d) in args.items() if v is not None]
    S = max(rows, default=1)
    P = {
        k: np.ascontiguousarray(np.broadcast_to(_as_2d(k, v, d, S), (S, d.size)), dtype=float)
        for k, (v, d) in args.items()
    }
    end_time = float(end_time)
    if not math.isfinite(end_time) or end_time <= 0:
        raise ValueError("end_time must be finite and > 0")
    if np.any(P["masses"] <= 0) or np.any(P["stiffness"] < 0) or np.any(P["damping"] < 0):
        raise ValueError("masses must be > 0, stiffness and damping >= 0")
    T = P["duration"][:, 0]
    if np.any(T <= 0) or np.any(T >= end_time):
        raise ValueError("duration must be > 0 and < end_time")

    every = tuple(f"{b}.{qn}" for qn in BODY_QUANTITIES for b in model.body_names)
    if channels is None:
        names = every
    else:
        names = tuple(channels)
        unknown = [c for c in names if c not in every]
        if unknown or not names:
            raise ValueError(f"unknown channels {unknown}; the model has {list(every)}")
        if len(set(names)) != len(names):
            raise ValueError(f"channels must not repeat, got {list(names)}")
    pick = np.array([every.index(c) for c in names], dtype=int)
    ext = ["both"] * len(names) if extrema is None else list(extrema)
    if len(ext) != len(names) or any(e not in ("both", "max", "min") for e in ext):
        raise ValueError("extrema must give 'both', 'max' or 'min' for each channel")
    want = np.array([[e != "min", e != "max"] for e in ext])  # (channels, [max, min])
    out = {k: np.zeros((S, pick.size)) for k in ("max", "t_max", "min", "t_min")}
    bad = np.zeros(S, bool)
    idx = np.arange(S)
    chunk = 512
    layout = row_layout(pick, len(model.bodies))
    for c0 in range(0, S, chunk):
        sel = idx[c0 : c0 + chunk]
        res, b = _modal_peaks(model, {k: v[sel] for k, v in P.items()}, kind, end_time, layout, want)
        for k in out:
            out[k][sel] = res[k]
        bad[sel] = b
    for s in np.nonzero(bad)[0]:
        sub = _scenario(model, P, int(s), kind)
        # the output grid only carries the search grid; keep it within simulate's default sample limit
        hi, lo = simulate_linear(sub, end_time, max(min(1e-3, float(T[s]) / 50), end_time / 1e6)).extrema(names)
        for j, nm in enumerate(names):
            out["max"][s, j], out["t_max"][s, j] = hi[nm].value, hi[nm].time
            out["min"][s, j], out["t_min"][s, j] = lo[nm].value, lo[nm].time
    for k in ("max", "t_max"):
        out[k][:, ~want[:, 0]] = np.nan
    for k in ("min", "t_min"):
        out[k][:, ~want[:, 1]] = np.nan
    method = np.where(bad, "exact-expm", "modal")
    return BatchPeaks(
        channels=names, max=out["max"], t_max=out["t_max"], min=out["min"], t_min=out["t_min"], method=method
    )


_SPACING = math.pi / 3  # radians of the fastest live |lambda| per search step
_START = 17  # uniform points in the first step of a piece, both ends included
_OCTAVES = 24  # and points at 2**-k of that step, k = 5.._OCTAVES, for extrema arbitrarily close to its start
_COARSER = 2.0  # a segment whose step is this much longer than the previous one's has its first step split
_SPLIT = 8  # into this many
_OCTAVE_POINTS = 2.0 ** -np.arange(_OCTAVES, 4, -1.0)
_NO_POINTS = np.empty(0)  # a free piece has none
_HORIZON = np.concatenate([[0.0], np.geomspace(1e-4, 1.0, 63)])  # where a free piece's envelope is checked


@dataclass
class _Modes:
    """The modal decomposition of a chunk of scenarios: eigenvalues and vectors, the inverse, the modal load and
    state coefficients, the spectral scale, and the scenarios that must fall back."""

    lam: CArray  # (S, N)
    V: CArray  # (S, N, N)
    Vinv: CArray  # (S, N, N)
    beta: CArray  # (S, N, L) modal load coefficients
    q: CArray  # (S, N) modal state at the start of the current piece
    scale: Array  # (S,) max |lambda| + 1
    bad: NDArray[np.bool_]  # (S,)


def _decompose(model: LinearModel, P: dict[str, Array]) -> _Modes:
    """Eigenvalues by compiled balancing, Hessenberg reduction and QR; the vectors from the second-order form."""
    n = len(model.bodies)
    mass, k, c = P["masses"], P["stiffness"], P["damping"]
    S, N = mass.shape[0], 2 * n
    D = model.D
    minv = 1.0 / mass
    DD = (D[:, :, None] * D[:, None, :]).reshape(D.shape[0], n * n)  # element e's pattern D_e D_e^T
    Km = (k @ DD).reshape(S, n, n)
    Cm = (c @ DD).reshape(S, n, n)
    A = np.zeros((S, N, N))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -minv[:, :, None] * Km
    A[:, n:, n:] = -minv[:, :, None] * Cm
    Bn = minv[:, :, None] * model.B[None]  # (S, n, L) acceleration per unit load
    bad = np.zeros(S, bool)
    lam = np.empty((S, N), complex)
    eigenvalues(A, lam, bad)
    V = np.empty((S, N, N), complex)
    modal_vectors(lam, mass, Km, Cm, V)
    scale = np.empty(S)
    spectrum_check(lam, scale, bad)
    Vinv = np.empty((S, N, N), complex)
    modal_inverse(lam, V, Vinv, bad)
    beta = np.empty((S, N, Bn.shape[2]), complex)
    q = np.empty((S, N), complex)
    z0 = np.concatenate([P["initial_displacement"], P["initial_velocity"]], axis=1)
    modal_start(Vinv, np.ascontiguousarray(Bn), z0, _COND_LIMIT, beta, q, bad)
    return _Modes(lam, V, Vinv, beta, q, scale, bad)


def _search_piece(
    md: _Modes, pc: ModalPiece, advance: bool, rows: RowLayout, want: NDArray[np.bool_], bv: Array, bt: Array
) -> None:
    """Raise the running extrema ``bv``, ``bt`` with one piece of every scenario (``advance``: then move the
    modal state to the piece's end)."""
    S, N = md.lam.shape
    R = pc.nu.shape[1]
    poly = bool(np.any(pc.p0) or np.any(pc.p1))
    J = rows.base.size
    mu, coef = np.empty((S, N + R), complex), np.empty((S, J, N + R), complex)
    cst, lin = np.empty((S, J)), np.empty((S, J))
    length = np.ascontiguousarray(pc.length, dtype=float)
    modal_piece(md.lam, md.V, md.Vinv, md.beta, md.q, np.ascontiguousarray(pc.nu), np.ascontiguousarray(pc.g),
                pc.p0, pc.p1, length, md.scale, poly, advance, rows.base, rows.power, rows.cst_at, rows.lin_at,
                mu, coef, cst, lin, md.bad)  # fmt: skip
    # the first step's octave and uniform points are for a piece that starts at rest and for the
    # load's own time scales; a free piece's functions are sums over the model's modes alone, so its
    # first step is like any later one
    free = R == 0 and not poly
    start = np.ascontiguousarray(pc.start, dtype=float)
    search_kernel(mu, coef, cst, lin, rows.vrow, rows.drow, rows.srow, start, length, want, free,
                  _NO_POINTS if free else _OCTAVE_POINTS, 1 if free else _START - 1, rows.grid, _HORIZON, _SPACING,
                  _COARSER, float(_SPLIT), float(_MAX_SEARCH), bv, bt, md.bad)  # fmt: skip


def _modal_peaks(
    model: LinearModel, P: dict[str, Array], kind: str, end_time: float, rows: RowLayout, want: NDArray[np.bool_]
) -> tuple[dict[str, Array], NDArray[np.bool_]]:
    """Peaks of one chunk of scenarios by modal sums; returns them and the scenarios that must fall back."""
    md = _decompose(model, P)
    S = md.lam.shape[0]
    nch = rows.vrow.size
    bv = np.full((2, S, nch), -np.inf)  # sign times the best value: maximum, then minimum
    bt = np.zeros((2, S, nch))
    pieces = _pulse_pieces(kind, P["peak_force"], P["duration"][:, 0], end_time)
    for ip, pc in enumerate(pieces):
        _search_piece(md, pc, ip < len(pieces) - 1, rows, want, bv, bt)
    return {"max": bv[0], "t_max": bt[0], "min": -bv[1], "t_min": bt[1]}, md.bad


def _scenario(model: LinearModel, P: dict[str, Array], s: int, kind: str) -> LinearModel:
    """Scenario ``s`` of the parameter arrays ``P`` as a model of its own."""
    bodies = [
        Body(b.name, P["masses"][s, i], P["initial_displacement"][s, i], P["initial_velocity"][s, i])
        for i, b in enumerate(model.bodies)
    ]
    elements = [
        replace(e, stiffness=P["stiffness"][s, j], damping=P["damping"][s, j]) for j, e in enumerate(model.elements)
    ]
    loads = [
        Load(ld.body, make_pulse(kind, peak_force=float(P["peak_force"][s, j]), duration=float(P["duration"][s, 0])))
        for j, ld in enumerate(model.loads)
    ]
    return LinearModel(bodies, elements, loads)
