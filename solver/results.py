# SPDX-License-Identifier: BSD-3-Clause
"""Result types: labelled time histories, exact extrema, energy bookkeeping, impact metrics.

A result computes its peaks, energy and impact metrics on first access, with the functions of the solver that
made it (:class:`Analysis`); this module imports no solver.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .laws import STATE_NAMES, Event, NonlinearModel
from .model import LinearModel

Array = NDArray[np.float64]

BODY_QUANTITIES = ("displacement", "velocity", "acceleration")
ELEMENT_QUANTITIES = ("deformation", "force")
PEAK_KEYS = tuple(f"{p}{q}" for q in BODY_QUANTITIES for p in ("max_", "t_max_", "min_", "t_min_"))


@dataclass(frozen=True)
class Extremum:
    """A located extremum: ``value`` at time ``time`` [s]."""

    value: float
    time: float


class Labelled:
    """Row labels and status of a result (needs ``model`` and ``status``)."""

    model: Any
    status: int

    @property
    def success(self) -> bool:
        """True when ``status == 0``."""
        return self.status == 0

    @property
    def body_names(self) -> tuple[str, ...]:
        """Body names, the rows of the body histories."""
        return tuple(self.model.body_names)

    @property
    def element_names(self) -> tuple[str, ...]:
        """Element names, the rows of the element histories."""
        return tuple(self.model.element_names)

    @property
    def channel_names(self) -> tuple[str, ...]:
        """Names of every body and element channel, ``<name>.<quantity>``."""
        names = [f"{b}.{q}" for q in BODY_QUANTITIES for b in self.body_names]
        names += [f"{e}.{q}" for q in ELEMENT_QUANTITIES for e in self.element_names]
        return tuple(names)


@dataclass(frozen=True)
class EnergyHistory:
    """Energy terms [J] on the sample grid.

    ``residual = kinetic + elastic_total + dissipated_total - initial - external_work``;
    it is a check (each term is computed independently), ideally zero.
    """

    kinetic: Array
    elastic: dict[str, Array]
    dissipated: dict[str, Array]
    external_work: Array
    initial: float
    plastic: dict[str, Array] = field(default_factory=dict)

    @property
    def plastic_total(self) -> Array:
        """Plastic energy of all elements [J]."""
        return np.sum(list(self.plastic.values()), axis=0) if self.plastic else np.zeros_like(self.kinetic)

    @property
    def elastic_total(self) -> Array:
        """Recoverable energy of all elements [J]."""
        return np.sum(list(self.elastic.values()), axis=0) if self.elastic else np.zeros_like(self.kinetic)

    @property
    def dissipated_total(self) -> Array:
        """Energy dissipated by all dampers [J]."""
        return np.sum(list(self.dissipated.values()), axis=0) if self.dissipated else np.zeros_like(self.kinetic)

    @property
    def residual(self) -> Array:
        """The balance's residual [J], ideally zero."""
        return (
            self.kinetic
            + self.elastic_total
            + self.dissipated_total
            + self.plastic_total
            - self.initial
            - self.external_work
        )

    def as_channels(self) -> dict[str, Array]:
        """The terms as channels: totals, then per element (``elastic.<element>``...)."""
        out = {
            "kinetic": self.kinetic,
            "elastic": self.elastic_total,
            "dissipated": self.dissipated_total,
            "external_work": self.external_work,
            "residual": self.residual,
        }
        out.update({f"elastic.{k}": v for k, v in self.elastic.items()})
        out.update({f"dissipated.{k}": v for k, v in self.dissipated.items()})
        if self.plastic:
            out["plastic"] = self.plastic_total
            out.update({f"plastic.{k}": v for k, v in self.plastic.items()})
        return out


@dataclass(frozen=True)
class Peaks:
    """Extrema of every channel and derived metrics.

    Attributes
    ----------
    max, min : dict of str to Extremum
        Per channel (``chassis.displacement``...), the exact supremum / infimum and its time.
    settling_time : dict of str to float or None
        Per body: last time [s] the displacement is outside a band of 2 % of its peak
        magnitude around its final value; None if it is still outside that band in the last
        5 % of the run (not demonstrably settled).
    absorbed_energy : dict of str to float
        Per element: largest energy it holds over the run [J], elastic plus dissipated (plus plastic), the
        integral of its force times its deformation rate located between samples.
    dissipated_energy : dict of str to float
        Per element: energy dissipated by its damper over the run [J].
    plastic_energy : dict of str to float
        Per element: plastic (hysteretic) energy absorbed over the run [J]; empty for linear models.
    permanent_set : dict of str to float
        Per elastic-plastic element: deformation at which it opens at the end of the run [m].
    max_external_work : Extremum or None
        Largest work of the loads over the run [J] and its time [s], located between samples.
    total_absorbed_energy : Extremum or None
        Largest energy all the elements hold together over the run [J] and its time [s] (crush models).
    absorbed_at_total : dict of str to float
        Per element: the energy it holds at that time [J]; they sum to ``total_absorbed_energy``.
    """

    max: dict[str, Extremum]
    min: dict[str, Extremum]
    settling_time: dict[str, float | None]
    absorbed_energy: dict[str, float]
    dissipated_energy: dict[str, float]
    plastic_energy: dict[str, float] = field(default_factory=dict)
    permanent_set: dict[str, float] = field(default_factory=dict)
    max_external_work: Extremum | None = None
    total_absorbed_energy: Extremum | None = None
    absorbed_at_total: dict[str, float] = field(default_factory=dict)

    def body(self, name: str) -> dict[str, float]:
        """The twelve standard metrics of a body (``max_displacement``, ``t_max_displacement``...)."""
        out: dict[str, float] = {}
        for q in BODY_QUANTITIES:
            hi, lo = self.max[f"{name}.{q}"], self.min[f"{name}.{q}"]
            out.update({f"max_{q}": hi.value, f"t_max_{q}": hi.time, f"min_{q}": lo.value, f"t_min_{q}": lo.time})
        return out


@dataclass(frozen=True)
class ImpactMetrics:
    """Barrier-impact measures of the reference body (all None without a barrier).

    Attributes
    ----------
    reference_body : str
    impact_speed : float
        Approach speed of the reference body at first contact [m/s].
    time_of_contact : float
        First time any barrier element is closed [s].
    dynamic_crush : float
        Largest approach of the reference body toward the barrier after contact [m].
    time_of_dynamic_crush : float
        When it occurs (zero relative velocity) [s].
    time_of_separation : float or None
        First time after the dynamic crush that the reference body leaves the wall: no chain of closed elements
        joins it to the barrier any more [s]; None if still in contact at the end.
    rebound_velocity : float
        Reference-body velocity away from the barrier at separation, or at the end if none [m/s]; 0 when at
        rest to 1e-12 of the impact speed.
    coefficient_of_restitution : float
        ``rebound_velocity / impact_speed`` [-].
    permanent_crush : float or None
        Static crush [m]: the reference body's approach toward the barrier when it leaves the wall, its elastic
        spring-back done; at the end of the run when only locked (rigidly unloaded) elements hold it there;
        None when the run ends before either.
    peak_deceleration : float
        Largest deceleration of the reference body [m/s^2], exact between samples; computed on first use from
        the result's peaks, as the absorbed energy is.
    time_of_peak_deceleration : float
        When it occurs [s].
    absorbed_energy : float
        Largest energy the elements hold together over the run [J] (elastic, damper and plastic); computed on
        first use from the result's peaks.
    time_of_absorbed_energy : float
        When it occurs [s].
    absorbed_energy_by_element : dict of str to float
        What each element holds at that time [J]; they sum to ``absorbed_energy``.
    """

    reference_body: str
    impact_speed: float
    time_of_contact: float
    dynamic_crush: float
    time_of_dynamic_crush: float
    time_of_separation: float | None
    rebound_velocity: float
    coefficient_of_restitution: float
    permanent_crush: float | None
    result: HybridResult = field(repr=False, compare=False)

    @property
    def peak_deceleration(self) -> float:
        """Largest deceleration of the reference body [m/s^2]."""
        return self.result.peaks.max[f"{self.reference_body}.acceleration"].value

    @property
    def time_of_peak_deceleration(self) -> float:
        """When it occurs [s]."""
        return self.result.peaks.max[f"{self.reference_body}.acceleration"].time

    @property
    def absorbed_energy(self) -> float:
        """Largest energy the elements hold together [J]."""
        total = self.result.peaks.total_absorbed_energy
        assert total is not None
        return total.value

    @property
    def time_of_absorbed_energy(self) -> float:
        """When the elements hold the most energy [s]."""
        total = self.result.peaks.total_absorbed_energy
        assert total is not None
        return total.time

    @property
    def absorbed_energy_by_element(self) -> dict[str, float]:
        """What each element holds at ``time_of_absorbed_energy`` [J]."""
        return dict(self.result.peaks.absorbed_at_total)


ExtremaPair = tuple[dict[str, Extremum], dict[str, Extremum]]


@dataclass(frozen=True)
class Analysis:
    """The functions of the solver that made a result, behind the quantities the result computes on access."""

    peaks: Callable[[Any], Peaks]
    energy: Callable[[Any], EnergyHistory]
    extrema: Callable[[Any, Sequence[str] | None], ExtremaPair] | None = None
    impact: Callable[[Any], ImpactMetrics | None] | None = None


@dataclass
class SimulationResult(Labelled):
    """Exact response of a linear lumped model on a uniform grid.

    Attributes
    ----------
    t : ndarray, shape (n_samples,)
        Sample times [s]: 0, h, 2h, ...
    displacement, velocity, acceleration : ndarray, shape (n_bodies, n_samples)
        Body kinematics [m], [m/s], [m/s^2], positive rearward.
    deformation, force : ndarray, shape (n_elements, n_samples)
        Element deformation [m] and force [N], positive in compression.
    applied_force : ndarray, shape (n_loads, n_samples)
        External forces [N].
    body_names, element_names : tuple of str
        Row labels.
    status : int
        0 on success, -1 when the response is not finite.
    message : str
        Human-readable status.
    """

    model: LinearModel
    t: Array
    displacement: Array
    velocity: Array
    acceleration: Array
    applied_force: Array
    status: int
    message: str
    pieces: list[Any] = field(repr=False)  # the solution piece by piece (solver.linear.Piece)
    analysis: Analysis = field(repr=False)
    method: str = "exact-expm"

    @property
    def blocks(self) -> list[Array]:
        """Augmented states on the grid, per piece, shape (N + 2p, count) (views)."""
        return [pc.block.T for pc in self.pieces]

    @cached_property
    def deformation(self) -> Array:
        """Element deformations [m], shape (n_elements, n_samples)."""
        return self.model.element_deformation(self.displacement)

    @cached_property
    def force(self) -> Array:
        """Element forces [N], shape (n_elements, n_samples)."""
        return self.model.element_force(self.displacement, self.velocity)

    @property
    def channels(self) -> dict[str, Array]:
        """Every time history by channel name, energy terms included (``energy.<term>``)."""
        stack = np.vstack([self.displacement, self.velocity, self.acceleration, self.deformation, self.force])
        out = dict(zip(self.channel_names, stack, strict=True))
        if self.success:
            out.update({f"energy.{k}": v for k, v in self.energy.as_channels().items()})
        return out

    @cached_property
    def peaks(self) -> Peaks:
        """Exact extrema of every channel (located between samples), per body and element."""
        return self.analysis.peaks(self)

    def extrema(self, channels: Sequence[str] | None = None) -> ExtremaPair:
        """Exact maxima and minima of the given channels (default all), without the rest of :attr:`peaks`."""
        assert self.analysis.extrema is not None
        return self.analysis.extrema(self, channels)

    @cached_property
    def energy(self) -> EnergyHistory:
        """Energy bookkeeping on the sample grid, each term computed on its own."""
        return self.analysis.energy(self)


@dataclass
class HybridResult(Labelled):
    """Exact response of a piecewise-linear network on a uniform grid.

    Same channels as :class:`SimulationResult` plus ``state`` (per element, codes of
    ``STATE_NAMES``), ``events`` (every switching event, breakpoints of a backbone included, in order) and, with a
    barrier, ``impact``.
    """

    model: NonlinearModel
    t: Array
    displacement: Array
    velocity: Array
    acceleration: Array
    deformation: Array
    force: Array
    state: NDArray[np.int8]
    applied_force: Array
    status: int
    message: str
    phases: list[Any] = field(repr=False)  # the solution between events (solver.events.phases.Phase)
    analysis: Analysis = field(repr=False)
    events: list[Event] = field(default_factory=list)
    method: str = "exact-events"

    @property
    def channels(self) -> dict[str, Array]:
        """Every time history by channel name: element states (``<element>.state``) and energy terms included."""
        stack = np.vstack([self.displacement, self.velocity, self.acceleration, self.deformation, self.force])
        out = dict(zip(self.channel_names, stack, strict=True))
        out.update({f"{e}.state": self.state[j].astype(float) for j, e in enumerate(self.element_names)})
        if self.success:
            out.update({f"energy.{k}": v for k, v in self.energy.as_channels().items()})
        return out

    @cached_property
    def peaks(self) -> Peaks:
        """Exact extrema of every channel, settling times, absorbed, dissipated and plastic energy, set."""
        return self.analysis.peaks(self)

    def extrema(self, channels: Sequence[str] | None = None) -> ExtremaPair:
        """Exact maxima and minima of the given channels (default all)."""
        assert self.analysis.extrema is not None
        return self.analysis.extrema(self, channels)

    @cached_property
    def energy(self) -> EnergyHistory:
        """Energy terms on the grid; damper, plastic and load work are exact integrals."""
        return self.analysis.energy(self)

    @cached_property
    def impact(self) -> ImpactMetrics | None:
        """Barrier-impact metrics, or None when no element touches the barrier."""
        assert self.analysis.impact is not None
        return self.analysis.impact(self)

    def state_names(self, element: str) -> list[str]:
        """State history of one element as names."""
        j = self.element_names.index(element)
        return [STATE_NAMES[int(s)] for s in self.state[j]]
