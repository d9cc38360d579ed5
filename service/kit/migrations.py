# SPDX-License-Identifier: BSD-3-Clause
"""Alembic helpers and the schema check at start-up (the app never calls ``create_all``)."""

from __future__ import annotations

import logging
import os
from functools import lru_cache

from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy.engine import Engine

from .settings import Settings

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
log = logging.getLogger(__name__)


class SchemaOutdated(RuntimeError):
    """The database is not at the code's migration head and start-up may not upgrade it."""


def alembic_config(url: str | None = None) -> Config:
    """The project's Alembic configuration, optionally for another database URL."""
    cfg = Config(os.path.join(ROOT, "alembic.ini"))
    cfg.set_main_option("script_location", os.path.join(ROOT, "migrations"))
    if url:
        cfg.set_main_option("sqlalchemy.url", url)
    return cfg


@lru_cache
def head_revision() -> str | None:
    """The newest migration in the code."""
    return ScriptDirectory.from_config(alembic_config()).get_current_head()


def current_revision(engine: Engine) -> str | None:
    """The migration the database is at (None for an empty database)."""
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade(url: str, revision: str = "head") -> None:
    """Migrate a database to ``revision``."""
    from alembic import command

    command.upgrade(alembic_config(url), revision)


def prepare_schema(settings: Settings, engine: Engine) -> None:
    """Bring the schema to head at start-up where allowed; otherwise refuse to run on an outdated one."""
    current, head = current_revision(engine), head_revision()
    if current == head:
        return
    if settings.migrates_at_start:
        log.info("migrating the database from %s to %s", current, head)
        upgrade(settings.database_url)
        return
    raise SchemaOutdated(
        f"the database is at migration {current or 'none'} but the code needs {head}: run `alembic upgrade head` "
        "(or set CRASHLPM_MIGRATE_AT_START=true)"
    )
