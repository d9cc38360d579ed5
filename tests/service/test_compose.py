# SPDX-License-Identifier: BSD-3-Clause
"""docker-compose.yml (no Docker engine here): services, images, ports, environment and dependencies."""

from __future__ import annotations

import re

import yaml

from service.kit.settings import Settings

from ..conftest import ROOT


def load():
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def test_compose_services_and_dependencies():
    spec = load()
    svc = spec["services"]
    assert set(svc) >= {"db", "migrate", "api"}
    db = svc["db"]
    assert db["image"].startswith("postgres:")
    assert "pg_isready" in " ".join(db["healthcheck"]["test"])
    assert db["environment"]["POSTGRES_DB"] and db["environment"]["POSTGRES_USER"]
    migrate, api = svc["migrate"], svc["api"]
    assert (
        "alembic upgrade head" in " ".join(migrate["command"])
        if isinstance(migrate["command"], list)
        else "alembic upgrade head" in migrate["command"]
    )
    assert migrate["depends_on"]["db"]["condition"] == "service_healthy"
    assert api["depends_on"]["db"]["condition"] == "service_healthy"
    assert api["depends_on"]["migrate"]["condition"] == "service_completed_successfully"
    assert "8000:8000" in [str(p) for p in api["ports"]]
    assert "healthcheck" in api and "/readyz" in " ".join(api["healthcheck"]["test"])
    for s in (migrate, api):
        assert s["build"] == "." or s["build"]["context"] == "."
        url = s["environment"]["CRASHLPM_DATABASE_URL"]
        assert re.match(r"postgresql(\+psycopg)?://[^@]+@db:5432/\w+", url), url
        # the URL is one the service accepts
        assert Settings(database_url=url).database_url.startswith("postgresql+psycopg://")
    assert "volumes" in spec and any("pgdata" in v for v in db["volumes"])


def test_compose_settings_are_documented():
    spec = load()
    readme = (ROOT / "README.md").read_text()
    names = set()
    for s in spec["services"].values():
        names |= {k for k in s.get("environment", {}) if k.startswith("CRASHLPM_")}
    assert names and all(n in readme for n in names)
    for field in Settings.model_fields:
        assert f"CRASHLPM_{field.upper()}" in readme, field


def test_dockerfile_serves_the_app():
    text = (ROOT / "Dockerfile").read_text()
    assert "service.main:app" in text and "0.0.0.0" in text and "8000" in text


def test_compose_dask_profile_runs_scheduler_and_workers_from_the_app_image():
    svc = load()["services"]
    sched, worker, api = svc["dask-scheduler"], svc["dask-worker"], svc["api"]
    assert sched["profiles"] == ["dask"] == worker["profiles"]
    assert "profiles" not in api and "profiles" not in svc["db"]  # the default profile stays Postgres-only
    for s in (sched, worker):
        assert s["build"] == "."  # same code and versions as the api, so tasks unpickle on the workers
    assert sched["command"][:2] == ["dask", "scheduler"] and "8786:8786" in sched["ports"]
    address = worker["command"][2]
    assert worker["command"][:2] == ["dask", "worker"] and address == "tcp://dask-scheduler:8786"
    assert worker["environment"]["CRASHLPM_DATABASE_URL"] == api["environment"]["CRASHLPM_DATABASE_URL"]
    # the api picks the cluster from its environment; empty means the local pool
    assert api["environment"]["CRASHLPM_DASK_SCHEDULER"] == "${CRASHLPM_DASK_SCHEDULER:-}"
    assert Settings(dask_scheduler="").dask_scheduler is None
    assert Settings(dask_scheduler=address).dask_scheduler == address
