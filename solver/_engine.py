"""Exact piecewise propagation of ``z' = A z + Bz u(t)`` on a uniform output grid.

On every interval where each load is a closed-form term, the input is the output of an
autonomous linear exosystem ``w' = S w``; the augmented state ``[z, w]`` then follows
``expm(A_aug s)`` exactly, so samples carry no time-step error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ._kernels import balance, doubling, exo_exp, expm
from ._model import LinearModel, Load
from ._pulses import Term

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
        return self.end - self.start

    def phi(self, tau: float) -> Array:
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


def _shift(term: Term, delta: float) -> Term:
    if delta == 0.0:
        return term
    if term.kind == "poly":
        return Term("poly", term.a + term.b * delta, term.b)
    c, s = math.cos(term.w * delta), math.sin(term.w * delta)
    return Term("sin", term.a * c - term.b * s, term.a * s + term.b * c, term.w)


@dataclass
class ExoPiece:
    """An interval ``[start, end)`` on which every load is ``u = G @ w`` with ``w' = S w``."""

    start: float
    end: float
    S: Array  # exosystem matrix, (2p, 2p)
    w0: Array  # exosystem state at ``start``, (2p,)
    G: Array  # (n_loads, 2p)


def exo_pieces(loads: Sequence[Load], end_time: float, extra_cuts: Sequence[float] = ()) -> list[ExoPiece]:
    """Split ``[0, end_time]`` at every pulse breakpoint and build each interval's exosystem."""
    cuts = {0.0, float(end_time)}
    seglists = [ld.pulse.segments() for ld in loads]
    for x in [*extra_cuts, *(y for segs in seglists for sg in segs for y in (sg.start, sg.end))]:
        if 0.0 < x < end_time:
            cuts.add(float(x))
    edges = sorted(cuts)
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        terms: list[tuple[int, Term]] = []
        for li, segs in enumerate(seglists):
            for sg in segs:
                if sg.start <= a < sg.end:
                    terms.extend((li, _shift(tm, a - sg.start)) for tm in sg.terms)
        p = len(terms)
        S = np.zeros((2 * p, 2 * p))
        w0 = np.zeros(2 * p)
        G = np.zeros((len(loads), 2 * p))
        for j, (li, tm) in enumerate(terms):
            i0 = 2 * j
            if tm.kind == "poly":
                S[i0 + 1, i0] = 1.0  # d/ds [1, s] = [0, 1]
                w0[i0] = 1.0
            else:
                S[i0, i0 + 1] = tm.w  # d/ds [sin, cos] = w [cos, -sin]
                S[i0 + 1, i0] = -tm.w
                w0[i0 + 1] = 1.0
            G[li, i0] = tm.a
            G[li, i0 + 1] = tm.b
        out.append(ExoPiece(a, b, S, w0, G))
    return out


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
    """``W = int_0^tau expm(A s).T Q expm(A s) ds`` by Van Loan's block exponential.

    ``Q`` may be a stack (m, n, n); the result then has the same shape.
    """
    n = A.shape[0]
    Qs = Q[None] if Q.ndim == 2 else Q
    H = np.zeros((Qs.shape[0], 2 * n, 2 * n))
    H[:, :n, :n] = -A.T
    H[:, :n, n:] = Qs
    H[:, n:, n:] = A
    E = sla.expm(H * tau)
    W = np.einsum("mji,mjk->mik", E[:, n:, n:], E[:, :n, n:])
    return W[0] if Q.ndim == 2 else W
