# SPDX-License-Identifier: BSD-3-Clause
"""A Python client of the HTTP API (httpx, sync and async), typed with the service's own pydantic schemas.

>>> with Client("http://127.0.0.1:8000") as c:  # doctest: +SKIP
...     sim = c.simulate(preset="paper-2026", overrides={"impact.peak_force": 50e3})
...     t, ch = c.timeseries(sim.id, channels=["chassis.displacement"])
...     c.plot(sim.id, "out.png", body="chassis")
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from .simulations.schemas import Scenario, SimulationResource
from .studies.schemas import StudyResource

Progress = Callable[[dict[str, Any]], None]
POLL = 0.1  # s between polls of an unfinished job


class ApiError(Exception):
    """A problem document the server answered with (RFC 9457); ``problem`` holds it whole."""

    def __init__(self, problem: dict[str, Any]) -> None:
        self.problem = problem
        self.status = int(problem.get("status", 0))
        first = (problem.get("errors") or [{}])[0]
        where = f" at {first['pointer']}" if first.get("pointer") else ""
        super().__init__(f"{self.status} {problem.get('title', 'error')}: {problem.get('detail', '')}{where}")


def _checked(resp: httpx.Response) -> httpx.Response:
    if resp.status_code >= 400:
        try:
            problem = resp.json()
        except ValueError:
            problem = {"status": resp.status_code, "title": resp.reason_phrase, "detail": resp.text[:500]}
        raise ApiError(problem)
    return resp


def simulation_body(
    scenario: Scenario | dict[str, Any] | None,
    preset: str | None,
    overrides: dict[str, float] | None,
    name: str | None,
) -> dict[str, Any]:
    """The body of POST /v1/simulations: a scenario, or a preset with overrides."""
    if preset is not None:
        body: dict[str, Any] = {"preset": preset}
        if overrides:
            body["overrides"] = overrides
    elif isinstance(scenario, Scenario):
        body = scenario.model_dump(mode="json")
    else:
        body = dict(scenario or {})
    if name is not None:
        body["name"] = name
    return body


def _series(body: dict[str, Any], pandas: bool) -> Any:
    """(time, {channel: array}) as numpy arrays, or one pandas DataFrame indexed by time."""
    t = np.asarray(body["time"], dtype=float)
    channels = {k: np.asarray(v, dtype=float) for k, v in body["channels"].items()}
    if pandas:
        import pandas as pd

        return pd.DataFrame(channels, index=pd.Index(t, name="time"))
    return t, channels


def _ts_params(channels: list[str] | None, units: str | None, max_points: int | None) -> dict[str, Any]:
    params: dict[str, Any] = {}
    if channels:
        params["channels"] = ",".join(channels)
    if units:
        params["units"] = units
    if max_points:
        params["max_points"] = max_points
    return params


class Client:
    """A synchronous client; ``transport`` lets tests pass an ASGI or mock transport."""

    def __init__(
        self,
        base_url: str,
        *,
        timeout: float = 60.0,
        transport: httpx.BaseTransport | None = None,
        http: httpx.Client | None = None,
    ) -> None:
        self.http = http or httpx.Client(base_url=base_url.rstrip("/"), timeout=timeout, transport=transport)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection pool."""
        self.http.close()

    def submit(
        self,
        scenario: Scenario | dict[str, Any] | None = None,
        *,
        preset: str | None = None,
        overrides: dict[str, float] | None = None,
        name: str | None = None,
    ) -> SimulationResource:
        """Start a simulation; returns at once (state queued, running or, reused, succeeded)."""
        body = simulation_body(scenario, preset, overrides, name)
        return SimulationResource.model_validate(_checked(self.http.post("/v1/simulations", json=body)).json())

    def simulation(self, sim_id: str, *, units: str | None = None) -> SimulationResource:
        """One simulation (metrics in ``units``: si or engineering)."""
        params = {"units": units} if units else {}
        return SimulationResource.model_validate(
            _checked(self.http.get(f"/v1/simulations/{sim_id}", params=params)).json()
        )

    def wait(self, sim_id: str, *, timeout: float = 120.0, progress: Progress | None = None) -> SimulationResource:
        """Poll until the simulation is done (``progress`` is called with each state seen)."""
        deadline = time.monotonic() + timeout
        while True:
            sim = self.simulation(sim_id)
            if progress is not None:
                progress({"id": sim.id, "state": sim.state})
            if sim.done or time.monotonic() > deadline:
                return sim
            time.sleep(POLL)

    def simulate(
        self,
        scenario: Scenario | dict[str, Any] | None = None,
        *,
        preset: str | None = None,
        overrides: dict[str, float] | None = None,
        name: str | None = None,
        timeout: float = 120.0,
        progress: Progress | None = None,
    ) -> SimulationResource:
        """Submit and wait; raises :class:`ApiError` if it failed."""
        sim = self.submit(scenario, preset=preset, overrides=overrides, name=name)
        sim = sim if sim.done else self.wait(sim.id, timeout=timeout, progress=progress)
        if sim.state == "failed":
            raise ApiError(sim.error.model_dump() if sim.error else {"status": 422, "title": "Simulation failed"})
        return sim

    def timeseries(
        self,
        sim_id: str,
        *,
        channels: list[str] | None = None,
        units: str | None = None,
        max_points: int | None = None,
        pandas: bool = False,
    ) -> Any:
        """Histories as (time, {channel: numpy array}), or a pandas DataFrame with ``pandas=True``."""
        resp = self.http.get(f"/v1/simulations/{sim_id}/timeseries", params=_ts_params(channels, units, max_points))
        return _series(_checked(resp).json(), pandas)

    def csv(
        self, sim_id: str, path: str | Path, *, channels: list[str] | None = None, units: str | None = None
    ) -> Path:
        """Stream the histories' CSV (header with units) to ``path``."""
        params = _ts_params(channels, units, None) | {"format": "csv"}
        with self.http.stream("GET", f"/v1/simulations/{sim_id}/timeseries", params=params) as resp:
            if resp.status_code >= 400:
                resp.read()
                _checked(resp)
            with open(path, "wb") as f:
                for chunk in resp.iter_bytes():
                    f.write(chunk)
        return Path(path)

    def plot(self, sim_id: str, path: str | Path | None = None, **params: Any) -> bytes:
        """A simulation plot (``view``, ``body``, ``channels``, ``units``, ``format``); written to ``path`` if given."""
        data = _checked(self.http.get(f"/v1/simulations/{sim_id}/plot", params=params)).content
        if path is not None:
            Path(path).write_bytes(data)
        return data

    def pulse_metrics(self, header: str | Path, channels: list[str | Path], **params: Any) -> dict[str, Any]:
        """Upload an NHTSA EV5 test (header and channel files) and return its severity report."""
        files = [("header", (Path(header).name, Path(header).read_bytes(), "text/plain"))]
        files += [("channels", (Path(c).name, Path(c).read_bytes(), "text/plain")) for c in channels]
        pulse = _checked(self.http.post("/v1/pulses", files=files)).json()
        resp = self.http.get(f"/v1/pulses/{pulse['id']}/metrics", params=params)
        return {"pulse": pulse} | _checked(resp).json()

    def study(
        self, spec: dict[str, Any], *, timeout: float = 3600.0, progress: Progress | None = None
    ) -> StudyResource:
        """Start a study and wait for it, reporting its progress (rows done, total, rate, eta)."""
        row = _checked(self.http.post("/v1/studies", json=spec)).json()
        deadline = time.monotonic() + timeout
        while not row["done"] and time.monotonic() < deadline:
            time.sleep(POLL * 3)
            row = _checked(self.http.get(f"/v1/studies/{row['id']}")).json()
            if progress is not None:
                progress(row["progress"] | {"state": row["state"]})
        return StudyResource.model_validate(row)


class AsyncClient:
    """The asynchronous twin of :class:`Client` (simulations: submit, wait, simulate, timeseries, plot)."""

    def __init__(
        self, base_url: str, *, timeout: float = 60.0, transport: httpx.AsyncBaseTransport | None = None
    ) -> None:
        self.http = httpx.AsyncClient(base_url=base_url.rstrip("/"), timeout=timeout, transport=transport)

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Close the connection pool."""
        await self.http.aclose()

    async def submit(
        self,
        scenario: Scenario | dict[str, Any] | None = None,
        *,
        preset: str | None = None,
        overrides: dict[str, float] | None = None,
        name: str | None = None,
    ) -> SimulationResource:
        """Start a simulation; returns at once."""
        body = simulation_body(scenario, preset, overrides, name)
        resp = await self.http.post("/v1/simulations", json=body)
        return SimulationResource.model_validate(_checked(resp).json())

    async def simulation(self, sim_id: str, *, units: str | None = None) -> SimulationResource:
        """One simulation."""
        resp = await self.http.get(f"/v1/simulations/{sim_id}", params={"units": units} if units else {})
        return SimulationResource.model_validate(_checked(resp).json())

    async def wait(
        self, sim_id: str, *, timeout: float = 120.0, progress: Progress | None = None
    ) -> SimulationResource:
        """Poll until done, without blocking the event loop."""
        deadline = time.monotonic() + timeout
        while True:
            sim = await self.simulation(sim_id)
            if progress is not None:
                progress({"id": sim.id, "state": sim.state})
            if sim.done or time.monotonic() > deadline:
                return sim
            await asyncio.sleep(POLL)

    async def simulate(
        self,
        scenario: Scenario | dict[str, Any] | None = None,
        *,
        preset: str | None = None,
        overrides: dict[str, float] | None = None,
        name: str | None = None,
        timeout: float = 120.0,
        progress: Progress | None = None,
    ) -> SimulationResource:
        """Submit and wait; raises :class:`ApiError` if it failed."""
        sim = await self.submit(scenario, preset=preset, overrides=overrides, name=name)
        sim = sim if sim.done else await self.wait(sim.id, timeout=timeout, progress=progress)
        if sim.state == "failed":
            raise ApiError(sim.error.model_dump() if sim.error else {"status": 422, "title": "Simulation failed"})
        return sim

    async def timeseries(
        self,
        sim_id: str,
        *,
        channels: list[str] | None = None,
        units: str | None = None,
        max_points: int | None = None,
        pandas: bool = False,
    ) -> Any:
        """Histories as (time, {channel: numpy array}), or a pandas DataFrame."""
        resp = await self.http.get(
            f"/v1/simulations/{sim_id}/timeseries", params=_ts_params(channels, units, max_points)
        )
        return _series(_checked(resp).json(), pandas)

    async def plot(self, sim_id: str, path: str | Path | None = None, **params: Any) -> bytes:
        """A simulation plot; written to ``path`` if given."""
        data = _checked(await self.http.get(f"/v1/simulations/{sim_id}/plot", params=params)).content
        if path is not None:
            Path(path).write_bytes(data)
        return data
