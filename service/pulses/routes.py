# SPDX-License-Identifier: BSD-3-Clause
"""Pulse routes: upload (JSON, CSV, EV5), list, fetch, delete, severity metrics."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import PlainTextResponse
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from ..kit.csv_export import to_csv
from ..kit.deps import SessionDep, SettingsDep
from ..kit.pagination import next_page_token, page_cursor
from ..kit.problems import PROBLEMS, FastJSON, InvalidScenario, UnsupportedMedia
from ..views.units import UnitSystem, label, scale_array, scale_severity
from . import parsing
from . import repository as repo
from . import service as pl
from .schemas import PulseData, PulseList, PulseMetricsQuery, PulseResource, PulseUpload, SeverityReport
from .severity import pulse_severity

UnitsQuery = Annotated[
    UnitSystem,
    Query(description="si (m/s^2, m/s, m, s; the default) or engineering (g, km/h, mm, ms) for metrics and CSV"),
]

router = APIRouter(prefix="/v1/pulses", tags=["pulses"])
PulseID = Annotated[str, Path(description="Pulse id (UUID)", max_length=64)]
UPLOAD_BODY = {
    "required": True,
    "content": {
        "application/json": {"schema": PulseUpload.model_json_schema(ref_template="#/components/schemas/{model}")},
        "text/csv": {
            "schema": {
                "type": "string",
                "description": "Two columns: time [s], acceleration in ?unit= "
                "(optional header row). Query: name, unit, "
                "impact_speed [m/s], test_mass [kg]",
            }
        },
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "required": ["header", "channels"],
                "properties": {
                    "header": {"type": "string", "format": "binary", "description": "The NHTSA .EV5 header"},
                    "channels": {
                        "type": "array",
                        "items": {"type": "string", "format": "binary"},
                        "description": "Channel files named <test>.<curve number> (e.g. v10146.093)",
                    },
                    "name": {"type": "string", "description": "Label (default: the test title)"},
                },
            }
        },
    },
}


def _validation(exc: ValidationError) -> RequestValidationError:
    return RequestValidationError([{**e, "loc": ("body", *e["loc"])} for e in exc.errors()])


async def _text(upload: Any, where: str) -> str:
    if not isinstance(upload, UploadFile):
        raise parsing.invalid(f"{where} must be a file", f"/{where}", where, "not_a_file")
    raw = await upload.read()
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


@router.post(
    "", status_code=201, response_model=PulseResource, openapi_extra={"requestBody": UPLOAD_BODY}, responses=PROBLEMS
)
async def create_pulse(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    name: Annotated[str, Query(max_length=200, description="CSV: label")] = "pulse",
    unit: Annotated[str | None, Query(max_length=16, description="CSV: 'g' or 'm/s^2'")] = None,
    impact_speed: Annotated[float | None, Query(ge=0, le=100, description="CSV: speed at t = 0 [m/s]")] = None,
    test_mass: Annotated[float | None, Query(gt=0, le=1e6, description="CSV: test mass [kg]")] = None,
) -> FastJSON:
    """Store a measured pulse: JSON, CSV (two columns) or an NHTSA EV5 header with channel files (multipart)."""
    ctype = (request.headers.get("content-type") or "").split(";")[0].strip().lower()
    if ctype == "application/json":
        try:
            upload = PulseUpload.model_validate_json(await request.body())
        except ValidationError as exc:
            raise _validation(exc) from exc
        parsed = await run_in_threadpool(parsing.from_json, upload, settings)
    elif ctype in ("text/csv", "text/plain"):
        missing = [k for k, v in (("unit", unit), ("impact_speed", impact_speed)) if v is None]
        if missing:
            raise InvalidScenario(
                f"a CSV upload needs the query parameter(s) {', '.join(missing)}",
                errors=[
                    {"source": "query", "pointer": f"/{k}", "field": k, "detail": "required for CSV", "code": "missing"}
                    for k in missing
                ],
            )
        assert unit is not None and impact_speed is not None
        text = (await request.body()).decode("utf-8", errors="replace")
        parsed = await run_in_threadpool(
            parsing.from_csv,
            text,
            name=name,
            unit=unit,
            impact_speed=impact_speed,
            test_mass=test_mass,
            settings=settings,
        )
    elif ctype == "multipart/form-data":
        async with request.form(max_files=settings.max_pulse_channels + 1) as form:
            if "header" not in form:
                raise parsing.invalid(
                    "the EV5 header file (form field 'header') is missing", "/header", "header", "no_header"
                )
            header = await _text(form["header"], "header")
            files = [
                (getattr(f, "filename", None) or "", await _text(f, f"channels/{i}"))
                for i, f in enumerate(form.getlist("channels"))
            ]
            label = form.get("name")
        parsed = await run_in_threadpool(
            parsing.from_ev5, header, files, name=label if isinstance(label, str) else None, settings=settings
        )
    else:
        raise UnsupportedMedia(f"send application/json, text/csv or multipart/form-data, not {ctype or 'nothing'}")
    pulse = await run_in_threadpool(pl.store, session=session, parsed=parsed)
    model = PulseResource.model_validate(pl.to_resource(pulse))
    return FastJSON(model.model_dump(mode="json"), status_code=201, headers={"Location": f"/v1/pulses/{pulse.id}"})


@router.get("", response_model=PulseList, responses=PROBLEMS)
def list_pulses(
    session: SessionDep,
    settings: SettingsDep,
    page_size: Annotated[int, Query(ge=0, description="Results per page (0 = default, capped)")] = 0,
    page_token: Annotated[str, Query(description="next_page_token of the previous page")] = "",
    name: Annotated[str | None, Query(max_length=200)] = None,
) -> PulseList:
    """Newest first."""
    filters = repr(("pulses", name))
    size, cursor = page_cursor(settings, page_size, page_token, filters)
    rows = repo.list_pulses(session=session, name=name, cursor=cursor, limit=size + 1)
    nxt = next_page_token(rows, size, filters, settings)
    return PulseList(pulses=[PulseResource.model_validate(pl.to_resource(r)) for r in rows[:size]], next_page_token=nxt)


@router.get("/{pulse_id}", response_model=PulseResource, responses=PROBLEMS)
def get_pulse(pulse_id: PulseID, session: SessionDep) -> PulseResource:
    """One pulse and its channel list."""
    return PulseResource.model_validate(pl.to_resource(pl.get(session=session, pulse_id=pulse_id)))


@router.get(
    "/{pulse_id}/data",
    response_model=PulseData,
    responses={
        200: {"content": {"text/csv": {}}, "description": "JSON, or CSV of one channel (time, acceleration)"},
        **PROBLEMS,
    },
)
def get_pulse_data(
    pulse_id: PulseID,
    session: SessionDep,
    channels: Annotated[str | None, Query(description="Comma-separated channel names (default all)")] = None,
    format: Annotated[Literal["json", "csv"], Query(description="CSV needs exactly one channel")] = "json",
    units: UnitsQuery = "si",
) -> Response:
    """Stored samples (acceleration in m/s^2)."""
    p = pl.get(session=session, pulse_id=pulse_id)
    chans = pl.select_channels(p, [c.strip() for c in channels.split(",") if c.strip()] if channels else None)
    series = {c.name: pl.samples(c) for c in chans}
    if format == "csv":
        if len(series) != 1:
            raise parsing.invalid(
                "CSV holds one channel: name it with ?channels=", "/channels", "channels", "one_channel", "query"
            )
        ((name, (t, a)),) = series.items()
        t, tu = scale_array(t, "s", units)
        a, au = scale_array(a, "m/s^2", units)
        header = [label("time", tu), label(name, au)]
        return PlainTextResponse(to_csv(t, {name: a}, header), media_type="text/csv")
    return FastJSON(
        {"time": {k: t for k, (t, _) in series.items()}, "acceleration": {k: a for k, (_, a) in series.items()}}
    )


@router.delete("/{pulse_id}", status_code=204, responses=PROBLEMS)
def delete_pulse(pulse_id: PulseID, session: SessionDep) -> Response:
    """Remove a pulse and its channels."""
    repo.delete_pulse(session=session, pulse=pl.get(session=session, pulse_id=pulse_id))
    return Response(status_code=204)


@router.get("/{pulse_id}/metrics", response_model=SeverityReport, responses=PROBLEMS)
def pulse_metrics(
    pulse_id: PulseID, session: SessionDep, query: Annotated[PulseMetricsQuery, Query()]
) -> SeverityReport:
    """Crash-severity metrics of a stored pulse; each metric records its filter class and named times."""
    p = pl.get(session=session, pulse_id=pulse_id)
    wanted = [c.strip() for c in query.channels.split(",") if c.strip()] if query.channels else None
    report = pulse_severity(p, channels=wanted, mean=query.mean, options=query, bias=query.bias)
    return SeverityReport.model_validate(scale_severity(report, query.units))
