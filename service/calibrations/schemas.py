# SPDX-License-Identifier: BSD-3-Clause
"""Calibration requests and resources: fitting scenario parameters to a stored pulse."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails

from ..kit.problems import Problem
from ..kit.schemas import Advice, Strict, field_error
from ..simulations.schemas import Scenario, State

CfcChoice = Literal["60", "180", "600", "1000", "none"]


class CalibrationParameter(Strict):
    """A scenario number to fit, addressed by a dotted path; list items by index or by their name."""

    path: str = Field(
        min_length=3,
        max_length=300,
        pattern=r"^[A-Za-z0-9_\-]+(\.[A-Za-z0-9_\-]+)+$",
        description="e.g. model.elements.front_structure.stiffness, model.bodies.0.mass, impact.speed",
    )
    lower: float = Field(allow_inf_nan=False, description="Lower bound, in the field's SI unit")
    upper: float = Field(allow_inf_nan=False, description="Upper bound, in the field's SI unit")
    initial: float | None = Field(
        None, allow_inf_nan=False, description="Start value (default: the scenario's value, clipped to the bounds)"
    )

    @model_validator(mode="after")
    def _bounds(self) -> CalibrationParameter:
        errors: list[InitErrorDetails] = []
        if not self.lower < self.upper:
            errors.append(field_error(("upper",), "bounds_reversed", "upper must be greater than lower", self.upper))
        elif self.initial is not None and not self.lower <= self.initial <= self.upper:
            errors.append(
                field_error(("initial",), "out_of_bounds", "initial must lie within [lower, upper]", self.initial)
            )
        if errors:
            raise ValidationError.from_exception_data("CalibrationParameter", errors)
        return self


class CalibrationWindow(Strict):
    """The part of the record that is fitted."""

    start: float = Field(0.0, ge=0, le=10, allow_inf_nan=False, description="Window start [s]")
    end: float = Field(gt=0, le=10, allow_inf_nan=False, description="Window end [s]")

    @model_validator(mode="after")
    def _order(self) -> CalibrationWindow:
        if not self.end > self.start:
            raise ValidationError.from_exception_data(
                "CalibrationWindow", [field_error(("end",), "window_reversed", "end must be after start", self.end)]
            )
        return self


class CalibrationRequest(Strict):
    """Fit chosen parameters of a scenario (a preset or any scenario) to a stored pulse by least squares."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "name": "camry sdof to test 10146",
                    "pulse_id": "<id of the uploaded EV5 pulse>",
                    "channels": ["093", "094"],
                    "preset": "camry-2018-sdof",
                    "target": "crush",
                    "window": {"start": 0.0, "end": 0.1},
                    "parameters": [
                        {"path": "model.elements.front_structure.stiffness", "lower": 1e5, "upper": 5e6, "initial": 4e5}
                    ],
                }
            ]
        },
    )

    name: str = Field("calibration", max_length=200, description="Free label")
    pulse_id: str = Field(min_length=1, max_length=64, description="The stored pulse to fit")
    channels: list[str] | None = Field(
        None, min_length=1, max_length=32, description="Channels fitted (their mean); default all"
    )
    preset: str | None = Field(None, max_length=100, description="A preset name (or give `scenario`)")
    scenario: Scenario | None = Field(None, description="The scenario whose parameters are fitted")
    body: str | None = Field(
        None,
        max_length=100,
        description="Model body compared with the pulse (default: the impact reference body, else chassis)",
    )
    parameters: list[CalibrationParameter] = Field(min_length=1, max_length=8)
    target: Literal["acceleration", "crush"] = Field(
        "crush",
        description="Fit the forward acceleration [m/s^2] or the crush (displacement toward the obstacle "
        "since t = 0) [m]",
    )
    window: CalibrationWindow
    cfc: CfcChoice = Field("60", description="CFC applied to measured and simulated acceleration before fitting")
    bias: bool = Field(True, description="Subtract the mean of the measured pre-impact samples (t < 0)")
    match_impact_speed: bool = Field(True, description="Run a rigid-barrier scenario at the pulse's impact speed")
    max_evaluations: int = Field(200, ge=10, le=5000, description="Most model runs")

    @model_validator(mode="after")
    def _one_model(self) -> CalibrationRequest:
        if (self.preset is None) == (self.scenario is None):
            raise ValidationError.from_exception_data(
                "CalibrationRequest",
                [field_error(("preset",), "one_model", "give exactly one of preset and scenario", self.preset)],
            )
        paths = [p.path for p in self.parameters]
        dup = next((i for i, p in enumerate(paths) if p in paths[:i]), None)
        if dup is not None:
            raise ValidationError.from_exception_data(
                "CalibrationRequest",
                [field_error(("parameters", dup, "path"), "duplicate_path", "parameter given twice", paths[dup])],
            )
        return self


class FittedParameter(BaseModel):
    """One fitted parameter."""

    path: str
    value: float
    standard_error: float | None = Field(
        description="Approximate 1-sigma error from the Jacobian (J^T J)^-1 s^2; null when not identifiable"
    )
    lower: float
    upper: float
    initial: float
    at_bound: bool


class CalibrationResult(BaseModel):
    """The outcome of a calibration."""

    parameters: list[FittedParameter]
    residual: dict[str, float] = Field(description="rms [target unit], cost (1/2 sum r^2), n_points")
    correlation: dict[str, float] = Field(
        description="pearson [-], r_squared [-], nrmse [-] of simulated against measured over the window"
    )
    metrics: dict[str, dict[str, float | None]] = Field(
        description="measured and simulated dynamic_crush [m], time_of_dynamic_crush [s], peak_deceleration "
        "[m/s^2], time_of_peak_deceleration [s], and their relative errors"
    )
    status: int = Field(description="scipy.optimize.least_squares status")
    message: str
    evaluations: int
    converged: bool = Field(
        False, description="The fit met its tolerances within its evaluation budget and explains the data (R² >= 0.5)"
    )
    warnings: list[Advice] = Field(
        default_factory=list, description="Why the fit may not be trusted: on a bound, iteration limit, poor fit"
    )
    fitted_scenario: Scenario = Field(description="The scenario with the fitted values; POST it to /v1/simulations")


class CalibrationResource(BaseModel):
    """A calibration job (AIP-151 long-running operation)."""

    id: str
    name: str
    state: State
    done: bool
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    request: CalibrationRequest
    progress: dict[str, Any] | None = Field(None, description="evaluations, max_evaluations, cost, parameters")
    error: Problem | None = None
    result: CalibrationResult | None = None
    links: dict[str, str] = Field(default_factory=dict)


class CalibrationList(BaseModel):
    """A page of calibrations, newest first."""

    calibrations: list[CalibrationResource]
    next_page_token: str = ""
