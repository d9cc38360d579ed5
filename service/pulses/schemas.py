# SPDX-License-Identifier: BSD-3-Clause
"""Measured pulses and crash-severity reports: uploads, stored resources, metrics."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails

from ..kit.schemas import Strict, field_error
from .grid import time_order_problem

AccelerationUnit = Literal["g", "m/s^2"]
Finite = Annotated[float, Field(allow_inf_nan=False)]


class PulseUpload(Strict):
    """One measured channel as JSON: vehicle longitudinal acceleration against time."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "name": "square 20 g",
                    "unit": "g",
                    "impact_speed": 15.6,
                    "time": [-0.001, 0.0, 0.0001, 0.08, 0.0801, 0.1],
                    "acceleration": [0.0, 0.0, -20.0, -20.0, 0.0, 0.0],
                }
            ]
        },
    )

    name: str = Field("pulse", min_length=1, max_length=200, description="Free label")
    time: list[Finite] = Field(
        min_length=2,
        description="Sample times [s], non-decreasing; a time given twice is a jump of the acceleration at that "
        "instant; t = 0 at first contact, earlier samples are pre-impact",
    )
    acceleration: list[Finite] = Field(
        min_length=2,
        description="Longitudinal acceleration along the vehicle's "
        "forward axis (negative in a frontal crash), in "
        "`unit`",
    )
    unit: AccelerationUnit = Field(description="Unit of `acceleration`: 'g' (9.80665 m/s^2) or 'm/s^2'")
    impact_speed: float = Field(
        ge=0, le=100, allow_inf_nan=False, description="Speed at t = 0 toward the obstacle [m/s]"
    )
    test_mass: float | None = Field(None, gt=0, le=1e6, allow_inf_nan=False, description="Test mass [kg]")
    description: str = Field("", max_length=500, description="Channel description")

    @model_validator(mode="after")
    def _shape(self) -> PulseUpload:
        errors: list[InitErrorDetails] = []
        if len(self.acceleration) != len(self.time):
            errors.append(
                field_error(
                    ("acceleration",),
                    "length_mismatch",
                    f"{len(self.acceleration)} values for {len(self.time)} times",
                    len(self.acceleration),
                )
            )
        problem = time_order_problem(self.time)
        if problem is not None:
            i, code, message = problem
            errors.append(field_error(("time", i), code, message, self.time[i]))
        if errors:
            raise ValidationError.from_exception_data("PulseUpload", errors)
        return self


class PulseChannelInfo(BaseModel):
    """A stored channel (values are kept in m/s^2)."""

    name: str
    description: str
    unit: str = Field(description="Unit of the upload ('g' or 'm/s^2'); stored and served in m/s^2")
    n_samples: int
    first_time: float = Field(description="First sample time [s]")
    last_time: float = Field(description="Last sample time [s]")
    sample_interval: float | None = Field(description="Uniform sample interval [s]; null if non-uniform")


class PulseResource(BaseModel):
    """A stored pulse: test data and its channels."""

    id: str
    name: str
    source: Literal["json", "csv", "ev5"]
    impact_speed: float = Field(description="Speed at t = 0 toward the obstacle [m/s]")
    test_mass: float | None = Field(description="Test mass [kg]")
    created_at: datetime
    meta: dict[str, Any] = Field(description="Test metadata from the upload (EV5: test number, title, vehicle...)")
    channels: list[PulseChannelInfo]
    links: dict[str, str] = Field(default_factory=dict)


class PulseList(BaseModel):
    """A page of pulses, newest first (AIP-158)."""

    pulses: list[PulseResource]
    next_page_token: str = Field("", description="Opaque token of the next page; empty at the end")


class PulseData(BaseModel):
    """Samples of a pulse's channels."""

    time: dict[str, list[float]] = Field(description="Per channel, sample times [s]")
    acceleration: dict[str, list[float]] = Field(description="Per channel, forward acceleration [m/s^2]")


Cfc = Literal["60", "180", "600", "1000", "none"]
#: The classes of SAE J211-1 practice for a vehicle pulse, by metric group (``filters=standard``).
STANDARD_CLASSES: dict[str, Cfc] = {
    "cfc": "60",
    "integration_cfc": "180",
    "clip_cfc": "180",
    "hic_cfc": "1000",
    "asi_cfc": "180",
}


class SeverityOptions(Strict):
    """How a pulse is filtered and which ASI method is used; an explicit class overrides ``filters``."""

    filters: Literal["standard", "none"] = Field(
        "standard",
        description="Default of every *_cfc: 'standard' (CFC 60 peak, 180 integration, clips and ASI, 1000 HIC) "
        "or 'none' (every metric from the unfiltered record)",
    )
    cfc: Cfc | None = Field(None, description="CFC [Hz class] of the peak deceleration (default by `filters`)")
    integration_cfc: Cfc | None = Field(
        None, description="CFC before integration to velocity and crush: delta-v, crush, rebound, ESW, OLC"
    )
    clip_cfc: Cfc | None = Field(None, description="CFC of the 3 ms clips")
    hic_cfc: Cfc | None = Field(None, description="CFC of HIC15/HIC36")
    asi_cfc: Cfc | None = Field(None, description="CFC before the ASI's EN 1317 filter or average")
    asi_method: Literal["auto", "en1317-2010", "en1317-1998"] = Field(
        "auto",
        description="ASI filtering: EN 1317-1:2010 (13 Hz low pass), :1998 (50 ms moving average), or 'auto' "
        "(2010 on a uniform grid fine enough for the filter, else 1998); the metric reports which and why",
    )
    constants: Literal["j211", "iso6487"] = Field("j211", description="CFC corner-frequency constants")

    def classes(self) -> dict[str, int | None]:
        """The class of each metric group (None: unfiltered)."""
        out: dict[str, int | None] = {}
        for name, standard in STANDARD_CLASSES.items():
            raw = getattr(self, name) or (standard if self.filters == "standard" else "none")
            out[name] = None if raw == "none" else int(raw)
        return out


class PulseMetricsQuery(SeverityOptions):
    """Query of ``GET /v1/pulses/{id}/metrics``."""

    channels: str | None = Field(None, max_length=2000, description="Comma-separated channel names (default all)")
    mean: bool = Field(False, description="Also the sample-by-sample mean of the selected channels")
    bias: bool = Field(True, description="Subtract the mean of the pre-impact samples (t < 0)")
    units: Literal["si", "engineering"] = Field(
        "si", description="si (m/s^2, m/s, m, s) or engineering (g, km/h, mm, ms) for values and times"
    )


class SimulationSeverityQuery(SeverityOptions):
    """Query of ``GET /v1/simulations/{id}/severity``: unfiltered by default, the solution being exact."""

    filters: Literal["standard", "none"] = Field(
        "none",
        description="Default of every *_cfc: 'none' (the exact solution, unfiltered) or 'standard' (CFC 60 peak, "
        "180 integration, clips and ASI, 1000 HIC)",
    )
    body: str | None = Field(
        None, max_length=100, description="Body whose pulse is measured (default: the impact reference body)"
    )
    units: Literal["si", "engineering"] = Field(
        "si", description="si (m/s^2, m/s, m, s) or engineering (g, km/h, mm, ms) for values and times"
    )


class SeverityMetricModel(BaseModel):
    """One crash-severity metric, the filter it was computed at and its named times."""

    model_config = ConfigDict(extra="allow")

    value: float | None = Field(description="Value in `unit`; null when the record does not define it (`reason`)")
    unit: str = Field(description="Unit of `value` (SI unless ?units=engineering)")
    cfc: float | None = Field(description="SAE J211 channel frequency class used; null = unfiltered")
    times: dict[str, float] = Field(
        default_factory=dict,
        description="Named times [s]: t_peak (where the value occurs), t_start/t_end (a window: 3 ms clip, HIC, "
        "ASI average, end of record), t1/t2 (OLC free flight and restraint phases)",
    )
    extra: dict[str, Any] = Field(default_factory=dict, description="Further details (class, filter, ASI method)")
    reason: str | None = Field(None, description="Why `value` is null, when it is")
    source: Literal["exact", "samples"] = Field(
        "samples",
        description="'exact': from the exact solution between samples (an unfiltered simulated body); 'samples': "
        "from the piecewise-linear interpolant of the samples",
    )


class SeverityReport(BaseModel):
    """Crash-severity metrics of one or more pulses (measured channels, their mean, or a simulated body)."""

    source: dict[str, str] = Field(description="What was measured: pulse or simulation id, body")
    impact_speed: float | None = Field(
        description="Speed at t = 0 toward the obstacle [m/s]; null for a run with no impact (a force pulse), "
        "which omits the metrics that need one"
    )
    settings: dict[str, Any] = Field(description="Filter classes, corner constants and bias removal used")
    channels: dict[str, dict[str, SeverityMetricModel]] = Field(
        description="Per channel (or 'mean'): peak_deceleration [m/s^2], delta_v (largest change) and "
        "delta_v_end (change to the end of the record) [m/s], time_of_zero_velocity [s], dynamic_crush [m], "
        "rebound_velocity [m/s], coefficient_of_restitution [-], equivalent_square_wave [m/s^2], olc [m/s^2], "
        "clip3ms_continuous/cumulative [m/s^2], hic15/hic36 [-], asi [-] (with ?units=engineering: g, km/h, mm, "
        "and times in ms)"
    )
    units: dict[str, str] = Field(default_factory=dict, description="The unit of times, when not SI (ms)")
