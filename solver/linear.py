# SPDX-License-Identifier: BSD-3-Clause
"""The exact linear solver: ``z' = A z + Bz u(t)`` propagated by matrix exponentials on a uniform output grid.

On every interval where each load is a closed-form term, the input is the output of an autonomous linear
exosystem ``w' = S w`` (:mod:`solver.exosystem`); the augmented state ``[z, w]`` then follows
``expm(A_aug s)`` exactly, so samples carry no time-step error. Peaks come from :mod:`solver.extrema`, energy
integrals from Van Loan's block exponential.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import absorbed
from .exosystem import exo_pieces
from .extrema import MAX_SEARCH_SAMPLES, TAYLOR_RADIUS, extrema_of, settling_time
from .linalg.eigen import balance, eigenvalues
from .linalg.expm import doubling, exo_exp, expm, van_loan_blocks
from .model import LinearModel
from .results import Analysis, EnergyHistory, Extremum, Peaks, SimulationResult

Array = NDArray[np.float64]


@dataclass
class Piece:
    """One interval ``[start, end)`` with its augmented system."""

    start: float
    end: float
    A: Array  # augmented system matrix, (N + 2p, N + 2p)
    w0: Array  # exosystem state at the piece start, (2p,)
    G: Array  # u = G @ w, (n_loads, 2p)
    first: int = 0  # index of the first grid sample in the piece
    count: int = 0  # number of grid samples in the piece
    z_start: Array | None = None  # augmented state at ``start``
    z_end: Array | None = None  # augmented state at ``end`` (left limit)
    block: Array | None = None  # augmented states on the piece's grid samples, time-major
    balanced: tuple[Array, Array] | None = None  # (D^-1 A D, diag D) for the exponentials

    @property
    def length(self) -> float:
        """``end - start`` [s]."""
        return self.end - self.start

    def phi(self, tau: float) -> Array:
        """``expm(A tau)``, through a balanced similarity, with the exosystem block in closed form."""
        # a diagonal similarity by powers of two (exact) evens out the units of x and v; the exponential
        # of a stiff model keeps far more digits that way
        if self.balanced is None:
            self.balanced = balance(np.ascontiguousarray(self.A, dtype=float))
        B, d = self.balanced
        E = d[:, None] * expm(np.ascontiguousarray(B * tau, dtype=float)) / d[None, :]
        # the exosystem's own block, exactly: its rounding (1 + 1e-16 on a ramp's constant) would compound
        # over the thousands of steps a run takes
        q = self.G.shape[1]
        if q:
            N = self.A.shape[0] - q
            E[N:, :N] = 0.0
            E[N:, N:] = exo_exp(np.ascontiguousarray(self.A[N:, N:]), tau)
        return np.asarray(E)


def build_pieces(model: LinearModel, end_time: float) -> list[Piece]:
    """Split ``[0, end_time]`` at every pulse breakpoint and build each piece's augmented system."""
    A0, Bz = model.A_state, model.B_state
    N = A0.shape[0]
    pieces = []
    for ex in exo_pieces(model.loads, end_time):
        q = ex.S.shape[0]
        Aa = np.zeros((N + q, N + q))
        Aa[:N, :N] = A0
        Aa[N:, N:] = ex.S
        Aa[:N, N:] = Bz @ ex.G
        pieces.append(Piece(ex.start, ex.end, Aa, ex.w0, ex.G))
    return pieces


def grid_size(end_time: float, h: float) -> int:
    """Number of samples of the grid 0, h, ..., <= end_time."""
    ratio = end_time / h
    if not ratio < 1e15:
        raise ValueError(f"a grid of end_time / output_interval = {ratio:g} intervals is too large")
    n = math.floor(ratio + 1e-9 * max(1.0, ratio))
    return n + 1


def propagate(pieces: list[Piece], z0: Array, h: float, n_samples: int) -> None:
    """Augmented states of every piece on its share of the grid.

    Fills each piece's ``first``, ``count``, ``block`` (time-major, shape (count, N + 2p)),
    ``z_start`` and ``z_end``.
    """
    N = z0.shape[0]
    z = z0
    cache: dict[tuple[int, float], Array] = {}

    def phi(pi: int, tau: float) -> Array:
        key = (pi, round(tau / h, 9))
        if key not in cache:
            if pieces[pi].A.shape[0] == N:
                # the free system's exponential is the leading block of any augmented one
                for (_, t), E in cache.items():
                    if t == key[1]:
                        cache[key] = E[:N, :N].copy()
                        return cache[key]
            cache[key] = pieces[pi].phi(tau)
        return cache[key]

    for pi, pc in enumerate(pieces):
        last = pi == len(pieces) - 1
        first = math.ceil(pc.start / h - 1e-9)
        stop = n_samples if last else min(math.ceil(pc.end / h - 1e-9), n_samples)
        pc.first, pc.count = first, max(0, stop - first)
        za = np.concatenate([z, pc.w0])
        pc.z_start = za
        block = np.empty((pc.count, za.shape[0]))
        pc.block = block
        if pc.count > 0:
            s0 = first * h - pc.start
            block[0] = za if abs(s0) < 1e-15 else phi(pi, s0) @ za
            doubling(np.ascontiguousarray(phi(pi, h).T), block)
            tail = pc.end - (stop - 1) * h
            pc.z_end = block[-1].copy() if abs(tail) < 1e-15 else phi(pi, tail) @ block[-1]
        else:
            pc.z_end = pc.phi(pc.length) @ za
        z = pc.z_end[:N]


def piece_block(pc: Piece) -> Array:
    """The augmented states of one piece, shape (N + 2p, count) (a view)."""
    assert pc.block is not None
    return pc.block.T


def van_loan(A: Array, Q: Array, tau: float) -> Array:
    """``W = int_0^tau expm(A s).T Q expm(A s) ds`` by Van Loan's block exponential (compiled).

    ``Q`` may be a stack (m, n, n); the result then has the same shape.
    """
    Qs = np.ascontiguousarray(Q[None] if Q.ndim == 2 else Q, dtype=float)
    E = van_loan_blocks(np.ascontiguousarray(A, dtype=float), Qs, float(tau))
    W = np.einsum("mji,mjk->mik", E[:, 0], E[:, 1])
    return W[0] if Q.ndim == 2 else W


def simulate_linear(
    model: LinearModel, end_time: float, output_interval: float, *, max_samples: int = 10_000_000
) -> SimulationResult:
    """Exact response of a linear model on the grid ``0, h, ..., end_time`` (see :func:`solver.simulate`)."""
    h = float(output_interval)
    n_samples = grid_size(end_time, h)
    if n_samples > max_samples:
        raise ValueError(f"grid of {n_samples} samples exceeds max_samples={max_samples}")
    pieces = build_pieces(model, end_time)
    propagate(pieces, model.z0_state, h, n_samples)
    n, N = len(model.bodies), 2 * len(model.bodies)
    zt = np.empty((n_samples, N))
    acc_t = np.empty((n_samples, n))
    u_t = np.zeros((n_samples, len(model.loads)))
    for pc in pieces:
        blk = pc.block
        assert blk is not None
        sl = slice(pc.first, pc.first + pc.count)
        zt[sl] = blk[:, :N]
        np.dot(blk, np.ascontiguousarray(pc.A[n:N].T), out=acc_t[sl])
        if pc.G.size:
            np.dot(blk[:, N:], pc.G.T, out=u_t[sl])
    # non-finite values propagate to the last state or into the accelerations
    ok = math.isfinite(float(zt[-1].sum()) + float(acc_t.sum()))
    acc, U = acc_t.T, u_t.T
    kin_x, kin_v = zt[:, :n].T, zt[:, n:].T
    return SimulationResult(
        model=model,
        t=np.arange(n_samples, dtype=float) * h,
        displacement=kin_x,
        velocity=kin_v,
        acceleration=acc,
        applied_force=U,
        status=0 if ok else -1,
        message="exact solution" if ok else "response is not finite",
        pieces=pieces,
        analysis=ANALYSIS,
    )


def _output_map(model: LinearModel, A_aug: Array) -> Array:
    """Rows mapping the augmented state to every channel, in ``channel_names`` order."""
    n, m = len(model.bodies), len(model.elements)
    Na = A_aug.shape[0]
    C = np.zeros((3 * n + 2 * m, Na))
    C[:n, :n] = np.eye(n)
    C[n : 2 * n, n : 2 * n] = np.eye(n)
    C[2 * n : 3 * n] = A_aug[n : 2 * n]
    C[3 * n : 3 * n + m, :n] = model.D
    C[3 * n + m :, :n] = model.stiffnesses[:, None] * model.D
    C[3 * n + m :, n : 2 * n] = model.dampings[:, None] * model.D
    return C


def _spectrum(A: Array) -> NDArray[np.complex128]:
    """Eigenvalues of a piece's matrix (compiled; LAPACK where its QR iteration does not converge)."""
    lam, bad = np.empty((1, A.shape[0]), complex), np.zeros(1, bool)
    eigenvalues(np.ascontiguousarray(A, dtype=float)[None], lam, bad)
    return np.asarray(np.linalg.eigvals(A), dtype=complex) if bad[0] else lam[0]


def _search_blocks(res: SimulationResult) -> tuple[list[Piece], list[Array], list[Array], list[float]]:
    """Augmented states per piece on the grid used to bracket extrema, their times and spectral radii."""
    h = float(res.t[1] - res.t[0]) if res.t.size > 1 else res.pieces[-1].end
    eig = [_spectrum(pc.A) for pc in res.pieces]
    w = max(float(np.max(np.abs(e.imag), initial=0.0)) for e in eig)
    rho = [float(np.max(np.abs(e), initial=0.0)) for e in eig]
    # brackets narrow enough to hold one extremum per oscillation and for the Taylor refinement
    r = max(1, math.ceil(w * h / (math.pi / 4)), math.ceil(max(rho) * h / TAYLOR_RADIUS))
    r = min(r, max(1, MAX_SEARCH_SAMPLES // max(1, res.t.size)))
    if r == 1:
        times = [res.t[pc.first : pc.first + pc.count] for pc in res.pieces]
        return res.pieces, res.blocks, times, rho
    hs = h / r
    n_fine = grid_size(res.t[-1], hs)
    pieces = build_pieces(res.model, res.pieces[-1].end)
    z0 = np.concatenate([res.model.x0, res.model.v0])
    propagate(pieces, z0, hs, n_fine)
    times = [np.arange(pc.first, pc.first + pc.count, dtype=float) * hs for pc in pieces]
    return pieces, [piece_block(pc) for pc in pieces], times, rho


def _extrema(
    res: SimulationResult, grid: tuple[list[Piece], list[Array], list[Array], list[float]] | None = None
) -> tuple[dict[str, Extremum], dict[str, Extremum]]:
    """Exact maxima and minima of every channel (suprema/infima, one-sided limits at jumps included)."""
    pieces, blocks, times, rho = grid or _search_blocks(res)
    return extrema_of(res.channel_names, pieces, [_output_map(res.model, pc.A) for pc in pieces], blocks, times, rho)


def _channel_extrema(
    res: SimulationResult, channels: Sequence[str] | None = None
) -> tuple[dict[str, Extremum], dict[str, Extremum]]:
    """Exact maxima and minima of the given channels (default all), without the energies of :func:`_peaks`."""
    if channels is None:
        return _extrema(res)
    rows = [res.channel_names.index(c) for c in channels]
    pieces, blocks, times, rho = _search_blocks(res)
    maps = [_output_map(res.model, pc.A)[rows] for pc in pieces]
    return extrema_of(tuple(channels), pieces, maps, blocks, times, rho)


def _energy_spans(
    res: SimulationResult, grid: tuple[list[Piece], list[Array], list[Array], list[float]]
) -> list[absorbed.Span]:
    """Every element's absorbed energy and the external work on the search grid: known at the output samples,
    with their powers (force times deformation rate; load times velocity)."""
    model, en = res.model, res.energy
    n, m, nl = len(model.bodies), len(model.elements), len(model.loads)
    h = float(res.t[1] - res.t[0]) if res.t.size > 1 else 1.0
    k, c, D = model.stiffnesses, model.dampings, model.D
    known = np.vstack([en.elastic[e] + en.dissipated[e] for e in model.element_names] + [en.external_work])
    body = {b: i for i, b in enumerate(model.body_names)}
    owner = np.concatenate([np.arange(m), np.full(nl, m)])
    spans = []
    for pc, Z, tg, rho in zip(*grid, strict=True):
        assert pc.z_start is not None and pc.z_end is not None
        Na = pc.A.shape[0]
        ts = np.concatenate([[pc.start], tg, [pc.end]])
        E = np.full((m + 1, ts.size), np.nan)
        sample = np.rint(tg / h).astype(int)
        on = np.abs(tg - sample * h) <= 1e-9 * h
        E[:, 1:-1][:, on] = known[:, sample[on]]
        if pc.start == 0.0:
            E[:m, 0], E[m, 0] = 0.5 * k * (D @ model.x0) ** 2, 0.0
        a, b = np.zeros((m + nl, Na)), np.zeros((m + nl, Na))
        a[:m, :n], a[:m, n : 2 * n] = k[:, None] * D, c[:, None] * D  # element force
        b[:m, n : 2 * n] = D  # its deformation rate
        for li, ld in enumerate(model.loads):
            a[m + li, 2 * n :] = pc.G[li]  # load
            b[m + li, n + body[ld.body]] = 1.0  # its body's velocity
        power = absorbed.Power(a, b, owner, m + 1)
        spans.append(absorbed.Span(pc.A, ts, np.column_stack([pc.z_start, Z, pc.z_end]), E, power, rho))
    return spans


def _peaks(res: SimulationResult) -> Peaks:
    """Exact extrema, settling times and element energies of a linear result."""
    if not res.success:
        raise ValueError("no peaks for a failed simulation")
    en = res.energy
    grid = _search_blocks(res)
    hi, lo = _extrema(res, grid)
    top, when = absorbed.largest(_energy_spans(res, grid))
    names = res.element_names
    return Peaks(
        max=hi,
        min=lo,
        settling_time={b: settling_time(res.t, res.displacement[i]) for i, b in enumerate(res.body_names)},
        absorbed_energy={e: float(top[j]) for j, e in enumerate(names)},
        dissipated_energy={e: float(en.dissipated[e][-1]) for e in names},
        max_external_work=Extremum(float(top[-1]), float(when[-1])),
    )


def _energy(res: SimulationResult) -> EnergyHistory:
    """Kinetic and elastic energy at the samples; dissipated energy and external work as exact integrals."""
    model = res.model
    n = len(model.bodies)
    h = float(res.t[1] - res.t[0]) if res.t.size > 1 else 0.0
    masses = np.diag(model.M)
    k, c = model.stiffnesses, model.dampings
    kinetic = 0.5 * masses @ res.velocity**2
    elastic = {e: 0.5 * k[j] * res.deformation[j] ** 2 for j, e in enumerate(model.element_names)}
    initial = model.initial_energy
    n_el, n_ld = len(model.elements), len(model.loads)
    body_index = {b: i for i, b in enumerate(model.body_names)}
    # cumulative integrals of quadratic forms of the augmented state: damper powers, then load powers
    acc = np.zeros((n_el + n_ld, res.t.size))
    carry = np.zeros(n_el + n_ld)
    loaded = np.array([n + body_index[ld.body] for ld in model.loads], dtype=int)
    for pc, Z in zip(res.pieces, res.blocks, strict=True):
        assert pc.z_start is not None
        Na = pc.A.shape[0]
        Q = np.zeros((n_el + n_ld, Na, Na))
        Q[:n_el, n : 2 * n, n : 2 * n] = c[:, None, None] * (model.D[:, :, None] * model.D[:, None, :])
        if n_ld:
            # 0.5 (e_v e_u^T + e_u e_v^T): the load's velocity row times its exosystem row, symmetrised
            half = np.zeros((n_ld, Na))
            half[:, 2 * n :] = 0.5 * pc.G
            Q[n_el + np.arange(n_ld), loaded] = half
            Q[n_el + np.arange(n_ld), :, loaded] += half
        cache: dict[float, Array] = {}

        def W(tau: float, pc: Piece = pc, Q: Array = Q, cache: dict[float, Array] = cache) -> Array:
            key = round(tau / h, 9) if h else tau
            if key not in cache:
                cache[key] = van_loan(pc.A, Q, tau)
            return cache[key]

        def quad(z: Array, Wm: Array) -> Array:
            return np.asarray(np.einsum("i,mij,j->m", z, Wm, z))

        if pc.count == 0:
            carry += quad(pc.z_start, W(pc.length))
            continue
        s0 = pc.first * h - pc.start
        head = quad(pc.z_start, W(s0)) if s0 > 1e-15 else np.zeros(len(Q))
        base = carry + head
        seg = acc[:, pc.first : pc.first + pc.count]
        seg[:, 0] = base
        if pc.count > 1:
            assert pc.block is not None
            Zl = pc.block[:-1]  # time-major
            Wm = W(h)
            m, na = Wm.shape[0], Wm.shape[1]
            ZW = Zl @ np.ascontiguousarray(Wm.transpose(1, 0, 2).reshape(na, m * na))  # z_k^T W_m for every m
            per = np.einsum("kmj,kj->mk", ZW.reshape(-1, m, na), Zl)  # z_k^T W_m z_k for every interval
            seg[:, 1:] = base[:, None] + np.cumsum(per, axis=1)
        tail = pc.end - (pc.first + pc.count - 1) * h
        carry = seg[:, -1] + (quad(Z[:, -1], W(tail)) if tail > 1e-15 else 0.0)
    dissipated = {e: acc[j] for j, e in enumerate(model.element_names)}
    work = acc[n_el:].sum(axis=0) if n_ld else np.zeros(res.t.size)
    return EnergyHistory(kinetic=kinetic, elastic=elastic, dissipated=dissipated, external_work=work, initial=initial)


ANALYSIS = Analysis(peaks=_peaks, energy=_energy, extrema=_channel_extrema)
