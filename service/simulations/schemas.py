# SPDX-License-Identifier: BSD-3-Clause
"""The scenario (the one source of truth for validation, OpenAPI and examples) and the simulation resources."""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated, Any, Literal, NamedTuple

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails

from solver import Contact, ElasticPlastic, Element

from ..kit.problems import Problem
from ..kit.schemas import Advice, Strict, field_error


class Bounds(NamedTuple):
    """The interval a scenario number may take, in its SI unit (``open_lower``: the lower bound is excluded)."""

    lower: float
    upper: float
    unit: str
    open_lower: bool = False

    def field(self, **kwargs: Any) -> Any:
        """The pydantic constraint of the interval."""
        if self.open_lower:
            return Field(gt=self.lower, le=self.upper, allow_inf_nan=False, **kwargs)
        return Field(ge=self.lower, le=self.upper, allow_inf_nan=False, **kwargs)

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the interval."""
        above = value > self.lower if self.open_lower else value >= self.lower
        return above and value <= self.upper


# physical bounds keep every derived quantity (k/m, c/m, grids) finite in double precision
MASS = Bounds(1e-6, 1e9, "kg")
STIFFNESS = Bounds(0.0, 1e12, "N/m")
POSITIVE_STIFFNESS = Bounds(0.0, 1e12, "N/m", open_lower=True)
DAMPING = Bounds(0.0, 1e9, "N s/m")
DURATION = Bounds(1e-6, 3600.0, "s")
FORCE = Bounds(-1e10, 1e10, "N")
POSITIVE_FORCE = Bounds(0.0, 1e10, "N", open_lower=True)
SPEED = Bounds(-1e3, 1e3, "m/s")
IMPACT_SPEED = Bounds(0.0, 1e3, "m/s", open_lower=True)
TIME = Bounds(0.0, 3600.0, "s")
DEFORMATION = Bounds(0.0, 100.0, "m")
CRUSH_FORCE = Bounds(0.0, 1e10, "N")

Mass = Annotated[float, MASS.field()]
Stiffness = Annotated[float, STIFFNESS.field()]
Damping = Annotated[float, DAMPING.field()]
Duration = Annotated[float, DURATION.field()]
Force = Annotated[float, FORCE.field()]
Speed = Annotated[float, SPEED.field()]
Time = Annotated[float, TIME.field()]
Deformation = Annotated[float, DEFORMATION.field()]
CrushForce = Annotated[float, CRUSH_FORCE.field()]
Name = Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_\-]+$")]
PulseKind = Literal["half_sine", "haversine", "triangular", "rectangular", "tabulated"]


class SideOverride(Strict):
    """Left or right value of a paired spring/damper; omitted fields keep the component's value."""

    stiffness: Stiffness | None = Field(None, description="Spring rate [N/m]")
    damping: Damping | None = Field(None, description="Dashpot coefficient [N s/m]")


class Component(Strict):
    """A body of the four-mass model and the spring/damper behind it."""

    mass: Mass = Field(description="Mass [kg]")
    stiffness: Stiffness = Field(description="Spring rate [N/m]")
    damping: Damping = Field(description="Dashpot coefficient [N s/m]")


class PairedComponent(Component):
    """A component whose spring/damper acts on the left and right (bumper beam, chassis)."""

    left: SideOverride | None = Field(None, description="Left-side override of stiffness/damping")
    right: SideOverride | None = Field(None, description="Right-side override of stiffness/damping")


class Vehicle(Strict):
    """The paper's four-mass model (Table 1 defaults).

    ``bumper_beam`` stiffness/damping are k1L/k1R and B1L/B1R (beam to each crash box), a crash
    box's are its link to the chassis (k2, B2), ``chassis``' are k3L/k3R and B3L/B3R (to ground).
    """

    bumper_beam: PairedComponent = Field(
        default_factory=lambda: PairedComponent(mass=2.0, stiffness=50_000.0, damping=300.0)
    )
    crash_box_left: Component = Field(default_factory=lambda: Component(mass=0.3, stiffness=40_000.0, damping=250.0))
    crash_box_right: Component = Field(default_factory=lambda: Component(mass=0.3, stiffness=40_000.0, damping=250.0))
    chassis: PairedComponent = Field(
        default_factory=lambda: PairedComponent(mass=250.0, stiffness=100_000.0, damping=5_000.0)
    )


class Impact(Strict):
    """How the crash is driven: a force pulse (the paper's, default) or a rigid-barrier impact."""

    kind: Literal["force_pulse", "rigid_barrier"] = Field(
        "force_pulse",
        description="'force_pulse': a force history on one body (bumper_beam, or impact.body of a "
        "free model); 'rigid_barrier': every body starts at impact.speed toward a rigid "
        "wall, met through the model's elements whose front is 'barrier'",
    )
    speed: Annotated[float, IMPACT_SPEED.field()] | None = Field(
        None, description="Impact speed toward the barrier [m/s] (rigid_barrier only; required there)"
    )
    body: Name | None = Field(None, description="Body the force pulse acts on (free models; default the first body)")
    reference_body: Name | None = Field(
        None,
        description="Body whose approach to the barrier is the dynamic crush (default 'chassis' if present, "
        "else the heaviest body)",
    )
    pulse: PulseKind = Field("half_sine", description="Pulse shape")
    peak_force: Force = Field(72_000.0, description="Peak force F [N] (ignored for tabulated)")
    duration: Duration = Field(
        0.2, description="Pulse duration T [s]; the force is zero from T on (ignored for tabulated)"
    )
    initial_velocity: Speed = Field(0.0, description="Initial velocity of every body [m/s], positive rearward")
    samples: list[tuple[Time, Force]] | None = Field(
        None,
        description="Tabulated pulse as [time s, force N] pairs, time strictly increasing from >= 0; "
        "linear between points, zero after the last",
    )

    @model_validator(mode="after")
    def _samples_for_tabulated(self) -> Impact:
        if self.kind == "rigid_barrier":
            pulse_fields = ("pulse", "peak_force", "duration", "samples", "initial_velocity", "body")
            extra = [f for f in pulse_fields if getattr(self, f) != type(self).model_fields[f].default]
            if extra:
                raise ValueError(f"{', '.join(extra)} only apply to kind 'force_pulse'")
            if self.speed is None:
                raise ValueError("a rigid_barrier impact needs a speed [m/s]")
            return self
        if self.speed is not None:
            raise ValueError("speed only applies to kind 'rigid_barrier'")
        if self.pulse == "tabulated":
            if not self.samples or len(self.samples) < 2:
                raise ValueError("a tabulated pulse needs at least two samples")
            ts = [p[0] for p in self.samples]
            if ts[0] < 0 or any(b <= a for a, b in zip(ts[:-1], ts[1:], strict=True)):
                raise ValueError("sample times must start at >= 0 and increase strictly")
        elif self.samples is not None:
            raise ValueError("samples are only allowed with pulse 'tabulated'")
        return self


class BodySpec(Strict):
    """A rigid lumped mass of a free model."""

    name: Name = Field(description="Unique body name ('ground' and 'barrier' are reserved)")
    mass: Mass = Field(description="Mass [kg]")


class _ElementBase(Strict):
    name: Name = Field(description="Unique element name")
    front: Name = Field(description="Front end: a body name or 'barrier' (the rigid wall)")
    rear: Name = Field(description="Rear end: a body name or 'ground' (fixed behind)")
    damping: Damping = Field(0.0, description="Parallel dashpot [N s/m]")


class LinearSpec(_ElementBase):
    """Linear spring and dashpot: F = k d + c d' (tension allowed)."""

    law: Literal["linear"] = "linear"
    stiffness: Stiffness = Field(description="Spring rate k [N/m]")


class ElasticPlasticSpec(_ElementBase):
    """Crush element: loading curve, unloading/reloading along unloading_stiffness, no tension, permanent set."""

    law: Literal["elastic_plastic"] = "elastic_plastic"
    stiffness: Annotated[float, POSITIVE_STIFFNESS.field()] | None = Field(
        None, description="Initial loading stiffness [N/m] (bilinear form; or give curve)"
    )
    yield_force: Annotated[float, POSITIVE_FORCE.field()] | None = Field(
        None, description="Force at which the bilinear curve yields [N]; omitted: no yield"
    )
    hardening_stiffness: Stiffness = Field(0.0, description="Slope after yield [N/m]")
    curve: list[tuple[Deformation, CrushForce]] | None = Field(
        None,
        min_length=2,
        max_length=1000,
        description="Loading curve as [deformation m, force N] points from deformation 0, linear between points, "
        "the last segment extended; a first force > 0 is a rigid-plastic onset (needs rigid "
        "unloading)",
    )
    unloading_stiffness: Annotated[float, POSITIVE_STIFFNESS.field()] | Literal["rigid"] = Field(
        description="Unloading and reloading slope [N/m], >= every loading slope; 'rigid' for no spring-back"
    )


class ContactSpec(_ElementBase):
    """Unilateral contact: F = max(0, k (d - gap) + c d') while closed; opens when its force reaches zero."""

    law: Literal["contact"] = "contact"
    stiffness: Stiffness = Field(description="Contact stiffness k [N/m]")
    gap: Deformation = Field(0.0, description="Initial clearance [m]")


ElementSpec = Annotated[LinearSpec | ElasticPlasticSpec | ContactSpec, Field(discriminator="law")]


class ModelSpec(Strict):
    """A free topology: named bodies joined by elements (to each other, to 'ground' or to the 'barrier')."""

    bodies: list[BodySpec] = Field(min_length=1, max_length=100, description="Bodies, front to rear")
    elements: list[ElementSpec] = Field(default_factory=list, max_length=400, description="Elements")

    @model_validator(mode="after")
    def _topology(self) -> ModelSpec:
        names, errors = _body_errors(self.bodies)
        joined = _Joined([b.name for b in self.bodies])
        seen: set[str] = set()
        for i, e in enumerate(self.elements):
            if e.name in seen:
                errors.append(field_error(("elements", i, "name"), "duplicate_name", "duplicate element name", e.name))
            seen.add(e.name)
            ends = _end_errors(i, e, names)
            errors += ends
            if not ends:
                try:
                    to_solver_element(e)
                except ValueError as exc:
                    errors.append(
                        field_error(
                            ("elements", i), "invalid_law", str(exc).replace("{", "(").replace("}", ")"), e.name
                        )
                    )
                joined.join(e.front, e.rear)
        if not errors:
            errors += [
                field_error(
                    ("bodies", i, "name"),
                    "disconnected",
                    "body is not connected to the rest of the model",
                    self.bodies[i].name,
                )
                for i in joined.strays()
            ]
        if errors:
            raise ValidationError.from_exception_data("ModelSpec", errors)
        return self


def _body_errors(bodies: list[BodySpec]) -> tuple[dict[str, int], list[InitErrorDetails]]:
    """Body names by position, and the reserved and duplicate ones."""
    errors: list[InitErrorDetails] = []
    names: dict[str, int] = {}
    for i, b in enumerate(bodies):
        if b.name in ("ground", "barrier"):
            errors.append(
                field_error(("bodies", i, "name"), "reserved_name", "'ground' and 'barrier' are reserved", b.name)
            )
        elif b.name in names:
            errors.append(field_error(("bodies", i, "name"), "duplicate_name", "duplicate body name", b.name))
        names.setdefault(b.name, i)
    return names, errors


def _end_errors(i: int, e: Any, names: dict[str, int]) -> list[InitErrorDetails]:
    """Dangling, misplaced fixed-point and self-referencing ends of element ``i``."""
    errors: list[InitErrorDetails] = []
    for end, fixed_ok, other in (("front", "barrier", "ground"), ("rear", "ground", "barrier")):
        v = getattr(e, end)
        if v == other:
            errors.append(
                field_error(("elements", i, end), "misplaced_fixed_point", f"'{other}' cannot be the {end} end", v)
            )
        elif v != fixed_ok and v not in names:
            errors.append(field_error(("elements", i, end), "dangling_name", "no body of that name", v))
    if e.front == e.rear:
        errors.append(
            field_error(("elements", i, "rear"), "self_reference", "an element cannot join a body to itself", e.rear)
        )
    return errors


class _Joined:
    """Which bodies the elements connect, to each other or to a fixed point (union-find)."""

    WORLD = "*fixed*"  # ground and barrier; not a valid body name

    def __init__(self, bodies: list[str]) -> None:
        self.bodies = bodies
        self.parent = {b: b for b in bodies} | {self.WORLD: self.WORLD}

    def root(self, x: str) -> str:
        """The representative of ``x``'s group."""
        while self.parent[x] != x:
            self.parent[x] = self.parent[self.parent[x]]
            x = self.parent[x]
        return x

    def join(self, front: str, rear: str) -> None:
        """The two ends of an element are now connected."""
        a = self.WORLD if front == "barrier" else front
        b = self.WORLD if rear == "ground" else rear
        self.parent[self.root(a)] = self.root(b)

    def strays(self) -> list[int]:
        """Positions of the bodies not connected to the first one (none for a single body)."""
        if len(self.bodies) < 2:
            return []
        main = self.root(self.bodies[0])
        return [i for i, b in enumerate(self.bodies) if self.root(b) != main]


def to_solver_element(e: LinearSpec | ElasticPlasticSpec | ContactSpec) -> Any:
    """The solver element of a spec (raises ValueError on an invalid law)."""
    if isinstance(e, LinearSpec):
        return Element(e.name, e.front, e.rear, e.stiffness, e.damping)
    if isinstance(e, ContactSpec):
        return Contact(e.name, e.front, e.rear, e.stiffness, e.damping, e.gap)
    ku = math.inf if e.unloading_stiffness == "rigid" else float(e.unloading_stiffness)
    if e.curve is not None and (e.stiffness is not None or e.yield_force is not None or e.hardening_stiffness):
        raise ValueError("give either curve or stiffness/yield_force/hardening_stiffness, not both")
    return ElasticPlastic(
        e.name,
        e.front,
        e.rear,
        stiffness=e.stiffness,
        yield_force=e.yield_force,
        hardening_stiffness=e.hardening_stiffness,
        curve=tuple((float(d), float(f)) for d, f in e.curve) if e.curve is not None else None,
        unloading_stiffness=ku,
        damping=e.damping,
    )


class SimulationSpec(Strict):
    """Output grid 0, h, 2h, ... end_time."""

    end_time: Duration = Field(2.0, description="End of the simulated window [s]")
    output_interval: Duration = Field(0.001, description="Spacing h of the output grid [s]")

    @model_validator(mode="after")
    def _interval_within_window(self) -> SimulationSpec:
        if self.output_interval > self.end_time:
            raise ValueError("output_interval must not exceed end_time")
        return self


PAPER_EXAMPLE: dict[str, Any] = {
    "name": "paper baseline",
    "vehicle": {
        "bumper_beam": {"mass": 2.0, "stiffness": 50000, "damping": 300},
        "crash_box_left": {"mass": 0.3, "stiffness": 40000, "damping": 250},
        "crash_box_right": {"mass": 0.3, "stiffness": 40000, "damping": 250},
        "chassis": {"mass": 250.0, "stiffness": 100000, "damping": 5000},
    },
    "impact": {"pulse": "half_sine", "peak_force": 72000, "duration": 0.2, "initial_velocity": 0.0},
    "simulation": {"end_time": 2.0, "output_interval": 0.001},
}


BARRIER_EXAMPLE: dict[str, Any] = {
    "name": "body and belted occupant into a rigid wall",
    "model": {
        "bodies": [{"name": "body", "mass": 1200.0}, {"name": "occupant", "mass": 80.0}],
        "elements": [
            {
                "law": "elastic_plastic",
                "name": "front",
                "front": "barrier",
                "rear": "body",
                "stiffness": 1.2e6,
                "yield_force": 2.5e5,
                "hardening_stiffness": 1e5,
                "unloading_stiffness": 2e7,
            },
            {
                "law": "contact",
                "name": "belt",
                "front": "body",
                "rear": "occupant",
                "stiffness": 1e5,
                "damping": 1e3,
                "gap": 0.05,
            },
        ],
    },
    "impact": {"kind": "rigid_barrier", "speed": 15.6, "reference_body": "body"},
    "simulation": {"end_time": 0.2, "output_interval": 0.0001},
}


class Scenario(Strict):
    """A crash scenario; every field is optional and defaults to the paper's (Table 1, 72 kN half-sine, 0.2 s)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [PAPER_EXAMPLE, BARRIER_EXAMPLE]})

    name: str = Field("unnamed", max_length=200, description="Free label")
    vehicle: Vehicle | None = Field(None, description="The paper's four-mass model (default when no model is given)")
    model: ModelSpec | None = Field(None, description="A free topology instead of the four-mass vehicle")
    impact: Impact = Field(default_factory=Impact)
    simulation: SimulationSpec = Field(default_factory=SimulationSpec)

    @model_validator(mode="after")
    def _one_model(self) -> Scenario:
        if self.model is not None and self.vehicle is not None:
            raise ValueError("give either vehicle or model, not both")
        errors: list[InitErrorDetails] = []
        imp = self.impact
        names = (
            [b.name for b in self.model.bodies]
            if self.model is not None
            else ["bumper_beam", "crash_box_left", "crash_box_right", "chassis"]
        )
        for key in ("body", "reference_body"):
            v = getattr(imp, key)
            if v is not None and v not in names:
                errors.append(field_error(("impact", key), "dangling_name", "no body of that name", v))
        if imp.body is not None and self.model is None:
            errors.append(
                field_error(
                    ("impact", "body"), "not_applicable", "the four-mass vehicle is loaded on its bumper_beam", imp.body
                )
            )
        if imp.kind == "rigid_barrier" and (
            self.model is None or not any(e.front == "barrier" for e in self.model.elements)
        ):
            errors.append(
                field_error(
                    ("impact", "kind"),
                    "no_barrier_element",
                    "a rigid_barrier impact needs a model with an element whose front is 'barrier'",
                    imp.kind,
                )
            )
        if errors:
            raise ValidationError.from_exception_data("Scenario", errors)
        if self.model is None and self.vehicle is None:
            self.vehicle = Vehicle()
        return self


class SimulationRequest(Scenario):
    """A scenario, or a preset by name with ``overrides``: dotted scenario paths (as studies use) to values."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                PAPER_EXAMPLE,
                {"preset": "barrier-four-mass", "overrides": {"impact.speed": 12.0}},
            ]
        },
    )

    preset: str | None = Field(
        None, max_length=100, description="A preset name (GET /v1/presets); the scenario's other fields stay unset"
    )
    overrides: dict[str, Annotated[float, Field(allow_inf_nan=False)]] | None = Field(
        None,
        max_length=200,
        description="Dotted path -> value in the path's SI unit (e.g. 'impact.speed': 12.0 [m/s], "
        "'model.elements.front_structure.stiffness': 8e5 [N/m]); with preset only",
    )

    @model_validator(mode="before")
    @classmethod
    def _preset_alone(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        errors: list[InitErrorDetails] = []
        if data.get("preset") is None and data.get("overrides") is not None:
            errors.append(field_error(("overrides",), "preset_only", "overrides need a preset", None))
        mixed = sorted(set(data) & {"vehicle", "model", "impact", "simulation"})
        if data.get("preset") is not None and mixed:
            errors.append(
                field_error(
                    (mixed[0],), "preset_and_scenario", "give a preset with overrides, or a scenario, not both", None
                )
            )
        if errors:
            raise ValidationError.from_exception_data("SimulationRequest", errors)
        return data

    def scenario(self) -> Scenario:
        """The scenario part, not validated again."""
        fields = {k: getattr(self, k) for k in Scenario.model_fields}
        return Scenario.model_construct(_fields_set=self.model_fields_set - {"preset", "overrides"}, **fields)


State = Literal["queued", "running", "succeeded", "failed"]


class SimulationResource(BaseModel):
    """A simulation: job state, normalised scenario and, once succeeded, its metrics."""

    id: str
    name: str
    state: State
    done: bool = Field(description="True once the state is terminal (AIP-151)")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    scenario: Scenario
    error: Problem | None = Field(None, description="Present only when failed")
    metrics: dict[str, dict[str, Any]] | None = Field(
        None,
        description="Per body: max/min displacement [m], velocity [m/s], acceleration [m/s^2] and their "
        "times [s], settling_time [s]; 'elements': per element max/min force [N], deformation "
        "[m], absorbed and dissipated energy [J]; 'energy': final energy terms [J]",
    )
    links: dict[str, str] = Field(default_factory=dict)
    warnings: list[Advice] = Field(
        default_factory=list,
        description="Valid but implausible input (e.g. a bumper over 100 kg, an impact over 40 m/s, a mass ratio "
        "over 1e6): each with a JSON pointer, a message and a hint; the run goes on",
    )


class SimulationList(BaseModel):
    """A page of simulations, newest first (AIP-158)."""

    simulations: list[SimulationResource]
    next_page_token: str = Field("", description="Opaque token of the next page; empty at the end")


class TimeSeries(BaseModel):
    """Time histories on the output grid."""

    time: list[float] = Field(description="Sample times [s] (engineering units: [ms])")
    channels: dict[str, list[float]] = Field(
        description="<body>.displacement [m] | velocity [m/s] | acceleration [m/s^2], <element>.force [N] | "
        "deformation [m], energy.<term> [J] (engineering units: mm, km/h, g, kN, kJ)"
    )
    units: dict[str, str] = Field(
        default_factory=dict, description="The unit of 'time' [s or ms] and of each channel, in the chosen system"
    )
