# SPDX-License-Identifier: BSD-3-Clause
"""Migrations: empty -> head, head -> base, no drift between models and migrations (SQLite and Postgres)."""

from __future__ import annotations

import os

import pytest
from alembic import command
from alembic.util.exc import CommandError
from sqlalchemy import inspect

from service.kit.db import make_engine
from service.kit.migrations import alembic_config, head_revision


@pytest.fixture
def url(tmp_path):
    pg = os.environ.get("CRASHLPM_TEST_DATABASE_URL")
    if pg:
        from service.kit.settings import Settings

        return Settings(database_url=pg).database_url
    return f"sqlite:///{tmp_path}/migrations.db"


def tables(url):
    eng = make_engine(url)
    try:
        return set(inspect(eng).get_table_names())
    finally:
        eng.dispose()


def test_upgrade_downgrade_roundtrip_and_no_drift(url):
    cfg = alembic_config(url)
    command.upgrade(cfg, "head")
    assert {
        "simulations",
        "simulation_metrics",
        "time_histories",
        "pulses",
        "pulse_channels",
        "calibrations",
        "studies",
        "study_chunks",
        "alembic_version",
    } <= tables(url)
    command.check(cfg)  # raises if the models and the migrations disagree
    command.downgrade(cfg, "base")
    assert tables(url) - {"alembic_version"} == set()
    command.upgrade(cfg, "head")
    command.check(cfg)
    assert head_revision() == "0004"


def test_check_detects_drift(url, monkeypatch):
    from sqlalchemy import Column, Integer, Table

    from service.models import Base

    cfg = alembic_config(url)
    command.upgrade(cfg, "head")
    extra = Table("not_migrated", Base.metadata, Column("id", Integer, primary_key=True))
    try:
        with pytest.raises(CommandError):
            command.check(cfg)
    finally:
        Base.metadata.remove(extra)


def test_revision_files_are_dated():
    names = os.listdir(os.path.join(os.path.dirname(__file__), "..", "..", "migrations", "versions"))
    revs = [n for n in names if n.endswith(".py")]
    assert revs and all(n[:4].isdigit() and n[4] == "_" for n in revs)
