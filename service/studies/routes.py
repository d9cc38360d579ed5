# SPDX-License-Identifier: BSD-3-Clause
"""Study routes: start a study (long-running operation), poll, page its rows, download CSV, cancel, delete."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path, Query, Request, Response
from fastapi.responses import StreamingResponse

from ..kit.deps import RunnerDep, SessionDep, SettingsDep
from ..kit.http import operation_response
from ..kit.pagination import next_page_token, page_cursor
from ..kit.problems import PROBLEMS, FastJSON
from ..simulations import service as simulations
from ..simulations.schemas import SimulationResource
from . import repository as repo
from . import service as stu
from .driver import KIND
from .schemas import StudyList, StudyRequest, StudyResource, StudyRows
from .table import csv_stream, decode_offset, encode_offset, row_page

router = APIRouter(prefix="/v1/studies", tags=["studies"])
StudyID = Annotated[str, Path(description="Study id (UUID)", max_length=64)]


def _response(res: dict[str, object], status: int) -> FastJSON:
    model = StudyResource.model_validate(res)
    return operation_response(model, f"/v1/studies/{model.id}", status)


@router.post(
    "",
    status_code=202,
    response_model=StudyResource,
    responses={
        201: {"model": StudyResource, "description": "Finished within the wait (with ?wait=true)"},
        202: {"model": StudyResource, "description": "Accepted; poll the Location"},
        **PROBLEMS,
    },
)
def create_study(
    session: SessionDep,
    settings: SettingsDep,
    runner: RunnerDep,
    request: Annotated[StudyRequest, Body()],
    wait: Annotated[bool, Query(description="Wait (bounded) for the result and answer 201 when done")] = False,
) -> FastJSON:
    """Accept a study; its rows are evaluated in the worker pool chunk by chunk and stored as they finish."""
    row = stu.create(session=session, settings=settings, req=request)
    session.commit()  # the job row is durable before it is dispatched
    runner.submit(KIND, row.id)
    if wait:
        runner.wait(row.id, settings.wait_timeout)
        session.expire_all()
        row = stu.get(session=session, study_id=row.id)
    done = stu.is_done(row)
    return _response(stu.to_resource(row), 201 if (wait and done) else 202)


@router.get("", response_model=StudyList, responses=PROBLEMS)
def list_studies(
    session: SessionDep,
    settings: SettingsDep,
    page_size: Annotated[int, Query(ge=0, description="Results per page (0 = default, capped)")] = 0,
    page_token: Annotated[str, Query(description="next_page_token of the previous page")] = "",
) -> StudyList:
    """Newest first."""
    filters = repr(("studies",))
    size, cursor = page_cursor(settings, page_size, page_token, filters)
    rows = repo.list_studies(session=session, cursor=cursor, limit=size + 1)
    nxt = next_page_token(rows, size, filters, settings)
    return StudyList(
        studies=[StudyResource.model_validate(stu.to_resource(r)) for r in rows[:size]], next_page_token=nxt
    )


@router.get("/{study_id}", response_model=StudyResource, responses=PROBLEMS)
def get_study(study_id: StudyID, session: SessionDep) -> FastJSON:
    """State, progress (done, total, eta) and, once finished, the summary and result."""
    return _response(stu.to_resource(stu.get(session=session, study_id=study_id)), 200)


@router.post("/{study_id}:cancel", response_model=StudyResource, responses=PROBLEMS)
def cancel_study(study_id: StudyID, session: SessionDep, runner: RunnerDep) -> FastJSON:
    """Stop a queued or running study; the rows it finished are kept and summarised."""
    row = stu.cancel(session=session, study_id=study_id)
    session.commit()
    runner.cancel(KIND, row.id)  # a running study stops at its next chunk; a queued one is wound up
    return _response(stu.to_resource(row), 200)


@router.get("/{study_id}/rows", response_model=StudyRows, responses=PROBLEMS)
def study_rows(
    study_id: StudyID,
    session: SessionDep,
    settings: SettingsDep,
    page_size: Annotated[int, Query(ge=0, le=10_000, description="Rows per page (0 = 100)")] = 0,
    page_token: Annotated[str, Query(description="next_page_token of the previous page")] = "",
) -> StudyRows:
    """The stored rows in design order: parameter values and metrics (null where the solve failed)."""
    row = stu.get(session=session, study_id=study_id)
    offset = decode_offset(page_token, study_id, settings.page_token_secret) if page_token else 0
    rows, nxt = row_page(session=session, row=row, offset=offset, size=page_size or 100)
    token = encode_offset(nxt, study_id, settings.page_token_secret) if nxt is not None else ""
    return StudyRows.model_validate({"rows": rows, "next_page_token": token})


@router.post(
    "/{study_id}/rows/{index}:simulate", status_code=202, response_model=SimulationResource, responses=PROBLEMS
)
def simulate_row(
    study_id: StudyID,
    index: Annotated[int, Path(ge=0, description="Row number")],
    session: SessionDep,
    settings: SettingsDep,
    runner: RunnerDep,
) -> FastJSON:
    """Run one row of a study as an ordinary simulation (histories and all); poll its Location."""
    row = stu.get(session=session, study_id=study_id)
    scenario = stu.row_scenario(session=session, row=row, index=index)
    sim, run = simulations.create_simulation(
        session=session, settings=settings, scenario=scenario, idempotency_key=None
    )
    session.commit()  # the job row is durable before it is dispatched
    if run is not None:
        runner.submit(simulations.KIND, sim.id, run)
    model = SimulationResource.model_validate(simulations.to_resource(sim))
    return operation_response(model, f"/v1/simulations/{sim.id}", 202)


@router.get(
    "/{study_id}/rows.csv",
    response_class=StreamingResponse,
    responses={
        200: {
            "content": {"text/csv": {}},
            "description": "index, ok, parameters, metrics; headers with units ('impact.peak_force [N]')",
        },
        **PROBLEMS,
    },
)
def study_csv(study_id: StudyID, session: SessionDep, request: Request) -> StreamingResponse:
    """The whole row table as CSV, streamed chunk by chunk."""
    row = stu.get(session=session, study_id=study_id)
    body = csv_stream(request.app.state.sessions, row.id, stu.column_units(row))
    return StreamingResponse(
        body, media_type="text/csv", headers={"Content-Disposition": f'attachment; filename="study-{row.id}.csv"'}
    )


@router.delete("/{study_id}", status_code=204, responses=PROBLEMS)
def delete_study(study_id: StudyID, session: SessionDep) -> Response:
    """Remove a study and its rows (a running study stops at its next chunk)."""
    row = stu.get(session=session, study_id=study_id)
    repo.delete_study(session=session, study=row)
    return Response(status_code=204)
