# SPDX-License-Identifier: BSD-3-Clause
"""Force pulses: each shape is defined once, as closed-form segments in its peak force and duration.

The same definition (:meth:`Shaped.shape`) gives the piecewise form of a single run (:meth:`Pulse.segments`)
and, evaluated with arrays over scenarios, the modal form of the batch evaluator (:meth:`Shaped.batch_pieces`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]


@dataclass(frozen=True)
class Term:
    """One closed-form piece of a segment, in local time ``s = t - start``.

    ``kind == "poly"``: ``a + b*s``; ``kind == "sin"``: ``a*sin(w*s) + b*cos(w*s)``.
    """

    kind: str
    a: float
    b: float
    w: float = 0.0


@dataclass(frozen=True)
class Segment:
    """A time interval ``[start, end)`` on which the force is a sum of terms."""

    start: float
    end: float
    terms: tuple[Term, ...]

    def evaluate(self, t: ArrayLike, order: int = 0) -> Array:
        """The closed form's ``order``-th time derivative at times ``t`` [s], also outside ``[start, end)``."""
        return _eval_terms(self.terms, np.asarray(t, dtype=float) - self.start, order)


def _eval_terms(terms: Sequence[Term], s: Array, order: int) -> Array:
    """The terms' ``order``-th derivative at local times ``s``."""
    out = np.zeros_like(s)
    for tm in terms:
        if tm.kind == "poly":
            if order == 0:
                out += tm.a + tm.b * s
            elif order == 1:
                out += tm.b
        else:
            ws = tm.w * s
            sn, cs = np.sin(ws), np.cos(ws)
            if order == 0:
                out += tm.a * sn + tm.b * cs
            elif order == 1:
                out += tm.w * (tm.a * cs - tm.b * sn)
            else:
                sign = -1.0 if order % 4 in (2, 3) else 1.0
                out += sign * tm.w**order * (tm.a * sn + tm.b * cs if order % 2 == 0 else tm.a * cs - tm.b * sn)
    return out


class Pulse:
    """Base class of force pulses [N] over time [s]; zero outside their segments."""

    kind: str = ""

    def segments(self) -> tuple[Segment, ...]:
        """Closed-form pieces, ordered and non-overlapping."""
        raise NotImplementedError

    def breakpoints(self) -> Array:
        """Times where the closed form changes [s]."""
        segs = self.segments()
        return np.unique(np.array([x for s in segs for x in (s.start, s.end)], dtype=float))

    def evaluate(self, t: ArrayLike, order: int = 0) -> Array:
        """Force [N] (``order=0``) or its time derivatives at times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for seg in self.segments():
            mask = (t >= seg.start) & (t < seg.end)
            if mask.any():
                out[mask] = _eval_terms(seg.terms, t[mask] - seg.start, order)
        return out

    def __call__(self, t: ArrayLike) -> Array:
        return self.evaluate(t)

    def impulse(self) -> float:
        """Integral of the force over time [N s]."""
        total = 0.0
        for seg in self.segments():
            L = seg.end - seg.start
            for tm in seg.terms:
                if tm.kind == "poly":
                    total += tm.a * L + 0.5 * tm.b * L * L
                else:
                    total += (tm.a * (1 - math.cos(tm.w * L)) + tm.b * math.sin(tm.w * L)) / tm.w
        return total

    def to_dict(self) -> dict[str, object]:
        """Plain description of the pulse."""
        raise NotImplementedError


@dataclass(frozen=True)
class ModalPiece:
    """One piece of a pulse for S scenarios of the batch evaluator, on ``[start, start + length)``.

    Load ``l`` is ``Re(sum_r g[:, l, r] exp(nu[:, r] s)) + p0[:, l] + p1[:, l] s`` in local time ``s``.
    """

    start: Array  # (S,)
    length: Array  # (S,)
    nu: CArray  # (S, R)
    g: CArray  # (S, L, R)
    p0: Array  # (S, L)
    p1: Array  # (S, L)


def _check(peak_force: float, duration: float) -> tuple[float, float]:
    """Peak force and duration as floats, checked finite (and the duration > 0)."""
    F, T = float(peak_force), float(duration)
    if not math.isfinite(F):
        raise ValueError(f"peak_force must be finite, got {peak_force!r}")
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"duration must be finite and > 0, got {duration!r}")
    return F, T


@dataclass(frozen=True)
class Shaped(Pulse):
    """A pulse shape given by its peak force and duration: the base of the four shaped pulses."""

    peak_force: float
    duration: float

    def __post_init__(self) -> None:
        F, T = _check(self.peak_force, self.duration)
        object.__setattr__(self, "peak_force", F)
        object.__setattr__(self, "duration", T)

    @staticmethod
    def shape(F: Any, T: Any) -> tuple[Segment, ...]:
        """The closed form on the support, in peak force ``F`` and duration ``T``.

        Floats give the pulse's segments; arrays over scenarios (``F`` (S, L), ``T`` (S, 1)) the same
        segments with array bounds and coefficients, for :meth:`batch_pieces`.
        """
        raise NotImplementedError

    def segments(self) -> tuple[Segment, ...]:
        return self.shape(self.peak_force, self.duration)

    @classmethod
    def batch_pieces(cls, F: Array, T: Array) -> list[ModalPiece]:
        """The pulses of S scenarios (peak forces ``F`` (S, L), durations ``T`` (S,)) as exponential sums.

        ``a sin(w s) + b cos(w s)`` is the conjugate pair ``(b -+ i a) / 2 exp(+-i w s)``; a polynomial term
        goes to ``p0``, ``p1``.
        """
        S, L = F.shape
        out = []
        for seg in cls.shape(F, T[:, None]):
            nu: list[CArray] = []
            g: list[CArray] = []
            p0, p1 = np.zeros((S, L)), np.zeros((S, L))
            for tm in seg.terms:
                if tm.kind == "poly":
                    p0 = p0 + tm.a
                    p1 = p1 + tm.b
                else:
                    w = np.array(np.broadcast_to(tm.w, (S, 1))[:, 0], dtype=float)
                    nu += [1j * w, -1j * w]
                    g += [
                        np.broadcast_to(0.5 * (tm.b - 1j * tm.a), (S, L)),
                        np.broadcast_to(0.5 * (tm.b + 1j * tm.a), (S, L)),
                    ]
            start = np.array(np.broadcast_to(seg.start, (S, 1))[:, 0], dtype=float)
            length = np.array(np.broadcast_to(seg.end - seg.start, (S, 1))[:, 0], dtype=float)
            out.append(
                ModalPiece(
                    start,
                    length,
                    np.stack(nu, axis=1) if nu else np.zeros((S, 0), complex),
                    np.stack(g, axis=2) if g else np.zeros((S, L, 0), complex),
                    p0,
                    p1,
                )
            )
        return out

    def to_dict(self) -> dict[str, object]:
        return {"pulse": self.kind, "peak_force": self.peak_force, "duration": self.duration}


@dataclass(frozen=True)
class HalfSine(Shaped):
    """``F sin(pi t / T)`` on ``[0, T)``, the paper's pulse.

    Parameters
    ----------
    peak_force : float
        F [N].
    duration : float
        T [s].

    Examples
    --------
    >>> round(float(HalfSine(72000.0, 0.2)(0.1)), 6)
    72000.0
    """

    kind = "half_sine"

    @staticmethod
    def shape(F: Any, T: Any) -> tuple[Segment, ...]:
        return (Segment(0.0, T, (Term("sin", F, 0.0, math.pi / T),)),)


@dataclass(frozen=True)
class Haversine(Shaped):
    """``F sin^2(pi t / T)`` on ``[0, T)``."""

    kind = "haversine"

    @staticmethod
    def shape(F: Any, T: Any) -> tuple[Segment, ...]:
        return (Segment(0.0, T, (Term("poly", F / 2, 0.0), Term("sin", 0.0, -F / 2, 2 * math.pi / T))),)


@dataclass(frozen=True)
class Triangular(Shaped):
    """Symmetric triangle on ``[0, T)`` peaking at ``F`` at ``T/2``."""

    kind = "triangular"

    @staticmethod
    def shape(F: Any, T: Any) -> tuple[Segment, ...]:
        h = T / 2
        return (Segment(0.0, h, (Term("poly", 0.0, F / h),)), Segment(h, T, (Term("poly", F, -F / h),)))


@dataclass(frozen=True)
class Rectangular(Shaped):
    """Constant ``F`` on ``[0, T)``."""

    kind = "rectangular"

    @staticmethod
    def shape(F: Any, T: Any) -> tuple[Segment, ...]:
        return (Segment(0.0, T, (Term("poly", F, 0.0),)),)


@dataclass(frozen=True, init=False)
class Tabulated(Pulse):
    """Piecewise-linear force through ``(time, force)`` points, zero before the first and after the last.

    Parameters
    ----------
    times : array_like, shape (k,)
        Strictly increasing times [s], ``times[0] >= 0``, k >= 2.
    forces : array_like, shape (k,)
        Forces [N].
    """

    times: tuple[float, ...]
    forces: tuple[float, ...]
    kind = "tabulated"

    def __init__(self, times: ArrayLike, forces: ArrayLike) -> None:
        t = np.asarray(times, dtype=float).ravel()
        f = np.asarray(forces, dtype=float).ravel()
        if t.shape != f.shape or t.size < 2:
            raise ValueError("tabulated pulse needs at least two (time, force) points of equal length")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f))):
            raise ValueError("tabulated pulse times and forces must be finite")
        if t[0] < 0 or np.any(np.diff(t) <= 0):
            raise ValueError("tabulated pulse times must start at >= 0 and increase strictly")
        object.__setattr__(self, "times", tuple(t.tolist()))
        object.__setattr__(self, "forces", tuple(f.tolist()))

    @property
    def peak_force(self) -> float:
        """Largest absolute force [N]."""
        return float(np.max(np.abs(self.forces)))

    @property
    def duration(self) -> float:
        """Time of the last point [s]."""
        return self.times[-1]

    def segments(self) -> tuple[Segment, ...]:
        t, f = self.times, self.forces
        return tuple(
            Segment(t[i], t[i + 1], (Term("poly", f[i], (f[i + 1] - f[i]) / (t[i + 1] - t[i])),))
            for i in range(len(t) - 1)
        )

    def to_dict(self) -> dict[str, object]:
        return {"pulse": self.kind, "samples": [list(p) for p in zip(self.times, self.forces, strict=True)]}


#: The shaped pulses by kind; each has a batch (modal) form.
SHAPES: dict[str, type[Shaped]] = {
    "half_sine": HalfSine,
    "haversine": Haversine,
    "triangular": Triangular,
    "rectangular": Rectangular,
}
PULSE_KINDS = ("half_sine", "haversine", "triangular", "rectangular", "tabulated")


def make_pulse(
    kind: str, *, peak_force: float = 0.0, duration: float = 0.0, samples: Sequence[Sequence[float]] | None = None
) -> Pulse:
    """Build a pulse by its kind name (one of ``PULSE_KINDS``)."""
    if kind == "tabulated":
        if samples is None:
            raise ValueError("tabulated pulse needs samples")
        arr = np.asarray(samples, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError("samples must be a list of [time, force] pairs")
        return Tabulated(arr[:, 0], arr[:, 1])
    if kind not in SHAPES:
        raise ValueError(f"unknown pulse kind {kind!r}; expected one of {PULSE_KINDS}")
    return SHAPES[kind](peak_force, duration)
