# SPDX-License-Identifier: BSD-3-Clause
"""Piecewise-linear element laws (crush, contact), their state codes, and the network that carries them."""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .model import BARRIER, Body, Element, Load, Network, check_ends, deformation_map, finite

Array = NDArray[np.float64]

#: element state codes in :attr:`HybridResult.state` histories
OPEN, ELASTIC, PLASTIC, UNLOADING, LOCKED = 0, 1, 2, 3, 4
STATE_NAMES = ("open", "elastic", "plastic", "unloading", "locked")
#: the kinds of switching event: an element closes or opens, yields, passes a backbone breakpoint, unloads
#: (elastically, or locks under rigid unloading), or reloads onto its backbone
EVENT_KINDS = ("contact", "separation", "yield", "breakpoint", "unload", "lock", "reload")


class Event(NamedTuple):
    """One switching event of one element: ``time`` [s], its state names ``before`` and ``after``, its ``kind``
    (one of ``EVENT_KINDS``) and, for a crush element, its backbone ``segment`` after the event."""

    time: float
    element: str
    before: str
    after: str
    kind: str
    segment: int = 0


def event_kind(before: int, after: int) -> str:
    """The kind of a switch between two state codes (a segment change in one loading state is a breakpoint)."""
    if after == OPEN:
        return "separation"
    if before == OPEN:
        return "contact"
    if after == LOCKED:
        return "lock"
    if after == UNLOADING:
        return "unload"
    if before in (UNLOADING, LOCKED):
        return "reload"
    return "yield" if (before, after) == (ELASTIC, PLASTIC) else "breakpoint"


@dataclass(frozen=True)
class ElasticPlastic:
    """A crush element: hysteretic elastic-plastic spring with optional parallel damping.

    The loading (backbone) curve is either bilinear (``stiffness`` up to ``yield_force``, then
    ``hardening_stiffness``) or a piecewise-linear ``curve`` of (deformation, force) points starting
    at deformation 0; its last segment extends linearly. A ``curve`` whose first force is > 0 is
    rigid until that force (rigid-plastic onset). Unloading and reloading follow
    ``unloading_stiffness`` from the largest deformation reached; the element carries no tension
    and opens below its permanent set. ``unloading_stiffness = inf`` is rigid unloading: the element
    locks at its largest deformation and holds any force between 0 and the backbone force.

    Parameters
    ----------
    name, front, rear : str
        Element name and ends (``front`` may be ``"barrier"``, ``rear`` may be ``"ground"``).
    stiffness : float, optional
        Initial loading stiffness [N/m], > 0 (bilinear form).
    yield_force : float, optional
        Force [N] at which the bilinear curve yields; None means no yield.
    hardening_stiffness : float
        Slope after yield [N/m], >= 0.
    curve : sequence of (float, float), optional
        Backbone points (deformation [m], force [N]) instead of the bilinear form.
    unloading_stiffness : float
        Unloading and reloading slope [N/m], >= every backbone slope; ``inf`` for rigid.
    damping : float
        Parallel dashpot [N s/m], >= 0; acts only while the element is closed.
    """

    name: str
    front: str
    rear: str
    stiffness: float | None = None
    yield_force: float | None = None
    hardening_stiffness: float = 0.0
    curve: tuple[tuple[float, float], ...] | None = None
    unloading_stiffness: float = math.inf
    damping: float = 0.0
    law = "elastic_plastic"
    points: tuple[float, ...] = field(init=False, repr=False)
    forces: tuple[float, ...] = field(init=False, repr=False)
    slopes: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        check_ends(self.name, self.front, self.rear)
        nm = self.name
        object.__setattr__(self, "damping", finite(f"{nm}.damping", self.damping, nonnegative=True))
        if (self.curve is None) == (self.stiffness is None):
            raise ValueError(f"element {nm!r}: give either stiffness (bilinear) or curve")
        if self.curve is None:
            assert self.stiffness is not None
            k = finite(f"{nm}.stiffness", self.stiffness, positive=True)
            kh = finite(f"{nm}.hardening_stiffness", self.hardening_stiffness, nonnegative=True)
            if self.yield_force is None:
                d, f, s = [0.0], [0.0], [k]
            else:
                fy = finite(f"{nm}.yield_force", self.yield_force, positive=True)
                d, f, s = [0.0, fy / k], [0.0, fy], [k, kh]
        else:
            pts = np.asarray(self.curve, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
                raise ValueError(f"element {nm!r}: curve needs at least two (deformation, force) points")
            if not np.all(np.isfinite(pts)):
                raise ValueError(f"element {nm!r}: curve points must be finite")
            if pts[0, 0] != 0.0 or np.any(np.diff(pts[:, 0]) <= 0):
                raise ValueError(f"element {nm!r}: curve deformations must start at 0 and increase strictly")
            if np.any(pts[:, 1] < 0):
                raise ValueError(f"element {nm!r}: curve forces must be >= 0 (no tension)")
            slopes = np.diff(pts[:, 1]) / np.diff(pts[:, 0])
            if pts[0, 1] > 0 and not math.isinf(float(self.unloading_stiffness)):
                raise ValueError(
                    f"element {nm!r}: a curve that starts at a force > 0 (rigid onset) needs rigid "
                    "unloading (unloading_stiffness = inf)"
                )
            if slopes[-1] < 0:
                raise ValueError(f"element {nm!r}: the last curve segment must not soften (it extends forever)")
            d, f, s = pts[:-1, 0].tolist(), pts[:-1, 1].tolist(), slopes.tolist()
            object.__setattr__(self, "curve", tuple((float(a), float(b)) for a, b in pts))
        ku = float(self.unloading_stiffness)
        if math.isnan(ku) or ku < max(s) or ku <= 0:
            raise ValueError(
                f"element {nm!r}: unloading_stiffness must be >= every loading slope ({max(s):g} N/m), got {ku!r}"
            )
        object.__setattr__(self, "unloading_stiffness", ku)
        object.__setattr__(self, "points", tuple(d))
        object.__setattr__(self, "forces", tuple(f))
        object.__setattr__(self, "slopes", tuple(s))

    @property
    def rigid_unloading(self) -> bool:
        """True when the element locks instead of unloading elastically."""
        return math.isinf(self.unloading_stiffness)

    def segment(self, deformation: float) -> int:
        """Index of the backbone segment holding ``deformation``."""
        return max(0, bisect.bisect_right(self.points, deformation) - 1)

    def backbone(self, deformation: float) -> float:
        """Loading-curve force [N] at ``deformation`` >= 0."""
        i = self.segment(deformation)
        return self.forces[i] + self.slopes[i] * (deformation - self.points[i])

    def permanent_set(self, max_deformation: float) -> float:
        """Deformation [m] at which the element opens after reaching ``max_deformation``."""
        if max_deformation <= 0.0:
            return 0.0
        return max(0.0, max_deformation - self.backbone(max_deformation) / self.unloading_stiffness)


@dataclass(frozen=True)
class Contact:
    """A unilateral Kelvin contact: ``F = max(0, k (d - gap) + c d')`` while closed, 0 while open.

    It closes when the deformation reaches ``gap`` and opens when its force falls to zero.

    Parameters
    ----------
    name, front, rear : str
        Element name and ends.
    stiffness : float
        Contact stiffness [N/m], >= 0.
    damping : float
        Contact damping [N s/m], >= 0.
    gap : float
        Initial clearance [m], >= 0.
    """

    name: str
    front: str
    rear: str
    stiffness: float = 0.0
    damping: float = 0.0
    gap: float = 0.0
    law = "contact"

    def __post_init__(self) -> None:
        check_ends(self.name, self.front, self.rear)
        object.__setattr__(self, "stiffness", finite(f"{self.name}.stiffness", self.stiffness, nonnegative=True))
        object.__setattr__(self, "damping", finite(f"{self.name}.damping", self.damping, nonnegative=True))
        object.__setattr__(self, "gap", finite(f"{self.name}.gap", self.gap, nonnegative=True))


AnyElement = Element | ElasticPlastic | Contact


def law_of(e: AnyElement) -> str:
    """``linear``, ``elastic_plastic`` or ``contact``."""
    return "linear" if isinstance(e, Element) else e.law


@dataclass(frozen=True)
class NonlinearModel(Network):
    """A lumped network with piecewise-linear elements, loads and an optional rigid barrier.

    Parameters
    ----------
    bodies : sequence of Body
    elements : sequence of Element, ElasticPlastic or Contact
    loads : sequence of Load, optional
    reference_body : str, optional
        Body whose approach to the barrier is the dynamic crush; default ``"chassis"`` if present,
        else the heaviest body.
    """

    bodies: Sequence[Body]
    elements: Sequence[AnyElement]
    loads: Sequence[Load] = ()
    reference_body: str | None = None
    D: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._freeze_and_check()
        bodies, elements = self.bodies, self.elements
        names = [b.name for b in bodies]
        ref = self.reference_body
        if ref is None:
            ref = "chassis" if "chassis" in names else max(bodies, key=lambda b: b.mass).name
        elif ref not in names:
            raise ValueError(f"reference_body {ref!r} is not a body")
        object.__setattr__(self, "reference_body", ref)
        object.__setattr__(self, "D", deformation_map(names, [(e.front, e.rear) for e in elements]))
        kmax = max((_max_rate(e) for e in elements), default=0.0)
        cmax = max((e.damping for e in elements), default=0.0)
        with np.errstate(over="ignore"):
            ok = math.isfinite(kmax / float(self.masses.min())) and math.isfinite(cmax / float(self.masses.min()))
        if not ok:
            raise ValueError("stiffness/mass or damping/mass ratios overflow; check the magnitudes")

    @property
    def no_tension(self) -> tuple[int, ...]:
        """Indices of the elements that carry no tension (crush and contact elements)."""
        return tuple(j for j, e in enumerate(self.elements) if not isinstance(e, Element))

    @property
    def barrier_elements(self) -> tuple[int, ...]:
        """Indices of the elements that touch the barrier."""
        return tuple(j for j, e in enumerate(self.elements) if e.front == BARRIER)

    @property
    def is_linear(self) -> bool:
        """True when every element is linear."""
        return all(isinstance(e, Element) for e in self.elements)


def _max_rate(e: AnyElement) -> float:
    """The element's largest spring rate [N/m] (its stiffest branch)."""
    if isinstance(e, ElasticPlastic):
        return max(e.slopes) if e.rigid_unloading else e.unloading_stiffness
    return float(e.stiffness)
