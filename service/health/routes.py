# SPDX-License-Identifier: BSD-3-Clause
"""Health routes: the process is up; the database, its schema and the worker pool are ready."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from sqlalchemy import text

from ..kit.migrations import current_revision, head_revision
from ..kit.problems import PROBLEMS, Unavailable

router = APIRouter(tags=["health"])


@router.get("/healthz")
def healthz() -> dict[str, str]:
    """The process is up."""
    return {"status": "ok"}


@router.get("/readyz", responses=PROBLEMS)
def readyz(request: Request) -> dict[str, Any]:
    """Database reachable, migrations at head, worker pool alive."""
    state = request.app.state
    try:
        with state.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        current = current_revision(state.engine)
    except Exception as exc:
        raise Unavailable(f"database unreachable: {type(exc).__name__}") from exc
    head = head_revision()
    if current != head:
        raise Unavailable(f"database at migration {current}, code expects {head}")
    if not state.runner.alive():
        raise Unavailable("worker pool is not alive")
    return {"status": "ready", "migration": current, "workers": state.settings.workers}
