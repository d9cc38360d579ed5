"""Alembic helpers (the app never calls create_all)."""

from __future__ import annotations

import os
from functools import lru_cache

from alembic.config import Config
from alembic.script import ScriptDirectory

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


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


def upgrade(url: str, revision: str = "head") -> None:
    """Migrate a database to ``revision``."""
    from alembic import command

    command.upgrade(alembic_config(url), revision)
