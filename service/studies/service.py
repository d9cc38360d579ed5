# SPDX-License-Identifier: BSD-3-Clause
"""Study use cases: check a request, accept it as a job, read, cancel, run one row as a simulation."""

from __future__ import annotations

import difflib
import uuid
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError
from sqlalchemy.orm import Session

from solver import PEAK_KEYS, LinearModel

from ..kit.db import as_utc, utcnow
from ..kit.jobs import TERMINAL, JobState
from ..kit.problems import Conflict, InvalidScenario, NotFound, field_problem
from ..kit.settings import Settings
from ..presets.catalog import PRESETS
from ..simulations.build import Model, Run, build_run
from ..simulations.metrics import ELEMENT_KEYS, ENERGY_KEYS, IMPACT_KEYS
from ..simulations.parameters import Parameter, UnknownParameter, lookup, parameters, path_problem, set_values
from ..simulations.schemas import Scenario
from ..simulations.service import check_limits
from ..views.units import metric_unit
from . import repository as repo
from .design import design_size
from .evaluation import batch_plan
from .models import Study
from .schemas import StudyRequest
from .table import row_page


@dataclass(frozen=True)
class Plan:
    """A checked study: its base scenario document and run, the parameters, the metrics per row."""

    doc: dict[str, Any]
    run: Run
    params: list[Parameter]
    metrics: tuple[str, ...]


def base_scenario(req: StudyRequest) -> Scenario:
    """The base scenario (a preset's or the request's)."""
    sc = PRESETS[req.preset].scenario if req.preset is not None else req.base
    assert sc is not None
    return sc


def plan_of(req: StudyRequest) -> Plan:
    """The plan of a request already checked (a stored study's)."""
    sc = base_scenario(req)
    table = parameters(sc)
    params = [lookup(sc, p.path, table) for p in req.parameters]
    metrics = (
        req.metric_names()
        if req.metrics
        else tuple(dict.fromkeys(default_metrics(solver_model_of(sc)) + req.metric_names()))
    )
    return Plan(sc.model_dump(mode="json"), build_run(sc), params, metrics)


def solver_model_of(sc: Scenario) -> Model:
    """The base scenario's solver model."""
    return build_run(sc).model


def metric_keys(model: Model) -> dict[str, frozenset[str]]:
    """Metric keys each group of a model offers (``<group>.<key>``)."""
    crush = not isinstance(model, LinearModel)
    body = frozenset((*PEAK_KEYS, "settling_time"))
    element = frozenset((*ELEMENT_KEYS, *(("plastic_energy", "permanent_set") if crush else ())))
    groups = {b: body for b in model.body_names} | {e: element for e in model.element_names}
    groups["energy"] = frozenset((*ENERGY_KEYS, *(("plastic_final",) if crush else ())))
    if crush:
        groups["impact"] = frozenset(IMPACT_KEYS)
    return groups


def default_metrics(model: Model) -> tuple[str, ...]:
    """Largest and smallest displacement, velocity and acceleration of every body."""
    return tuple(
        f"{b}.{p}_{q}"
        for b in model.body_names
        for q in ("displacement", "velocity", "acceleration")
        for p in ("max", "min")
    )


def _extremes(req: StudyRequest) -> list[tuple[str, list[float]]]:
    """Per parameter, the request field naming its range and the range's ends (the fields' rules are intervals)."""
    out = []
    for p in req.parameters:
        if req.kind == "grid" and p.values is not None:
            out.append(("values", sorted({min(p.values), max(p.values)})))
        else:
            out.append(("lower", sorted({v for v in (p.lower, p.upper) if v is not None})))
    return out


def _check_parameters(req: StudyRequest, sc: Scenario, settings: Settings) -> list[Parameter]:
    table = parameters(sc)
    doc = sc.model_dump(mode="json")
    params: list[Parameter] = []
    for i, p in enumerate(req.parameters):
        try:
            params.append(lookup(sc, p.path, table))
        except UnknownParameter as exc:
            raise path_problem(f"/parameters/{i}/path", exc) from None
    extremes = _extremes(req)
    for i, (field, vals) in enumerate(extremes):
        for v in vals:
            where = field if field == "values" or v == vals[0] else "upper"
            _valid(
                doc,
                [params[i]],
                [v],
                settings,
                f"/parameters/{i}/{where}",
                f"{params[i].path} = {v:g} is not a valid scenario",
            )
    for which, pick in (("lowest", 0), ("highest", -1)):
        _valid(
            doc,
            params,
            [vals[pick] for _, vals in extremes],
            settings,
            "/parameters",
            f"every parameter at its {which} value is not a valid scenario",
            "invalid_combination",
        )
    return params


def _valid(
    doc: dict[str, Any],
    params: list[Parameter],
    values: list[float],
    settings: Settings,
    pointer: str,
    what: str,
    code: str = "invalid_value",
) -> None:
    """A 422 at ``pointer`` unless the document with these values is a valid scenario within the limits."""
    for p, v in zip(params, values, strict=True):
        if not p.bounds.contains(v):
            raise field_problem(
                pointer, f"{what}: {p.path} must lie in [{p.bounds.lower:g}, {p.bounds.upper:g}] {p.unit}", code
            )
    try:
        check_limits(Scenario.model_validate(set_values(doc, params, values)), settings)
    except (ValidationError, InvalidScenario) as exc:
        msg = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else exc.detail
        raise field_problem(pointer, f"{what}: {msg}", code) from None


def _check_metrics(req: StudyRequest, model: Model) -> None:
    groups = metric_keys(model)
    named: list[tuple[str, str]] = [(f"/metrics/{i}", m) for i, m in enumerate(req.metrics or [])]
    if req.objective is not None:
        named.append(("/objective/metric", req.objective.metric))
    named += [(f"/constraints/{i}/metric", c.metric) for i, c in enumerate(req.constraints)]
    named += [(f"/targets/{i}/metric", t.metric) for i, t in enumerate(req.targets)]
    if req.rank_by is not None:
        named.append(("/rank_by", req.rank_by))
    every = [f"{g}.{k}" for g, keys in groups.items() for k in sorted(keys)]
    for pointer, m in named:
        group, key = m.split(".", 1)
        close = difflib.get_close_matches(m, every, n=1, cutoff=0.5)
        hint = {"closest": close[0] if close else None, "choices": every}
        if group not in groups:
            raise field_problem(
                pointer,
                f"{m} is not a metric: no body or element {group!r} (groups: {sorted(groups)})"
                + (f"; did you mean {close[0]!r}?" if close else ""),
                "unknown_metric",
                **hint,
            )
        if key not in groups[group]:
            raise field_problem(
                pointer,
                f"{m} is not a metric; {group} has {sorted(groups[group])}"
                + (f"; did you mean {close[0]!r}?" if close else ""),
                "unknown_metric",
                **hint,
            )


def check(*, settings: Settings, req: StudyRequest) -> tuple[Plan, int]:
    """422s naming the field for what the schema cannot see; returns the plan and the number of rows."""
    if req.preset is not None and req.preset not in PRESETS:
        close = difflib.get_close_matches(req.preset, sorted(PRESETS), n=1, cutoff=0.4)
        raise field_problem(
            "/preset",
            f"unknown preset; one of {sorted(PRESETS)}" + (f"; did you mean {close[0]!r}?" if close else ""),
            "unknown_preset",
            closest=close[0] if close else None,
            choices=sorted(PRESETS),
        )
    sc = base_scenario(req)
    try:
        check_limits(sc, settings)
    except InvalidScenario as exc:
        raise field_problem(
            "/base" + (exc.errors or [{}])[0].get("pointer", ""), exc.detail or "over a limit", "limit"
        ) from None
    _check_parameters(req, sc, settings)
    _check_metrics(req, solver_model_of(sc))
    rows = design_size(req)
    if rows > settings.max_study_scenarios:
        pointer = {"grid": "/parameters", "optimize": "/max_iterations"}.get(req.kind, "/n")
        raise field_problem(
            pointer,
            f"the study has {rows} scenarios, beyond the limit of {settings.max_study_scenarios}",
            "too_many_scenarios",
        )
    if req.kind == "sensitivity" and req.n is not None and (req.n & (req.n - 1) or req.n < 16):
        raise field_problem("/n", "Saltelli sampling needs n to be a power of 2, at least 16", "not_power_of_two")
    return plan_of(req), rows


def chunk_rows(settings: Settings, plan: Plan) -> int:
    """Rows per chunk, fixed when the study is created (a resumed study keeps its chunks)."""
    vectorised = batch_plan(plan.run, plan.params, plan.metrics) is not None
    # a row run in full takes milliseconds: small chunks keep a simulation from waiting long behind one
    return settings.study_chunk_rows if vectorised else max(16, settings.study_chunk_rows // 64)


def create(*, session: Session, settings: Settings, req: StudyRequest) -> Study:
    """Check the request and insert its job row (committed by the caller before dispatch)."""
    plan, rows = check(settings=settings, req=req)
    now = utcnow()
    study = Study(
        id=str(uuid.uuid4()),
        name=req.name,
        kind=req.kind,
        state=JobState.queued,
        request=req.model_dump(mode="json"),
        attempts=0,
        rows_total=rows,
        rows_done=0,
        rows_failed=0,
        columns={
            "parameters": [p.path for p in req.parameters],
            "metrics": list(plan.metrics),
            "chunk_rows": chunk_rows(settings, plan),
        },
        created_at=now,
        updated_at=now,
    )
    return repo.add_study(session=session, study=study)


def get(*, session: Session, study_id: str) -> Study:
    """One study, or a 404."""
    row = repo.get_study(session=session, study_id=study_id)
    if row is None:
        raise NotFound(f"no study {study_id}")
    return row


def is_done(row: Study) -> bool:
    """Terminal, and for a cancel: its in-flight chunks stored and its summary written."""
    return row.state in TERMINAL and row.finished_at is not None


def to_resource(row: Study) -> dict[str, Any]:
    """The API representation of a study row."""
    started = as_utc(row.started_at)
    end = as_utc(row.finished_at) if is_done(row) else utcnow()
    elapsed = (end - started).total_seconds() if started and end else None
    rate = row.rows_done / elapsed if elapsed and row.rows_done else None
    eta = 0.0 if is_done(row) else (max(row.rows_total - row.rows_done, 0) / rate if rate else None)
    return {
        "id": row.id,
        "name": row.name,
        "state": row.state.value,
        "done": is_done(row),
        "created_at": as_utc(row.created_at),
        "started_at": started,
        "finished_at": as_utc(row.finished_at),
        "request": row.request,
        "columns": row.columns,
        "progress": {
            "done": row.rows_done,
            "total": row.rows_total,
            "failed": row.rows_failed,
            "elapsed": elapsed,
            "eta": eta,
            "rate": rate,
        },
        "error": row.error if row.state == JobState.failed else None,
        "summary": row.summary,
        "result": row.result,
        "links": {
            "self": f"/v1/studies/{row.id}",
            "rows": f"/v1/studies/{row.id}/rows",
            "csv": f"/v1/studies/{row.id}/rows.csv",
            "cancel": f"/v1/studies/{row.id}:cancel",
        },
    }


def cancel(*, session: Session, study_id: str) -> Study:
    """Record the cancel of an unfinished study; it keeps the rows it finished."""
    row = get(session=session, study_id=study_id)
    if not repo.cancel_study(session=session, study_id=study_id, now=utcnow()):
        raise Conflict(f"study {study_id} is already {row.state.value}")
    session.expire(row)
    return row


def row_scenario(*, session: Session, row: Study, index: int) -> Scenario:
    """The scenario of one stored row (to run it as a simulation)."""
    if not 0 <= index < max(row.rows_total, row.rows_done):
        raise NotFound(f"study {row.id} has no row {index}")
    page, _ = row_page(session=session, row=row, offset=index, size=1)
    if not page or page[0]["index"] != index:
        raise NotFound(f"row {index} of study {row.id} is not stored (yet)")
    req = StudyRequest.model_validate(row.request)
    plan = plan_of(req)
    x = np.array([page[0]["parameters"][p.path] for p in req.parameters])
    doc = set_values(plan.doc, plan.params, list(x)) | {"name": f"{req.name} row {index}"}
    try:
        return Scenario.model_validate(doc)
    except ValidationError as exc:
        raise field_problem(
            "/index", f"row {index} is not a valid scenario: {exc.errors()[0]['msg']}", "invalid_row"
        ) from None


def column_units(row: Study) -> dict[str, str]:
    """The SI unit of each parameter and metric column of a study."""
    req = StudyRequest.model_validate(row.request)
    plan = plan_of(req)
    out = {p.path: q.unit for p, q in zip(req.parameters, plan.params, strict=True)}
    for m in (row.columns or {}).get("metrics", []):
        group, key = m.split(".", 1)
        out[m] = metric_unit(key) or metric_unit(group)
    return out
