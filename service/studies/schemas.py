# SPDX-License-Identifier: BSD-3-Clause
"""Design-study requests, resources and row tables."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import InitErrorDetails

from ..kit.problems import Problem
from ..kit.schemas import Strict, field_error
from ..simulations.schemas import Scenario

MetricName = Annotated[
    str,
    Field(
        min_length=3,
        max_length=200,
        pattern=r"^[A-Za-z0-9_\-]+\.[A-Za-z0-9_]+$",
        description="<body|element|energy|impact>.<key>, e.g. chassis.max_displacement "
        "[m], chassis.max_acceleration [m/s^2]",
    ),
]
StudyState = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class StudyParameter(Strict):
    """A scenario number varied by the study, addressed by a dotted path (list items by index or name)."""

    path: str = Field(
        min_length=3,
        max_length=300,
        pattern=r"^[A-Za-z0-9_\-]+(\.[A-Za-z0-9_\-]+)+$",
        description="e.g. vehicle.crash_box_left.stiffness, impact.peak_force, "
        "model.elements.front_structure.stiffness",
    )
    lower: float | None = Field(
        None, allow_inf_nan=False, description="Lower bound, in the field's SI unit (sample, sensitivity, optimize)"
    )
    upper: float | None = Field(None, allow_inf_nan=False, description="Upper bound, in the field's SI unit")
    values: list[Annotated[float, Field(allow_inf_nan=False)]] | None = Field(
        None, min_length=1, max_length=1000, description="Grid values, in the field's SI unit (grid)"
    )
    scale: Literal["linear", "log"] = Field("linear", description="Uniform or log-uniform between the bounds")

    @model_validator(mode="after")
    def _bounds(self) -> StudyParameter:
        errors: list[InitErrorDetails] = []
        if self.values is None and (self.lower is None or self.upper is None):
            errors.append(field_error(("lower",), "missing_bounds", "give lower and upper, or values", self.lower))
        elif self.lower is not None and self.upper is not None and not self.lower < self.upper:
            errors.append(field_error(("upper",), "bounds_reversed", "upper must be greater than lower", self.upper))
        elif self.scale == "log" and self.lower is not None and self.lower <= 0:
            errors.append(field_error(("lower",), "log_bounds", "a log scale needs lower > 0", self.lower))
        if errors:
            raise ValidationError.from_exception_data("StudyParameter", errors)
        return self


class StudyObjective(Strict):
    """The metric an optimisation minimises (or maximises)."""

    metric: MetricName
    sense: Literal["min", "max"] = "min"
    absolute: bool = Field(False, description="Optimise the metric's absolute value")


class StudyConstraint(Strict):
    """A bound on a metric the optimum must respect."""

    metric: MetricName
    op: Literal["<=", ">="]
    value: float = Field(allow_inf_nan=False, description="Bound, in the metric's SI unit")


class StudyTarget(Strict):
    """A value a metric should hit (inverse problem)."""

    metric: MetricName
    value: float = Field(allow_inf_nan=False, description="Target, in the metric's SI unit")


class StudyRequest(Strict):
    """A design study over a base scenario: grid, sample, sensitivity or optimize."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "name": "crash-box stiffness sweep",
                    "kind": "sample",
                    "preset": "paper",
                    "n": 1024,
                    "sampler": "sobol",
                    "seed": 1,
                    "parameters": [
                        {"path": "vehicle.crash_box_left.stiffness", "lower": 20000, "upper": 80000},
                        {"path": "vehicle.crash_box_right.stiffness", "lower": 20000, "upper": 80000},
                        {"path": "impact.peak_force", "lower": 36000, "upper": 108000},
                    ],
                    "metrics": ["chassis.max_displacement", "chassis.max_acceleration"],
                }
            ]
        },
    )

    name: str = Field("study", max_length=200, description="Free label")
    kind: Literal["grid", "sample", "sensitivity", "optimize"]
    preset: str | None = Field(None, max_length=100, description="A preset name as the base (or give `base`)")
    base: Scenario | None = Field(None, description="The base scenario (any scenario /v1/simulations accepts)")
    parameters: list[StudyParameter] = Field(min_length=1, max_length=20)
    metrics: list[MetricName] | None = Field(
        None,
        max_length=100,
        description="Metrics per row (default: max and min displacement [m], velocity [m/s] "
        "and acceleration [m/s^2] of every body); objective, constraint and "
        "target metrics are added",
    )
    n: int | None = Field(
        None,
        ge=1,
        description="sample: scenarios; sensitivity: Saltelli base samples N "
        "(N (P + 2) rows; a power of 2; omit for local only)",
    )
    sampler: Literal["lhs", "sobol", "halton"] = Field("sobol", description="sample: design (scipy.stats.qmc)")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="Seed of samplers and optimiser")
    objective: StudyObjective | None = Field(None, description="optimize: what to minimise or maximise")
    constraints: list[StudyConstraint] = Field(default_factory=list, max_length=20, description="optimize")
    targets: list[StudyTarget] = Field(
        default_factory=list, max_length=20, description="optimize: metrics to hit (instead of an objective)"
    )
    max_iterations: int = Field(60, ge=1, le=1000, description="optimize: differential-evolution generations")
    population: int = Field(15, ge=4, le=100, description="optimize: population per parameter")
    tolerance: float = Field(1e-6, gt=0, le=1, description="optimize: relative convergence tolerance")
    keep_histories: int = Field(0, ge=0, le=100, description="Run the best rows as simulations (histories kept)")
    rank_by: MetricName | None = Field(
        None, description="Metric that orders the best rows (default: objective or the first metric)"
    )
    rank_order: Literal["min", "max"] = Field("min", description="Best rows have the smallest or largest rank_by")

    @model_validator(mode="after")
    def _consistent(self) -> StudyRequest:
        errors: list[InitErrorDetails] = []
        if (self.preset is None) == (self.base is None):
            errors.append(field_error(("preset",), "one_model", "give exactly one of preset and base", self.preset))
        paths = [p.path for p in self.parameters]
        for i, p in enumerate(self.parameters):
            if p.path in paths[:i]:
                errors.append(field_error(("parameters", i, "path"), "duplicate_path", "parameter given twice", p.path))
            if self.kind == "grid" and p.values is None:
                errors.append(field_error(("parameters", i, "values"), "missing_values", "a grid needs values", None))
            if self.kind != "grid" and (p.lower is None or p.upper is None):
                errors.append(
                    field_error(
                        ("parameters", i, "lower"), "missing_bounds", f"a {self.kind} study needs lower and upper", None
                    )
                )
        if self.kind == "sample" and self.n is None:
            errors.append(field_error(("n",), "missing", "a sample study needs n", None))
        if self.kind == "optimize":
            if (self.objective is None) == (not self.targets):
                errors.append(field_error(("objective",), "one_goal", "give an objective or targets, not both", None))
        else:
            for f in ("objective", "constraints", "targets"):
                if getattr(self, f):
                    errors.append(field_error((f,), "optimize_only", f"{f} only applies to kind 'optimize'", None))
        if errors:
            raise ValidationError.from_exception_data("StudyRequest", errors)
        return self

    def metric_names(self) -> tuple[str, ...]:
        """Requested metrics plus those the objective, constraints, targets and ranking need, once each."""
        names = list(self.metrics or [])
        extra = (
            ([self.objective.metric] if self.objective else [])
            + [c.metric for c in self.constraints]
            + [t.metric for t in self.targets]
            + ([self.rank_by] if self.rank_by else [])
        )
        return tuple(dict.fromkeys(names + extra))


class StudyProgress(BaseModel):
    """How far a study is."""

    done: int = Field(description="Scenarios evaluated and stored")
    total: int = Field(description="Scenarios in the design (optimize: the evaluation budget)")
    failed: int = Field(0, description="Rows whose solve failed (metrics null)")
    elapsed: float | None = Field(None, description="Seconds since the study started [s]")
    eta: float | None = Field(None, description="Estimated seconds left [s]")
    rate: float | None = Field(None, description="Scenarios per second so far [1/s]")


class StudyResource(BaseModel):
    """A design study (AIP-151 long-running operation)."""

    id: str
    name: str
    state: StudyState
    done: bool
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    request: StudyRequest
    columns: dict[str, Any] | None = Field(
        None, description="parameters (paths) and metrics of the rows, and chunk_rows (rows per stored chunk)"
    )
    progress: StudyProgress
    error: Problem | None = None
    summary: dict[str, Any] | None = Field(
        None, description="Per metric: count, min, max, mean, std and quantiles q01..q99 (metric unit); best rows"
    )
    result: dict[str, Any] | None = Field(
        None,
        description="sensitivity: local elasticities and swings, Sobol S1/ST with 95 % half-widths; optimize: "
        "optimum, constraints or targets, history; simulations of the kept rows",
    )
    links: dict[str, str] = Field(default_factory=dict)


class StudyList(BaseModel):
    """A page of studies, newest first."""

    studies: list[StudyResource]
    next_page_token: str = ""


class StudyRow(BaseModel):
    """One evaluated scenario of a study."""

    index: int = Field(description="Row number in design order")
    ok: bool = Field(description="False when the solve failed (metrics null)")
    parameters: dict[str, float]
    metrics: dict[str, float | None]


class StudyRows(BaseModel):
    """A page of study rows, in design order (AIP-158)."""

    rows: list[StudyRow]
    next_page_token: str = ""
