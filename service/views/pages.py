# SPDX-License-Identifier: BSD-3-Clause
"""Server-rendered report pages (Jinja2): the landing page, recent runs, and one page per resource."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from fastapi.responses import HTMLResponse

from ..kit.deps import SessionDep
from ..kit.jobs import JobState
from ..presets.catalog import PRESETS
from ..simulations import repository as sim_repo
from .templating import render

router = APIRouter(include_in_schema=False)


@router.get("/")
def landing(session: SessionDep) -> HTMLResponse:
    """What the service is, links to the docs and presets, the newest runs."""
    runs = sim_repo.list_simulations(session=session, limit=10)
    return render("index.html", presets=list(PRESETS.values()), runs=runs)


@router.get("/simulations")
def run_list(
    session: SessionDep,
    state: Annotated[Literal["queued", "running", "succeeded", "failed"] | None, Query()] = None,
    name: Annotated[str | None, Query(max_length=200)] = None,
) -> HTMLResponse:
    """Recent runs, filtered by state and name (a plain form: it works without JavaScript)."""
    runs = sim_repo.list_simulations(
        session=session, state=JobState(state) if state else None, name=name or None, limit=100
    )
    return render("runs.html", runs=runs, state=state or "", name=name or "")
