# SPDX-License-Identifier: BSD-3-Clause
"""Pulse pieces as autonomous exosystems ``w' = S w``, ``u = G w``: shared by the linear and the event solver.

On every interval between pulse breakpoints each load is a sum of closed-form terms; each term is the output
of a two-state exosystem (``[1, s]`` for a constant or ramp, ``[sin ws, cos ws]`` for a sinusoid), so that the
state augmented with ``w`` follows a matrix exponential exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .model import Load
from .pulses import Term

Array = NDArray[np.float64]


@dataclass
class ExoPiece:
    """An interval ``[start, end)`` on which every load is ``u = G @ w`` with ``w' = S w``."""

    start: float
    end: float
    S: Array  # exosystem matrix, (2p, 2p)
    w0: Array  # exosystem state at ``start``, (2p,)
    G: Array  # (n_loads, 2p)


def _shift(term: Term, delta: float) -> Term:
    """The term in the local time of a point ``delta`` after its segment's start."""
    if delta == 0.0:
        return term
    if term.kind == "poly":
        return Term("poly", term.a + term.b * delta, term.b)
    c, s = math.cos(term.w * delta), math.sin(term.w * delta)
    return Term("sin", term.a * c - term.b * s, term.a * s + term.b * c, term.w)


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
