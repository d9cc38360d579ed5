# SPDX-License-Identifier: BSD-3-Clause
"""Request-scoped dependencies: the unit of work (the only place that commits), settings, the job runner."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from .db import session_scope
from .runner import JobRunner
from .settings import Settings


def get_session(request: Request) -> Iterator[Session]:
    """The request's unit of work: commit on success, roll back on error."""
    with session_scope(request.app.state.sessions) as session:
        yield session


def get_settings_dep(request: Request) -> Settings:
    """The app's settings."""
    return request.app.state.settings  # type: ignore[no-any-return]


def get_runner(request: Request) -> JobRunner:
    """The app's job runner."""
    return request.app.state.runner  # type: ignore[no-any-return]


SessionDep = Annotated[Session, Depends(get_session)]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
