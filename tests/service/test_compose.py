"""docker-compose.yml (no Docker engine here): services, images, ports, environment and dependencies."""

from __future__ import annotations

import re

import yaml

from service.config import Settings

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
    assert "alembic upgrade head" in " ".join(migrate["command"]) if isinstance(migrate["command"], list) else \
        "alembic upgrade head" in migrate["command"]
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
