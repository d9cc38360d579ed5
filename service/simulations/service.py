# SPDX-License-Identifier: BSD-3-Clause
"""Simulation use cases: accept a scenario, run it as a job, list, read metrics, histories and severity."""

from __future__ import annotations

import hashlib
import re
import uuid
from typing import Any

import numpy as np
from pydantic import ValidationError
from sqlalchemy.orm import Session

from solver import forward_pulse

from ..kit.codec import unpack
from ..kit.db import as_utc, session_scope, utcnow
from ..kit.jobs import TERMINAL, JobState
from ..kit.problems import IdempotencyConflict, InvalidScenario, NotFound, NotReady, unknown_choice
from ..kit.runner import JobContext, JobFailed, JobKind
from ..kit.settings import Settings
from ..pulses.schemas import SimulationSeverityQuery
from ..pulses.severity import exact_body_metrics, severity_report
from . import repository as repo
from . import worker
from .build import Run, build_run, canonical_hash, solver_model
from .metrics import METRIC_KEYS, derivation_of, expand_channels
from .models import Simulation
from .plausibility import scenario_warnings
from .schemas import Scenario

METRIC_FILTER = re.compile(r"^(?P<metric>[A-Za-z0-9_]+\.[A-Za-z0-9_]+)_(?P<op>lt|le|gt|ge)$")
KIND = "simulation"


def _limit(pointer: str, detail: str, summary: str) -> InvalidScenario:
    field = pointer.strip("/").replace("/", ".")
    return InvalidScenario(
        summary,
        errors=[{"source": "body", "pointer": pointer, "field": field, "detail": detail, "code": "too_many_samples"}],
    )


def check_limits(scenario: Scenario, settings: Settings) -> None:
    """Size limits that depend on settings, as 422 problems naming the field."""
    sim = scenario.simulation
    ratio = sim.end_time / sim.output_interval
    if not ratio < settings.max_samples:  # also catches an infinite ratio
        raise _limit(
            "/simulation/output_interval",
            f"end_time / output_interval + 1 must be <= {settings.max_samples}",
            f"{ratio + 1:.6g} output samples exceed the limit of {settings.max_samples}",
        )
    samples = scenario.impact.samples
    if samples is not None and len(samples) > settings.max_tabulated_points:
        raise _limit(
            "/impact/samples",
            f"at most {settings.max_tabulated_points} samples",
            f"{len(samples)} pulse samples exceed the limit of {settings.max_tabulated_points}",
        )


def prepare(scenario: Scenario, settings: Settings) -> Run:
    """The solver run of an accepted scenario: limits checked, the model built (the solver's own checks as 422s)."""
    check_limits(scenario, settings)
    try:
        return build_run(scenario)
    except ValueError as exc:
        raise InvalidScenario(f"the solver refuses this scenario: {exc}") from exc


def create_simulation(
    *, session: Session, settings: Settings, scenario: Scenario, idempotency_key: str | None
) -> tuple[Simulation, Run | None]:
    """Insert the job row (or find the idempotent twin); returns (simulation, run to dispatch or None)."""
    idempotency_key = idempotency_key or None  # an empty header is no key
    run = prepare(scenario, settings)
    doc = scenario.model_dump(mode="json")
    digest = canonical_hash(doc)
    body_hash = hashlib.sha256((digest + "|" + scenario.name).encode()).hexdigest()
    if idempotency_key:
        twin = repo.get_by_idempotency_key(session=session, key=idempotency_key)
        if twin is not None:
            twin_hash = hashlib.sha256((twin.request_hash + "|" + twin.name).encode()).hexdigest()
            if twin_hash != body_hash:
                raise IdempotencyConflict(
                    "this Idempotency-Key was used with a different scenario",
                    errors=[
                        {
                            "source": "header",
                            "pointer": "/Idempotency-Key",
                            "field": "Idempotency-Key",
                            "detail": "key reused with another body",
                            "code": "idempotency_conflict",
                        }
                    ],
                )
            return twin, None
    now = utcnow()
    sim = Simulation(
        id=str(uuid.uuid4()),
        name=scenario.name,
        state=JobState.queued,
        scenario=doc,
        request_hash=digest,
        idempotency_key=idempotency_key,
        attempts=0,
        created_at=now,
        updated_at=now,
    )
    source = repo.find_reusable(session=session, request_hash=digest) if settings.reuse_results else None
    if source is None:
        repo.insert_simulation(session=session, sim=sim)  # the row only: nothing else of it is loaded or changed
        return sim, run
    repo.add_simulation(session=session, sim=sim)
    repo.copy_result(session=session, source=source, target=sim)
    sim.state, sim.metrics, sim.started_at, sim.finished_at = JobState.succeeded, source.metrics, now, now
    sim.message = f"reused the stored result of {source.id}"
    session.flush()
    return sim, None


def run_job(ctx: JobContext) -> None:
    """The job's body: the run in a worker, which stores the outcome itself."""
    run = ctx.payload
    if run is None:  # recovered at start or retried: rebuild it from the stored scenario
        with session_scope(ctx.sessions) as s:
            sim = repo.get_simulation(session=s, sim_id=ctx.job_id)
            doc = sim.scenario if sim is not None else None
        if doc is None:
            return
        try:
            run = build_run(Scenario.model_validate(doc))
        except (ValidationError, ValueError) as exc:
            raise JobFailed(
                "invalid-scenario", "Invalid scenario", f"the stored scenario no longer solves: {exc}", status=422
            ) from exc
    ctx.run(worker.execute, ctx.job_id, run)


def job_kind(settings: Settings) -> JobKind:
    """How the runner runs simulations."""
    return JobKind(
        KIND, Simulation, run_job, timeout=settings.job_timeout, attempts=settings.job_attempts, slots=settings.workers
    )


def get_simulation(*, session: Session, sim_id: str) -> Simulation:
    """One simulation, or a 404."""
    sim = repo.get_simulation(session=session, sim_id=sim_id)
    if sim is None:
        raise NotFound(f"no simulation {sim_id}")
    return sim


def read_simulation(*, session: Session, sim_id: str) -> Any:
    """One simulation's row as plain values (for its resource), or a 404."""
    row = repo.read_simulation(session=session, sim_id=sim_id)
    if row is None:
        raise NotFound(f"no simulation {sim_id}")
    return row


def to_resource(sim: Any) -> dict[str, Any]:
    """The API representation of a simulation (a row or an object with the table's attributes)."""
    return {
        "id": sim.id,
        "name": sim.name,
        "state": sim.state.value,
        "done": sim.state in TERMINAL,
        "created_at": as_utc(sim.created_at),
        "started_at": as_utc(sim.started_at),
        "finished_at": as_utc(sim.finished_at),
        "scenario": sim.scenario,
        "error": sim.error if sim.state == JobState.failed else None,
        "metrics": sim.metrics if sim.state == JobState.succeeded else None,
        "links": {
            "self": f"/v1/simulations/{sim.id}",
            "timeseries": f"/v1/simulations/{sim.id}/timeseries",
            "plot": f"/v1/simulations/{sim.id}/plot",
            "page": f"/simulations/{sim.id}",
        },
        "warnings": scenario_warnings(sim.scenario),
    }


def metric_bounds(params: dict[str, str]) -> list[tuple[str, str, float]]:
    """``<metric>_<op>=value`` query parameters; the metric must be one the service computes."""
    out = []
    for key, raw in params.items():
        m = METRIC_FILTER.match(key)
        if not m:
            continue
        if m["metric"].split(".", 1)[1] not in METRIC_KEYS:
            group = m["metric"].split(".", 1)[0]
            raise unknown_choice(
                m["metric"], [f"{group}.{k}" for k in sorted(METRIC_KEYS)], what="metric", pointer=f"/{key}"
            )
        try:
            value = float(raw)
        except ValueError:
            value = float("nan")
        if not np.isfinite(value):
            raise InvalidScenario(
                f"{key} must be a finite number",
                errors=[
                    {
                        "source": "query",
                        "pointer": f"/{key}",
                        "field": key,
                        "detail": "not a finite number",
                        "code": "float_parsing",
                    }
                ],
            )
        out.append((m["metric"], m["op"], value))
    return out


def timeseries(
    *, session: Session, sim: Simulation, channels: list[str] | None
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time vector and the selected channels of a succeeded run."""
    if sim.state != JobState.succeeded:
        raise NotReady(f"simulation {sim.id} is {sim.state.value}")
    hist = repo.get_history(session=session, sim_id=sim.id)
    if hist is None:
        raise NotReady(f"simulation {sim.id} has no stored histories")
    data = unpack(hist.data, len(hist.channels), hist.n_samples)
    derivation = hist.derivation
    if derivation is None and not any(c.endswith(".force") for c in hist.channels):
        # stored before histories carried their derivation: the model says how the other channels follow
        derivation = derivation_of(solver_model(Scenario.model_validate(sim.scenario)))
    every = expand_channels(dict(zip(hist.channels, data, strict=True)), derivation)
    if channels:
        for c in channels:
            if c not in every:
                raise unknown_choice(c, list(every), what="channel", pointer="/channels")
        names = channels
    else:
        names = list(every)
    t = np.arange(hist.n_samples, dtype=float) * hist.output_interval
    return t, {n: every[n] for n in names}


def body_names(*, session: Session, sim: Simulation) -> list[str]:
    """The bodies of a stored run, in model order (from its histories)."""
    hist = repo.get_history(session=session, sim_id=sim.id)
    channels = hist.channels if hist is not None else []
    return [c.removesuffix(".displacement") for c in channels if c.endswith(".displacement")]


def simulation_severity(*, session: Session, sim: Simulation, query: SimulationSeverityQuery) -> dict[str, Any]:
    """Crash-severity metrics of a simulated body's pulse (default: the impact reference body, else chassis).

    Unfiltered, the peaks come from the run's exact metrics; a run with no impact (a force pulse) has no impact
    speed and omits the metrics that need one.
    """
    if sim.state != JobState.succeeded:
        raise NotReady(f"simulation {sim.id} is {sim.state.value}")
    names = body_names(session=session, sim=sim)
    impact = (sim.metrics or {}).get("impact")
    body = query.body
    if body is None:
        ref = (impact or {}).get("reference_body")
        body = ref if ref in names else ("chassis" if "chassis" in names else names[-1])
    if body not in names:
        raise unknown_choice(body, names, what="body", pointer="/body")
    quantities = ("acceleration", "velocity", "displacement")
    t, data = timeseries(session=session, sim=sim, channels=[f"{body}.{q}" for q in quantities])
    a, v, x = (np.asarray(data[f"{body}.{q}"], dtype=float) for q in quantities)
    exact = exact_body_metrics(
        (sim.metrics or {})[body],
        query.classes(),
        first={"velocity": float(v[0]), "displacement": float(x[0])},
        last_velocity=float(v[-1]),
    )
    forward, speed = forward_pulse(a, v)
    return severity_report(
        {body: (np.asarray(t, dtype=float), forward)},
        impact_speed=None if impact is None else speed,
        options=query,
        bias=False,
        source={"simulation": sim.id, "body": body},
        exact={body: exact},
    )
