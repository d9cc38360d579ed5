# SPDX-License-Identifier: BSD-3-Clause
"""Plot routes: simulation views, pulses, calibrations, studies and runs compared, as PNG or SVG."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Response

from ..kit.deps import SessionDep
from ..kit.problems import PROBLEMS, InvalidScenario
from . import service as svc
from .plots import MEDIA, Format
from .units import UnitSystem

router = APIRouter(tags=["plots"])
ID = Annotated[str, Path(description="Resource id (UUID)", max_length=64)]
FormatQ = Annotated[Format, Query(description="png (default) or svg (text kept as text)")]
UnitsQ = Annotated[
    UnitSystem, Query(description="Axis units: si (m, s, m/s, m/s^2, N, J) or engineering (mm, ms, km/h, g, kN, kJ)")
]
IMAGE = {200: {"content": {"image/png": {}, "image/svg+xml": {}}, "description": "The figure"}, **PROBLEMS}
Cfc = Literal["60", "180", "600", "1000", "none"]


def _image(data: bytes, fmt: Format) -> Response:
    # a figure of a stored, finished result does not change; let the browser keep it a minute
    return Response(data, media_type=MEDIA[fmt], headers={"Cache-Control": "private, max-age=60"})


@router.get("/v1/simulations/{sim_id}/plot", response_class=Response, responses=IMAGE)
def simulation_plot(
    sim_id: ID,
    session: SessionDep,
    view: Annotated[
        svc.View,
        Query(
            description="kinematics: displacement [m], velocity [m/s], acceleration [m/s^2] of bodies against time "
            "[s]; elements: force [N] against deformation [m] and state bands; energy: stacked energy terms [J] "
            "and the balance residual [J]; channels: the named channels against time"
        ),
    ] = "kinematics",
    body: Annotated[str | None, Query(description="Comma-separated bodies (kinematics; default all)")] = None,
    channels: Annotated[
        str | None, Query(description="Comma-separated elements (elements view) or channels (channels view)")
    ] = None,
    start: Annotated[float | None, Query(description="First time shown [s]")] = None,
    end: Annotated[float | None, Query(description="Last time shown [s]")] = None,
    units: UnitsQ = "si",
    format: FormatQ = "png",
) -> Response:
    """A figure of a succeeded run (matplotlib, Agg); ``view=kinematics&body=chassis`` is the paper's Figs 7-9."""
    data = svc.simulation_plot(
        session=session,
        sim_id=sim_id,
        view=view,
        body=svc.split(body),
        channels=svc.split(channels),
        system=units,
        fmt=format,
        span=(start, end),
    )
    return _image(data, format)


@router.get("/v1/compare/plot", response_class=Response, responses=IMAGE)
def compare_plot(
    session: SessionDep,
    simulations: Annotated[str, Query(description="Comma-separated simulation ids (1 to 10)", max_length=1000)],
    channels: Annotated[
        str | None, Query(description="Comma-separated channels shared by the runs (default chassis.displacement)")
    ] = None,
    pulse: Annotated[str | None, Query(description="A stored pulse; its acceleration joins the panels")] = None,
    pulse_channel: Annotated[str | None, Query(description="The pulse's channel (default its first)")] = None,
    units: UnitsQ = "si",
    format: FormatQ = "png",
) -> Response:
    """Runs overlaid on shared axes (and a measured pulse's acceleration [m/s^2], sign turned to the model's)."""
    ids = svc.split(simulations) or []
    if not 1 <= len(ids) <= 10:
        raise InvalidScenario(
            "give 1 to 10 simulation ids",
            errors=[
                {
                    "source": "query",
                    "pointer": "/simulations",
                    "field": "simulations",
                    "detail": "1 to 10 comma-separated ids",
                    "code": "count",
                }
            ],
        )
    data = svc.compare_plot(
        session=session,
        sim_ids=ids,
        channels=svc.split(channels),
        pulse=(pulse, pulse_channel) if pulse else None,
        system=units,
        fmt=format,
    )
    return _image(data, format)


@router.get("/v1/pulses/{pulse_id}/plot", response_class=Response, responses=IMAGE)
def pulse_plot(
    pulse_id: ID,
    session: SessionDep,
    channels: Annotated[str | None, Query(description="Comma-separated channels (default all)")] = None,
    cfc: Annotated[Cfc, Query(description="Filter class of the filtered curves and of the peak")] = "60",
    units: UnitsQ = "si",
    format: FormatQ = "png",
) -> Response:
    """Raw and filtered forward acceleration [m/s^2] against time [s]; peak, 3 ms clip, HIC15 window, OLC marked."""
    data = svc.pulse_plot(
        session=session, pulse_id=pulse_id, channels=svc.split(channels), cfc=cfc, system=units, fmt=format
    )
    return _image(data, format)


@router.get("/v1/calibrations/{cal_id}/plot", response_class=Response, responses=IMAGE)
def calibration_plot(cal_id: ID, session: SessionDep, units: UnitsQ = "si", format: FormatQ = "png") -> Response:
    """Measured crush [m] or acceleration [m/s^2] against the fitted model's, the fitted window shaded."""
    return _image(svc.calibration_plot(session=session, cal_id=cal_id, system=units, fmt=format), format)


@router.get("/v1/studies/{study_id}/plot", response_class=Response, responses=IMAGE)
def study_plot(
    study_id: ID,
    session: SessionDep,
    kind: Annotated[
        svc.StudyKind,
        Query(
            description="scatter (y against x), histogram (of y), tornado and sobol (sensitivity studies), "
            "convergence (optimisations)"
        ),
    ] = "scatter",
    x: Annotated[str | None, Query(description="Parameter path or metric on the x axis (default the first)")] = None,
    y: Annotated[str | None, Query(description="Metric shown (default the first)")] = None,
    units: UnitsQ = "si",
    format: FormatQ = "png",
) -> Response:
    """A chart of a study's stored rows or analysis, axes in the chosen units."""
    return _image(
        svc.study_plot(session=session, study_id=study_id, kind=kind, x=x, y=y, system=units, fmt=format), format
    )
