# SPDX-License-Identifier: BSD-3-Clause
"""A fresh checkout used from Python: the app migrates its SQLite database at start, or refuses an outdated one."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest
from fastapi.testclient import TestClient

from service.kit.migrations import SchemaOutdated
from service.kit.settings import Settings
from service.main import create_app

from ..conftest import ROOT

SCRIPT = textwrap.dedent("""
    from fastapi.testclient import TestClient

    from service.main import app

    if __name__ == "__main__":
        with TestClient(app) as client:
            body = client.post("/v1/simulations?wait=true", json={"name": "paper"}).json()
            print(body["state"], round(body["metrics"]["chassis"]["max_displacement"], 5))
""")


def test_default_settings_serve_the_paper_scenario_without_make_run(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("CRASHLPM_")}
    env["PYTHONPATH"] = str(ROOT)
    (tmp_path / "use.py").write_text(SCRIPT)
    out = subprocess.run([sys.executable, "use.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["succeeded", "0.33708"]
    assert (tmp_path / "var" / "crashlpm.db").exists()  # the default database, created and migrated at start


def test_an_outdated_schema_is_refused_when_start_up_may_not_migrate(tmp_path):
    settings = Settings(database_url=f"sqlite:///{tmp_path}/empty.db", environment="test", migrate_at_start=False)
    with pytest.raises(SchemaOutdated, match="alembic upgrade head"), TestClient(create_app(settings)):
        pass


@pytest.mark.parametrize(("url", "migrates"), [("sqlite:///x.db", True), ("postgresql://u@h/d", False)])
def test_start_up_migrates_sqlite_and_not_postgres_by_default(url, migrates):
    assert Settings(database_url=url).migrates_at_start is migrates
    assert Settings(database_url=url, migrate_at_start=not migrates).migrates_at_start is not migrates


def test_the_server_refuses_an_outdated_schema_in_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("CRASHLPM_")}
    env |= {"CRASHLPM_DATABASE_URL": f"sqlite:///{tmp_path}/empty.db", "CRASHLPM_MIGRATE_AT_START": "false"}
    out = subprocess.run(
        [sys.executable, "-m", "uvicorn", "service.main:app", "--port", "0"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode != 0
    assert "refuses to start: the database is at migration none" in out.stderr and "alembic upgrade head" in out.stderr
    assert "Traceback" not in out.stderr, out.stderr
