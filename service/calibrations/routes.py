# SPDX-License-Identifier: BSD-3-Clause
"""Calibration routes: start a fit (long-running operation), poll it, list, delete."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path, Query, Response

from ..kit.deps import RunnerDep, SessionDep, SettingsDep
from ..kit.http import operation_response
from ..kit.pagination import next_page_token, page_cursor
from ..kit.problems import PROBLEMS, FastJSON
from . import repository as repo
from . import service as cal
from .schemas import CalibrationList, CalibrationRequest, CalibrationResource

router = APIRouter(prefix="/v1/calibrations", tags=["calibrations"])
CalibrationID = Annotated[str, Path(description="Calibration id (UUID)", max_length=64)]


@router.post("", status_code=202, response_model=CalibrationResource, responses=PROBLEMS)
def create_calibration(
    session: SessionDep,
    settings: SettingsDep,
    runner: RunnerDep,
    request: Annotated[CalibrationRequest, Body()],
    wait: Annotated[bool, Query(description="Wait (bounded) for the result and answer 201 when done")] = False,
) -> FastJSON:
    """Accept a calibration and run it in the worker pool; poll the Location for progress and the result."""
    row = cal.create(session=session, settings=settings, req=request)
    session.commit()  # the job row is durable before it is dispatched
    runner.submit(cal.KIND, row.id)
    if wait:
        runner.wait(row.id, settings.wait_timeout)
        session.expire_all()
        row = cal.get(session=session, cal_id=row.id)
    model = CalibrationResource.model_validate(cal.to_resource(row))
    return operation_response(model, f"/v1/calibrations/{row.id}", 201 if (wait and model.done) else 202)


@router.get("", response_model=CalibrationList, responses=PROBLEMS)
def list_calibrations(
    session: SessionDep,
    settings: SettingsDep,
    page_size: Annotated[int, Query(ge=0, description="Results per page (0 = default, capped)")] = 0,
    page_token: Annotated[str, Query(description="next_page_token of the previous page")] = "",
) -> CalibrationList:
    """Newest first."""
    filters = repr(("calibrations",))
    size, cursor = page_cursor(settings, page_size, page_token, filters)
    rows = repo.list_calibrations(session=session, cursor=cursor, limit=size + 1)
    nxt = next_page_token(rows, size, filters, settings)
    return CalibrationList(
        calibrations=[CalibrationResource.model_validate(cal.to_resource(r)) for r in rows[:size]], next_page_token=nxt
    )


@router.get("/{cal_id}", response_model=CalibrationResource, responses=PROBLEMS)
def get_calibration(cal_id: CalibrationID, session: SessionDep) -> CalibrationResource:
    """State, progress and, once succeeded, the fitted parameters."""
    return CalibrationResource.model_validate(cal.to_resource(cal.get(session=session, cal_id=cal_id)))


@router.delete("/{cal_id}", status_code=204, responses=PROBLEMS)
def delete_calibration(cal_id: CalibrationID, session: SessionDep) -> Response:
    """Remove a calibration (a running fit finishes but its result is not stored)."""
    row = cal.get(session=session, cal_id=cal_id)
    repo.delete_calibration(session=session, cal=row)
    return Response(status_code=204)
