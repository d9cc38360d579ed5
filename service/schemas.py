"""Request and response models: the single source of truth for validation, OpenAPI and examples."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

# physical bounds keep every derived quantity (k/m, c/m, grids) finite in double precision
Mass = Annotated[float, Field(ge=1e-6, le=1e9, allow_inf_nan=False)]
Stiffness = Annotated[float, Field(ge=0, le=1e12, allow_inf_nan=False)]
Damping = Annotated[float, Field(ge=0, le=1e9, allow_inf_nan=False)]
Duration = Annotated[float, Field(ge=1e-6, le=3600.0, allow_inf_nan=False)]
Force = Annotated[float, Field(ge=-1e10, le=1e10, allow_inf_nan=False)]
Speed = Annotated[float, Field(ge=-1e3, le=1e3, allow_inf_nan=False)]
Time = Annotated[float, Field(ge=0, le=3600.0, allow_inf_nan=False)]
PulseKind = Literal["half_sine", "haversine", "triangular", "rectangular", "tabulated"]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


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
        default_factory=lambda: PairedComponent(mass=2.0, stiffness=50_000.0, damping=300.0))
    crash_box_left: Component = Field(default_factory=lambda: Component(mass=0.3, stiffness=40_000.0, damping=250.0))
    crash_box_right: Component = Field(default_factory=lambda: Component(mass=0.3, stiffness=40_000.0, damping=250.0))
    chassis: PairedComponent = Field(
        default_factory=lambda: PairedComponent(mass=250.0, stiffness=100_000.0, damping=5_000.0))


class Impact(Strict):
    """The force pulse on the bumper beam and the initial velocity of every body."""

    pulse: PulseKind = Field("half_sine", description="Pulse shape")
    peak_force: Force = Field(72_000.0, description="Peak force F [N] (ignored for tabulated)")
    duration: Duration = Field(0.2, description="Pulse duration T [s]; the force is zero from T on (ignored for "
                                                "tabulated)")
    initial_velocity: Speed = Field(0.0, description="Initial velocity of every body [m/s], positive rearward")
    samples: list[tuple[Time, Force]] | None = Field(
        None, description="Tabulated pulse as [time s, force N] pairs, time strictly increasing from >= 0; "
                          "linear between points, zero after the last")

    @model_validator(mode="after")
    def _samples_for_tabulated(self) -> Impact:
        if self.pulse == "tabulated":
            if not self.samples or len(self.samples) < 2:
                raise ValueError("a tabulated pulse needs at least two samples")
            ts = [p[0] for p in self.samples]
            if ts[0] < 0 or any(b <= a for a, b in zip(ts[:-1], ts[1:], strict=True)):
                raise ValueError("sample times must start at >= 0 and increase strictly")
        elif self.samples is not None:
            raise ValueError("samples are only allowed with pulse 'tabulated'")
        return self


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
    "vehicle": {"bumper_beam": {"mass": 2.0, "stiffness": 50000, "damping": 300},
                "crash_box_left": {"mass": 0.3, "stiffness": 40000, "damping": 250},
                "crash_box_right": {"mass": 0.3, "stiffness": 40000, "damping": 250},
                "chassis": {"mass": 250.0, "stiffness": 100000, "damping": 5000}},
    "impact": {"pulse": "half_sine", "peak_force": 72000, "duration": 0.2, "initial_velocity": 0.0},
    "simulation": {"end_time": 2.0, "output_interval": 0.001},
}


class Scenario(Strict):
    """A crash scenario; every field is optional and defaults to the paper's (Table 1, 72 kN half-sine, 0.2 s)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [PAPER_EXAMPLE]})

    name: str = Field("unnamed", max_length=200, description="Free label")
    vehicle: Vehicle = Field(default_factory=Vehicle)
    impact: Impact = Field(default_factory=Impact)
    simulation: SimulationSpec = Field(default_factory=SimulationSpec)


class Problem(BaseModel):
    """RFC 9457 problem details."""

    model_config = ConfigDict(extra="allow")

    type: str = Field("about:blank", description="URI identifying the problem type")
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[dict[str, Any]] | None = Field(None, description="Per-field errors with a JSON pointer")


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
        None, description="Per body: max/min displacement [m], velocity [m/s], acceleration [m/s^2] and their "
                          "times [s], settling_time [s]; 'elements': per element max/min force [N], deformation "
                          "[m], absorbed and dissipated energy [J]; 'energy': final energy terms [J]")
    links: dict[str, str] = Field(default_factory=dict)


class SimulationList(BaseModel):
    """A page of simulations, newest first (AIP-158)."""

    simulations: list[SimulationResource]
    next_page_token: str = Field("", description="Opaque token of the next page; empty at the end")


class TimeSeries(BaseModel):
    """Time histories on the output grid."""

    time: list[float] = Field(description="Sample times [s]")
    channels: dict[str, list[float]] = Field(
        description="<body>.displacement [m] | velocity [m/s] | acceleration [m/s^2], <element>.force [N] | "
                    "deformation [m], energy.<term> [J]")


class Preset(BaseModel):
    """A named scenario."""

    name: str
    description: str
    scenario: Scenario


class ModalMode(BaseModel):
    """One undamped mode."""

    frequency_hz: float = Field(description="Undamped natural frequency [Hz]")
    damping_ratio: float = Field(description="Modal damping ratio phi^T C phi / (2 w) [-]")
    shape: dict[str, float] = Field(description="Mass-normalised mode shape per body [kg^-1/2]")


class ModalPole(BaseModel):
    """One eigenvalue of the first-order system."""

    real: float = Field(description="Real part [1/s]")
    imag: float = Field(description="Imaginary part [rad/s]")
    frequency_hz: float = Field(description="|pole| / 2 pi [Hz]")
    damping_ratio: float = Field(description="-Re(pole) / |pole| [-]")


class ModalResponse(BaseModel):
    """Modal properties of a scenario's model."""

    modes: list[ModalMode]
    poles: list[ModalPole]
