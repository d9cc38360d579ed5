# SPDX-License-Identifier: BSD-3-Clause
"""Simulation routes: accept, poll, list, histories, severity, delete."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Header, Path, Query, Request, Response
from fastapi.responses import StreamingResponse
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from ..kit.csv_export import csv_chunks
from ..kit.deps import RunnerDep, SessionDep, SettingsDep
from ..kit.http import operation_response
from ..kit.jobs import TERMINAL, JobState
from ..kit.pagination import next_page_token, page_cursor
from ..kit.problems import PROBLEMS, FastJSON, InvalidScenario
from ..kit.settings import Settings
from ..pulses.schemas import SeverityReport, SimulationSeverityQuery
from ..views.decimate import minmax_indices, window
from ..views.units import UnitSystem, channel_unit, label, scale_array, scale_metrics, scale_severity
from . import repository as repo
from . import service as svc
from .build import Run
from .schemas import (
    BARRIER_EXAMPLE,
    PAPER_EXAMPLE,
    Scenario,
    SimulationList,
    SimulationRequest,
    SimulationResource,
    TimeSeries,
)
from .start import requested_scenario

router = APIRouter(prefix="/v1/simulations", tags=["simulations"])
SimulationID = Annotated[str, Path(description="Simulation id (UUID)", max_length=64)]


def _resource_response(sim_res: dict[str, Any], status: int) -> FastJSON:
    model = SimulationResource.model_validate(sim_res)
    return operation_response(model, f"/v1/simulations/{model.id}", status)


@router.post(
    "",
    status_code=202,
    response_model=SimulationResource,
    responses={
        201: {"model": SimulationResource, "description": "Finished within the wait (with ?wait=true)"},
        202: {"model": SimulationResource, "description": "Accepted; poll the Location"},
        **PROBLEMS,
    },
)
async def create_simulation(
    session: SessionDep,
    settings: SettingsDep,
    runner: RunnerDep,
    scenario: Annotated[
        SimulationRequest | None,
        Body(
            openapi_examples={
                "paper": {"summary": "The paper's baseline", "value": PAPER_EXAMPLE},
                "barrier": {"summary": "A free model into a rigid wall", "value": BARRIER_EXAMPLE},
                "preset": {
                    "summary": "A preset with overrides at dotted paths",
                    "value": {"preset": "barrier-four-mass", "overrides": {"impact.speed": 12.0}},
                },
            }
        ),
    ] = None,
    wait: Annotated[bool, Query(description="Wait (bounded) for the result and answer 201 when done")] = False,
    idempotency_key: Annotated[str | None, Header(alias="Idempotency-Key", max_length=200)] = None,
) -> FastJSON:
    """Accept a scenario (or a preset with overrides) and run it in the worker pool."""
    request = requested_scenario(scenario) if scenario is not None else Scenario()
    sim, run = await run_in_threadpool(_accept, session, settings, request, idempotency_key)
    if run is not None:
        runner.submit(svc.KIND, sim.id, run)
    if wait and sim.state not in TERMINAL:
        await runner.wait_async(sim.id, settings.wait_timeout)  # no thread is held while the job runs
        sim = await run_in_threadpool(svc.read_simulation, session=session, sim_id=sim.id)
    return _resource_response(svc.to_resource(sim), 201 if (wait and sim.state in TERMINAL) else 202)


def _accept(session: Session, settings: Settings, scenario: Scenario, key: str | None) -> tuple[Any, Run | None]:
    """The job row, committed before it is dispatched (or the twin of an Idempotency-Key)."""
    sim, run = svc.create_simulation(session=session, settings=settings, scenario=scenario, idempotency_key=key)
    try:
        session.commit()
    except IntegrityError:
        if not key:
            raise
        session.rollback()  # a concurrent request with the same key won: answer with its simulation
        sim, run = svc.create_simulation(session=session, settings=settings, scenario=scenario, idempotency_key=key)
    return sim, run


@router.get("", response_model=SimulationList, responses=PROBLEMS)
def list_simulations(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    page_size: Annotated[int, Query(description="Results per page (0 = default, capped)")] = 0,
    page_token: Annotated[str, Query(description="next_page_token of the previous page")] = "",
    state: Annotated[Literal["queued", "running", "succeeded", "failed"] | None, Query()] = None,
    name: Annotated[str | None, Query(max_length=200)] = None,
    created_after: Annotated[datetime | None, Query(description="Inclusive lower bound on created_at")] = None,
    created_before: Annotated[datetime | None, Query(description="Exclusive upper bound on created_at")] = None,
) -> SimulationList:
    """Newest first; metric bounds as ``<body>.<metric>_lt|le|gt|ge=<value>`` (e.g. chassis.max_displacement_lt=0.3)."""
    if page_size < 0:
        raise InvalidScenario(
            "page_size must be >= 0",
            errors=[
                {
                    "source": "query",
                    "pointer": "/page_size",
                    "field": "page_size",
                    "detail": "must be >= 0",
                    "code": "greater_than_equal",
                }
            ],
        )
    bounds = svc.metric_bounds(dict(request.query_params))
    filters = repr(
        (
            state,
            name,
            created_after and created_after.isoformat(),
            created_before and created_before.isoformat(),
            sorted(bounds),
        )
    )
    size, cursor = page_cursor(settings, page_size, page_token, filters)
    rows = repo.list_simulations(
        session=session,
        state=JobState(state) if state else None,
        name=name,
        created_after=created_after,
        created_before=created_before,
        metric_bounds=bounds,
        cursor=cursor,
        limit=size + 1,
    )
    nxt = next_page_token(rows, size, filters, settings)
    return SimulationList(
        simulations=[SimulationResource.model_validate(svc.to_resource(r)) for r in rows[:size]], next_page_token=nxt
    )


UnitsQuery = Annotated[
    UnitSystem | None,
    Query(
        description="Unit system of the numbers: si (m, s, m/s, m/s^2, N, J; the default) or engineering (mm, ms, "
        "km/h, g, kN, kJ); given, the metrics carry a 'units' map"
    ),
]


@router.get("/{sim_id}", response_model=SimulationResource, responses=PROBLEMS)
def get_simulation(sim_id: SimulationID, session: SessionDep, units: UnitsQuery = None) -> SimulationResource:
    """One simulation with its state and, when succeeded, its metrics."""
    res = svc.to_resource(svc.read_simulation(session=session, sim_id=sim_id))
    if units is not None:
        res["metrics"] = scale_metrics(res["metrics"], units)
    return SimulationResource.model_validate(res)


@router.get(
    "/{sim_id}/timeseries",
    response_model=TimeSeries,
    responses={
        200: {
            "content": {"text/csv": {}},
            "description": "JSON, or CSV (streamed) with a header row time [s],<channel> [unit],...",
        },
        **PROBLEMS,
    },
)
def get_timeseries(
    sim_id: SimulationID,
    session: SessionDep,
    channels: Annotated[str | None, Query(description="Comma-separated channel names")] = None,
    format: Annotated[Literal["json", "csv"] | None, Query(description="Response format")] = None,
    accept: Annotated[str | None, Header()] = None,
    start: Annotated[float | None, Query(description="First time kept [s] (SI whatever the units)")] = None,
    end: Annotated[float | None, Query(description="Last time kept [s] (SI whatever the units)")] = None,
    max_points: Annotated[
        int | None,
        Query(
            ge=4,
            le=10_000_000,
            description="At most about this many samples: min-max decimation, each bucket keeps the samples of "
            "every selected channel's minimum and maximum, so no peak is lost",
        ),
    ] = None,
    units: UnitsQuery = None,
) -> Response:
    """Time histories of a succeeded run, as JSON or CSV, windowed and decimated on request."""
    sim = svc.get_simulation(session=session, sim_id=sim_id)
    wanted = [c.strip() for c in channels.split(",") if c.strip()] if channels else None
    t, data = svc.timeseries(session=session, sim=sim, channels=wanted)
    w = window(t, start, end)
    t, data = t[w], {k: v[w] for k, v in data.items()}
    if max_points is not None:
        keep = minmax_indices(list(data.values()), max_points)
        t, data = t[keep], {k: v[keep] for k, v in data.items()}
    system: UnitSystem = units or "si"
    t, t_unit = scale_array(t, "s", system)
    shown: dict[str, str] = {"time": t_unit}
    for k in data:
        data[k], shown[k] = scale_array(data[k], channel_unit(k), system)
    as_csv = format == "csv" or (format is None and accept is not None and "text/csv" in accept)
    if as_csv:
        header = [label(k, u) for k, u in shown.items()]
        return StreamingResponse(csv_chunks(t, data, header), media_type="text/csv")
    return FastJSON({"time": t, "channels": data, "units": shown})


@router.get("/{sim_id}/severity", response_model=SeverityReport, responses=PROBLEMS)
def get_severity(
    sim_id: SimulationID, session: SessionDep, query: Annotated[SimulationSeverityQuery, Query()]
) -> SeverityReport:
    """Crash-severity metrics of a simulated body, as for a measured pulse (forward axis, t = 0 at the start)."""
    sim = svc.get_simulation(session=session, sim_id=sim_id)
    report = svc.simulation_severity(session=session, sim=sim, query=query)
    return SeverityReport.model_validate(scale_severity(report, query.units))


@router.delete("/{sim_id}", status_code=204, responses=PROBLEMS)
def delete_simulation(sim_id: SimulationID, session: SessionDep) -> Response:
    """Remove a run and its data."""
    repo.delete_simulation(session=session, sim=svc.get_simulation(session=session, sim_id=sim_id))
    return Response(status_code=204)
