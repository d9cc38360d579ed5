# SPDX-License-Identifier: BSD-3-Clause
"""Request-scoped dependencies: the unit of work (the only place that commits), settings, the job runner.

They are ``async`` so that resolving them costs no thread hop; the one that does I/O (committing the unit of
work) hands that to the thread pool, and only when there is something to commit.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from .runner import JobRunner
from .settings import Settings


async def get_session(request: Request) -> AsyncIterator[Session]:
    """The request's unit of work: commit on success, roll back on error."""
    session: Session = request.app.state.sessions()
    try:
        yield session
        if session.in_transaction():
            await run_in_threadpool(session.commit)
    except BaseException:
        await run_in_threadpool(session.rollback)
        raise
    finally:
        await run_in_threadpool(session.close)


async def get_settings_dep(request: Request) -> Settings:
    """The app's settings."""
    return request.app.state.settings  # type: ignore[no-any-return]


async def get_runner(request: Request) -> JobRunner:
    """The app's job runner."""
    return request.app.state.runner  # type: ignore[no-any-return]


# scope="function": the unit of work commits before the response is sent, so a client that reads right after a
# 201 sees what it created (FastAPI's default scope commits after the response, a race with the next request)
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
