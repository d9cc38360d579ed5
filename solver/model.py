# SPDX-License-Identifier: BSD-3-Clause
"""Bodies, linear elements, loads and the assembled linear network; validation shared by every model."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .pulses import Pulse

GROUND = "ground"
BARRIER = "barrier"
FIXED = (GROUND, BARRIER)


def finite(name: str, value: float, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as a float, checked finite (and > 0 or >= 0 if asked); raises ValueError naming it."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and value < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return value


@dataclass(frozen=True)
class Body:
    """A rigid lumped mass moving along the impact axis.

    Parameters
    ----------
    name : str
        Stable name used in output channels (``<name>.displacement``).
    mass : float
        Mass [kg], > 0.
    initial_displacement : float, optional
        Displacement at t = 0 [m], positive rearward (the direction of the force).
    initial_velocity : float, optional
        Velocity at t = 0 [m/s], positive rearward.
    """

    name: str
    mass: float
    initial_displacement: float = 0.0
    initial_velocity: float = 0.0

    def __post_init__(self) -> None:
        if not self.name or self.name in FIXED or "." in self.name:
            raise ValueError(f"body name {self.name!r} is invalid (non-empty, not 'ground' or 'barrier', no '.')")
        object.__setattr__(self, "mass", finite(f"{self.name}.mass", self.mass, positive=True))
        object.__setattr__(
            self, "initial_displacement", finite(f"{self.name}.initial_displacement", self.initial_displacement)
        )
        object.__setattr__(self, "initial_velocity", finite(f"{self.name}.initial_velocity", self.initial_velocity))


def check_ends(name: str, front: str, rear: str) -> None:
    """Validate an element's name and ends (raises ValueError)."""
    if not name or "." in name:
        raise ValueError(f"element name {name!r} is invalid (non-empty, no '.')")
    if front == rear:
        raise ValueError(f"element {name!r} joins {front!r} to itself")
    if front == GROUND:
        raise ValueError(f"element {name!r}: ground may only be the rear end")
    if rear == BARRIER:
        raise ValueError(f"element {name!r}: the barrier may only be the front end")
    if front == BARRIER and rear == GROUND:
        raise ValueError(f"element {name!r} joins two fixed points")


def deformation_map(names: Sequence[str], ends: Sequence[tuple[str, str]]) -> NDArray[np.float64]:
    """``D`` with ``deformation = D @ x``: +1 at the front body, -1 at the rear body (fixed ends omitted)."""
    index = {b: i for i, b in enumerate(names)}
    D = np.zeros((len(ends), len(names)))
    for j, (front, rear) in enumerate(ends):
        if front not in FIXED:
            D[j, index[front]] = 1.0
        if rear not in FIXED:
            D[j, index[rear]] = -1.0
    return D


@dataclass(frozen=True)
class Element:
    """A linear spring in parallel with a linear dashpot.

    The deformation is ``x[front] - x[rear]`` (positive in compression when the front
    body moves rearward more than the rear one); the force ``k*d + c*d'`` is positive
    in compression. ``rear`` may be ``"ground"`` (fixed behind the vehicle) and ``front`` may be
    ``"barrier"`` (a rigid wall in front of it); both are fixed at x = 0.

    Parameters
    ----------
    name : str
        Stable name used in output channels (``<name>.force``).
    front, rear : str
        Names of the joined bodies; ``rear`` may be ``"ground"``, ``front`` may be ``"barrier"``.
    stiffness : float
        Spring rate k [N/m], >= 0.
    damping : float
        Dashpot coefficient c [N s/m], >= 0.
    """

    name: str
    front: str
    rear: str
    stiffness: float = 0.0
    damping: float = 0.0

    def __post_init__(self) -> None:
        check_ends(self.name, self.front, self.rear)
        object.__setattr__(self, "stiffness", finite(f"{self.name}.stiffness", self.stiffness, nonnegative=True))
        object.__setattr__(self, "damping", finite(f"{self.name}.damping", self.damping, nonnegative=True))


@dataclass(frozen=True)
class Load:
    """An external force pulse acting on one body, positive rearward.

    Parameters
    ----------
    body : str
        Name of the loaded body.
    pulse : Pulse
        Force history [N] over time [s].
    """

    body: str
    pulse: Pulse


class Network:
    """Validation, labels and initial conditions shared by every model (``bodies``, ``elements``, ``loads``)."""

    bodies: Sequence[Body]
    elements: Sequence[Any]
    loads: Sequence[Load]

    def _freeze_and_check(self) -> None:
        """Store the sequences as tuples; reject empty models, duplicate names and dangling references."""
        bodies, elements, loads = tuple(self.bodies), tuple(self.elements), tuple(self.loads)
        if not bodies:
            raise ValueError("a model needs at least one body")
        object.__setattr__(self, "bodies", bodies)
        object.__setattr__(self, "elements", elements)
        object.__setattr__(self, "loads", loads)
        index: set[str] = set()
        for b in bodies:
            if b.name in index:
                raise ValueError(f"duplicate body name {b.name!r}")
            index.add(b.name)
        names: set[str] = set()
        for e in elements:
            if e.name in names:
                raise ValueError(f"duplicate element name {e.name!r}")
            names.add(e.name)
            for end in (e.front, e.rear):
                if end not in FIXED and end not in index:
                    raise ValueError(f"element {e.name!r} references unknown body {end!r}")
        for ld in loads:
            if ld.body not in index:
                raise ValueError(f"load references unknown body {ld.body!r}")

    @property
    def body_names(self) -> tuple[str, ...]:
        """Body names in matrix order."""
        return tuple(b.name for b in self.bodies)

    @property
    def element_names(self) -> tuple[str, ...]:
        """Element names in the order of ``D``'s rows."""
        return tuple(e.name for e in self.elements)

    @property
    def masses(self) -> NDArray[np.float64]:
        """Body masses [kg]."""
        return np.array([b.mass for b in self.bodies], dtype=float)

    @property
    def x0(self) -> NDArray[np.float64]:
        """Initial displacements [m]."""
        return np.array([b.initial_displacement for b in self.bodies], dtype=float)

    @property
    def v0(self) -> NDArray[np.float64]:
        """Initial velocities [m/s]."""
        return np.array([b.initial_velocity for b in self.bodies], dtype=float)


@dataclass(frozen=True)
class LinearModel(Network):
    """A linear lumped-parameter network: ``M x'' + C x' + K x = B u(t)``.

    Parameters
    ----------
    bodies : sequence of Body
    elements : sequence of Element
    loads : sequence of Load, optional

    Attributes
    ----------
    M, C, K : ndarray, shape (n, n)
        Mass [kg], damping [N s/m] and stiffness [N/m] matrices.
    B : ndarray, shape (n, n_loads)
        Load distribution (1 at the loaded body).
    D : ndarray, shape (n_elements, n)
        Deformation map: ``deformation = D @ x``.

    Examples
    --------
    >>> from solver import Body, Element, LinearModel
    >>> m = LinearModel([Body("a", 1.0)], [Element("s", "a", "ground", 4.0, 0.0)])
    >>> float(m.K[0, 0])
    4.0
    """

    bodies: Sequence[Body]
    elements: Sequence[Element]
    loads: Sequence[Load] = ()
    M: NDArray[np.float64] = field(init=False, repr=False)
    C: NDArray[np.float64] = field(init=False, repr=False)
    K: NDArray[np.float64] = field(init=False, repr=False)
    B: NDArray[np.float64] = field(init=False, repr=False)
    D: NDArray[np.float64] = field(init=False, repr=False)
    A_state: NDArray[np.float64] = field(init=False, repr=False)
    B_state: NDArray[np.float64] = field(init=False, repr=False)
    z0_state: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._freeze_and_check()
        bodies, elements, loads = self.bodies, self.elements, self.loads
        n = len(bodies)
        D = deformation_map([b.name for b in bodies], [(e.front, e.rear) for e in elements])
        k = np.array([e.stiffness for e in elements])
        c = np.array([e.damping for e in elements])
        index = {b.name: i for i, b in enumerate(bodies)}
        B = np.zeros((n, len(loads)))
        for j, ld in enumerate(loads):
            B[index[ld.body], j] = 1.0
        object.__setattr__(self, "M", np.diag([b.mass for b in bodies]))
        object.__setattr__(self, "K", D.T @ (k[:, None] * D))
        object.__setattr__(self, "C", D.T @ (c[:, None] * D))
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "D", D)
        minv = 1.0 / np.array([b.mass for b in bodies])
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        with np.errstate(over="ignore", invalid="ignore"):
            A[n:, :n] = -minv[:, None] * self.K
            A[n:, n:] = -minv[:, None] * self.C
        Bz = np.zeros((2 * n, len(loads)))
        Bz[n:, :] = minv[:, None] * B
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(Bz))):
            raise ValueError("stiffness/mass or damping/mass ratios overflow; check the magnitudes")
        object.__setattr__(self, "A_state", A)
        object.__setattr__(
            self,
            "z0_state",
            np.array([b.initial_displacement for b in bodies] + [b.initial_velocity for b in bodies], dtype=float),
        )
        object.__setattr__(self, "B_state", Bz)

    @property
    def stiffnesses(self) -> NDArray[np.float64]:
        """Element spring rates [N/m]."""
        return np.array([e.stiffness for e in self.elements], dtype=float)

    @property
    def dampings(self) -> NDArray[np.float64]:
        """Element dashpot coefficients [N s/m]."""
        return np.array([e.damping for e in self.elements], dtype=float)

    def element_deformation(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Element deformations [m] from body displacements ``x`` (n_bodies, ...)."""
        return self.D @ x

    def element_force(self, x: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Element forces [N] from body displacements and velocities (n_bodies, ...)."""
        return self.stiffnesses[:, None] * (self.D @ x) + self.dampings[:, None] * (self.D @ v)

    @property
    def initial_energy(self) -> float:
        """Kinetic plus elastic energy at t = 0 [J]."""
        k = self.stiffnesses
        return float(0.5 * np.diag(self.M) @ self.v0**2 + 0.5 * k @ (self.D @ self.x0) ** 2)

    def state_matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """First-order form ``z' = A z + Bz u`` with ``z = [x, v]`` (copies)."""
        return self.A_state.copy(), self.B_state.copy()
