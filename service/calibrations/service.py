# SPDX-License-Identifier: BSD-3-Clause
"""Calibration use cases: check a request against its pulse and scenario, accept it as a job, read it."""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np
from pydantic import ValidationError
from sqlalchemy.orm import Session

from solver import cfc_filter

from ..kit.db import as_utc, utcnow
from ..kit.jobs import TERMINAL, JobState
from ..kit.problems import NotFound, field_problem
from ..kit.runner import JobContext, JobKind
from ..kit.settings import Settings
from ..presets.catalog import PRESETS
from ..pulses import repository as pulses_repo
from ..pulses.models import Pulse
from ..pulses.service import mean_of, select_channels
from ..simulations.build import solver_model
from ..simulations.parameters import set_values
from ..simulations.schemas import Scenario
from . import repository as repo
from .fitting import execute
from .models import Calibration
from .scenario import base_document, body_of, fitted_parameters, start_values
from .schemas import CalibrationRequest

KIND = "calibration"


def check(*, session: Session, settings: Settings, req: CalibrationRequest) -> Pulse:
    """Everything that can be checked before the job is accepted, as 422s naming the field."""
    if req.preset is not None and req.preset not in PRESETS:
        raise field_problem("/preset", f"no preset {req.preset!r}; presets are {sorted(PRESETS)}", "unknown_preset")
    if req.max_evaluations > settings.max_calibration_evaluations:
        raise field_problem(
            "/max_evaluations", f"at most {settings.max_calibration_evaluations} evaluations", "too_many_evaluations"
        )
    pulse = pulses_repo.get_pulse(session=session, pulse_id=req.pulse_id)
    if pulse is None:
        raise field_problem("/pulse_id", f"no pulse {req.pulse_id}", "unknown_pulse")
    chans = select_channels(pulse, req.channels, source="body", pointer="/channels")
    t, _ = mean_of(chans, source="body", pointer="/channels")
    if req.window.end > t[-1] + 1e-12:
        raise field_problem("/window/end", f"the pulse ends at {t[-1]:g} s", "beyond_record")
    if req.cfc != "none" and chans[0].sample_interval is None:
        raise field_problem("/cfc", "a filtered fit needs uniformly sampled data; use cfc 'none'", "non_uniform")
    doc = base_document(req, pulse.impact_speed)
    params = fitted_parameters(req, Scenario.model_validate(doc))
    start = start_values(req, doc, params)
    for i, p in enumerate(req.parameters):  # the cross-field rules of the scenario, at each extreme
        for label in ("initial", "lower", "upper"):
            values = list(start)
            values[i] = start[i] if label == "initial" else getattr(p, label)
            try:
                Scenario.model_validate(set_values(doc, params, values))
            except ValidationError as exc:
                e = exc.errors()[0]
                loc = ".".join(map(str, e["loc"]))
                raise field_problem(
                    f"/parameters/{i}/{label}",
                    f"{p.path} = {values[i]:g} makes the scenario invalid at {loc}: {e['msg']}",
                    "invalid_scenario",
                ) from exc
    sc = Scenario.model_validate(set_values(doc, params, start))
    body = body_of(req, sc)
    if body not in solver_model(sc).body_names:
        raise field_problem("/body", f"no body {body!r} in the model", "unknown_body")
    if chans[0].sample_interval is not None and req.cfc != "none":
        try:
            cfc_filter(np.zeros(8), chans[0].sample_interval, int(req.cfc))
        except ValueError as exc:
            raise field_problem("/cfc", str(exc), "invalid_filter") from exc
    return pulse


def create(*, session: Session, settings: Settings, req: CalibrationRequest) -> Calibration:
    """Insert the job row (the caller commits, then dispatches)."""
    check(session=session, settings=settings, req=req)
    now = utcnow()
    cal = Calibration(
        id=str(uuid.uuid4()),
        name=req.name,
        state=JobState.queued,
        request=req.model_dump(mode="json", exclude_none=False),
        pulse_id=req.pulse_id,
        attempts=0,
        progress={"evaluations": 0, "max_evaluations": req.max_evaluations},
        created_at=now,
        updated_at=now,
    )
    return repo.add_calibration(session=session, cal=cal)


def run_job(ctx: JobContext) -> None:
    """The job's body: the fit in a worker, which stores its progress and outcome itself."""
    ctx.run(execute, ctx.job_id)


def job_kind(settings: Settings) -> JobKind:
    """How the runner runs calibrations."""
    return JobKind(
        KIND,
        Calibration,
        run_job,
        timeout=settings.calibration_timeout,
        attempts=settings.job_attempts,
        slots=settings.workers,
    )


def get(*, session: Session, cal_id: str) -> Calibration:
    """One calibration, or a 404."""
    cal = repo.get_calibration(session=session, cal_id=cal_id)
    if cal is None:
        raise NotFound(f"no calibration {cal_id}")
    return cal


def to_resource(cal: Calibration) -> dict[str, Any]:
    """The API representation of a calibration row."""
    return {
        "id": cal.id,
        "name": cal.name,
        "state": cal.state.value,
        "done": cal.state in TERMINAL,
        "created_at": as_utc(cal.created_at),
        "started_at": as_utc(cal.started_at),
        "finished_at": as_utc(cal.finished_at),
        "request": cal.request,
        "progress": cal.progress,
        "error": cal.error if cal.state == JobState.failed else None,
        "result": cal.result if cal.state == JobState.succeeded else None,
        "links": {"self": f"/v1/calibrations/{cal.id}", "pulse": f"/v1/pulses/{cal.pulse_id}"},
    }
