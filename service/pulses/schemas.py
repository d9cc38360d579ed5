# SPDX-License-Identifier: BSD-3-Clause
"""Measured pulses and crash-severity reports: uploads, stored resources, metrics."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails

from ..kit.schemas import Strict, field_error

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
        description="Sample times [s], strictly increasing; t = 0 at first contact, earlier samples are pre-impact",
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
        for i in range(1, len(self.time)):
            if not self.time[i] > self.time[i - 1]:
                errors.append(
                    field_error(("time", i), "non_monotonic", "time must be strictly increasing", self.time[i])
                )
                break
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


class SeverityMetricModel(BaseModel):
    """One crash-severity metric and the filter it was computed at."""

    model_config = ConfigDict(extra="allow")

    value: float | None = Field(description="Value in `unit`; null when the record does not define it")
    unit: str
    cfc: float | None = Field(description="SAE J211 channel frequency class used; null = unfiltered")
    time: float | None = Field(None, description="Time of the value [s], where it has one")


class SeverityReport(BaseModel):
    """Crash-severity metrics of one or more pulses (measured channels, their mean, or a simulated body)."""

    source: dict[str, str] = Field(description="What was measured: pulse or simulation id, body")
    impact_speed: float = Field(description="Speed at t = 0 toward the obstacle [m/s]")
    settings: dict[str, Any] = Field(description="Filter classes, corner constants and bias removal used")
    channels: dict[str, dict[str, SeverityMetricModel]] = Field(
        description="Per channel (or 'mean'): peak_deceleration [m/s^2], delta_v [m/s], time_of_zero_velocity "
        "[s], dynamic_crush [m], rebound_velocity [m/s], coefficient_of_restitution [-], "
        "equivalent_square_wave [m/s^2], olc [m/s^2], clip3ms_continuous/cumulative [m/s^2], "
        "hic15/hic36 [-], asi [-] (engineering units: g, km/h, mm, ms)"
    )
    units: dict[str, str] = Field(default_factory=dict, description="The unit of times, when not SI (ms)")
