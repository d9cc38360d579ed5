# SPDX-License-Identifier: BSD-3-Clause
"""Shared fixtures: a migrated database (SQLite file, or Postgres via CRASHLPM_TEST_DATABASE_URL) and apps."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text
from sqlalchemy.engine import Engine

from service.kit.db import make_engine
from service.kit.migrations import upgrade
from service.kit.settings import Settings
from service.main import create_app

ROOT = Path(__file__).resolve().parent.parent
TABLES = (
    "simulation_metrics",
    "time_histories",
    "simulations",
    "pulse_channels",
    "pulses",
    "calibrations",
    "study_chunks",
    "studies",
)


def pytest_report_header(config: pytest.Config) -> str:
    url = os.environ.get("CRASHLPM_TEST_DATABASE_URL")
    return f"crashlpm test database: {url or 'SQLite (temporary file)'}"


@pytest.fixture(scope="session")
def database_url(tmp_path_factory: pytest.TempPathFactory) -> str:
    url = os.environ.get("CRASHLPM_TEST_DATABASE_URL")
    url = (
        Settings(database_url=url).database_url
        if url
        else "sqlite:///" + str(tmp_path_factory.mktemp("db") / "crashlpm-test.db")
    )
    upgrade(url)
    return url


@pytest.fixture(scope="session")
def is_postgres(database_url: str) -> bool:
    return database_url.startswith("postgresql")


@pytest.fixture(scope="session")
def engine(database_url: str) -> Iterator[Engine]:
    eng = make_engine(database_url)
    yield eng
    eng.dispose()


def wipe(engine: Engine) -> None:
    with engine.begin() as conn:
        for t in TABLES:
            conn.execute(text(f"DELETE FROM {t}"))


@pytest.fixture
def clean_db(engine: Engine) -> Iterator[None]:
    wipe(engine)
    yield
    wipe(engine)


def settings_for(url: str, **overrides: object) -> Settings:
    values: dict[str, object] = {"database_url": url, "environment": "test", "workers": 2, "wait_timeout": 20.0}
    values.update(overrides)
    return Settings(**values)  # type: ignore[arg-type]


@pytest.fixture(scope="session")
def shared_client(database_url: str) -> Iterator[TestClient]:
    """One app with a real process pool for the whole session."""
    with TestClient(create_app(settings_for(database_url))) as client:
        yield client


@pytest.fixture
def client(shared_client: TestClient, clean_db: None) -> TestClient:
    return shared_client


@pytest.fixture
def make_client(database_url: str, clean_db: None) -> Callable[..., object]:
    """Context manager building a dedicated app (own pool and settings)."""

    @contextmanager
    def factory(**overrides: object) -> Iterator[TestClient]:
        executor_factory = overrides.pop("executor_factory", None)
        clock = overrides.pop("clock", None)
        app = create_app(
            settings_for(database_url, **overrides),
            executor_factory=executor_factory,  # type: ignore[arg-type]
            clock=clock,
        )  # type: ignore[arg-type]
        with TestClient(app) as c:
            yield c

    return factory


def poll(check: Callable[[], bool], timeout: float = 20.0) -> bool:
    """True as soon as ``check()`` is, False after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(0.02)
    return False


def wait_done(client: TestClient | httpx.Client, sim_id: str, timeout: float = 30.0) -> dict[str, object]:
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(f"/v1/simulations/{sim_id}").json()
        if body["done"] or time.monotonic() > deadline:
            return body  # type: ignore[no-any-return]
        time.sleep(0.02)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LiveServer:
    """A real uvicorn process on a free loopback port."""

    def __init__(self, database_url: str, **env: str) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "CRASHLPM_DATABASE_URL": database_url, "CRASHLPM_ENVIRONMENT": "test", **env}
        self.proc: subprocess.Popen[bytes] | None = None
        self.group = False

    def start(self, *, own_group: bool = False) -> LiveServer:
        """Start and wait for /readyz; ``own_group`` puts server and workers in a process group of their own."""
        self.group = own_group
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "uvicorn",
                "service.main:app",
                "--host",
                "127.0.0.1",
                "--port",
                str(self.port),
                "--log-level",
                "warning",
            ],
            cwd=ROOT,
            env=self.env,
            start_new_session=own_group,
        )
        deadline = time.monotonic() + 90  # imports and worker start-up take seconds on a busy machine
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/readyz", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.kill()  # not left running behind the failure
        raise RuntimeError("server did not become ready")

    def kill(self) -> None:
        if self.proc is not None:
            if self.group:
                os.killpg(self.proc.pid, signal.SIGKILL)  # the workers too
            else:
                self.proc.kill()
            self.proc.wait(10)
            self.proc = None

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            self.proc = None
