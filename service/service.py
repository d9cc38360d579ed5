"""Use cases between the routes and the repository."""

from __future__ import annotations

import base64
import csv
import hashlib
import hmac
import io
import json
import re
import uuid
from datetime import UTC, datetime
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from . import repository as repo
from .config import Settings
from .db import as_utc
from .errors import IdempotencyConflict, InvalidScenario, NotFound, NotReady
from .models import TERMINAL, Calibration, JobState, Pulse, Simulation, Study
from .pulses import severity_report, simulation_series
from .schemas import Scenario
from .simulation import METRIC_KEYS, canonical_hash, expand_channels, scenario_model, unpack

METRIC_FILTER = re.compile(r"^(?P<metric>[A-Za-z0-9_]+\.[A-Za-z0-9_]+)_(?P<op>lt|le|gt|ge)$")


def check_limits(scenario: Scenario, settings: Settings) -> None:
    """Size limits that depend on settings, as 422 problems naming the field."""
    sim = scenario.simulation
    ratio = sim.end_time / sim.output_interval
    if not ratio < settings.max_samples:  # also catches an infinite ratio
        raise InvalidScenario(
            f"{ratio + 1:.6g} output samples exceed the limit of {settings.max_samples}",
            errors=[{"source": "body", "pointer": "/simulation/output_interval", "field": "simulation.output_interval",
                     "detail": f"end_time / output_interval + 1 must be <= {settings.max_samples}",
                     "code": "too_many_samples"}])
    samples = scenario.impact.samples
    if samples is not None and len(samples) > settings.max_tabulated_points:
        raise InvalidScenario(
            f"{len(samples)} pulse samples exceed the limit of {settings.max_tabulated_points}",
            errors=[{"source": "body", "pointer": "/impact/samples", "field": "impact.samples",
                     "detail": f"at most {settings.max_tabulated_points} samples", "code": "too_many_samples"}])


def create_simulation(*, session: Session, settings: Settings, scenario: Scenario,
                      idempotency_key: str | None) -> tuple[Simulation, bool]:
    """Insert the job row (or find the idempotent twin); returns (simulation, needs_dispatch)."""
    idempotency_key = idempotency_key or None  # an empty header is no key
    check_limits(scenario, settings)
    digest = canonical_hash(scenario)
    body_hash = hashlib.sha256((digest + "|" + scenario.name).encode()).hexdigest()
    if idempotency_key:
        twin = repo.get_by_idempotency_key(session=session, key=idempotency_key)
        if twin is not None:
            twin_hash = hashlib.sha256((twin.request_hash + "|" + twin.name).encode()).hexdigest()
            if twin_hash != body_hash:
                raise IdempotencyConflict(
                    "this Idempotency-Key was used with a different scenario",
                    errors=[{"source": "header", "pointer": "/Idempotency-Key", "field": "Idempotency-Key",
                             "detail": "key reused with another body", "code": "idempotency_conflict"}])
            return twin, False
    now = datetime.now(UTC)
    sim = Simulation(id=str(uuid.uuid4()), name=scenario.name, state=JobState.queued,
                     scenario=scenario.model_dump(mode="json"), request_hash=digest, idempotency_key=idempotency_key,
                     attempts=0, created_at=now, updated_at=now)
    source = repo.find_reusable(session=session, request_hash=digest) if settings.reuse_results else None
    repo.add_simulation(session=session, sim=sim)
    if source is not None:
        repo.copy_result(session=session, source=source, target=sim)
        sim.state, sim.metrics, sim.started_at, sim.finished_at = JobState.succeeded, source.metrics, now, now
        sim.message = f"reused the stored result of {source.id}"
        session.flush()
        return sim, False
    return sim, True


def get_simulation(*, session: Session, sim_id: str) -> Simulation:
    sim = repo.get_simulation(session=session, sim_id=sim_id)
    if sim is None:
        raise NotFound(f"no simulation {sim_id}")
    return sim


def to_resource(sim: Simulation) -> dict[str, Any]:
    """The API representation of a simulation row."""
    done = sim.state in TERMINAL
    return {
        "id": sim.id, "name": sim.name, "state": sim.state.value, "done": done,
        "created_at": as_utc(sim.created_at), "started_at": as_utc(sim.started_at),
        "finished_at": as_utc(sim.finished_at),
        "scenario": sim.scenario, "error": sim.error if sim.state == JobState.failed else None,
        "metrics": sim.metrics if sim.state == JobState.succeeded else None,
        "links": {"self": f"/v1/simulations/{sim.id}", "timeseries": f"/v1/simulations/{sim.id}/timeseries"},
    }


def sign(payload: bytes, secret: str) -> str:
    """The HMAC of a page token's payload."""
    return hmac.new(secret.encode(), payload, hashlib.sha256).hexdigest()[:24]


def invalid_token(what: str) -> InvalidScenario:
    """The 422 for a page token that was tampered with or belongs elsewhere."""
    return InvalidScenario(f"page_token is not valid for this {what}", errors=[
        {"source": "query", "pointer": "/page_token", "field": "page_token", "detail": "invalid page token",
         "code": "invalid_page_token"}])


def seal(value: object, secret: str) -> str:
    """An opaque, signed token carrying a JSON value."""
    payload = json.dumps(value).encode()
    return base64.urlsafe_b64encode(payload).decode().rstrip("=") + "." + sign(payload, secret)


def unseal(token: str, secret: str, what: str) -> Any:
    """The JSON value of a token made by :func:`seal`; a 422 naming ``page_token`` if it was not."""
    try:
        body, sig = token.rsplit(".", 1)
        payload = base64.urlsafe_b64decode(body + "=" * (-len(body) % 4))
        if hmac.compare_digest(sig, sign(payload, secret)):
            return json.loads(payload)
    except (ValueError, TypeError) as exc:
        raise invalid_token(what) from exc
    raise invalid_token(what)


def encode_token(sim: Simulation | Pulse | Calibration | Study, filters: str, secret: str) -> str:
    created = as_utc(sim.created_at)
    assert created is not None
    return seal([created.isoformat(), sim.id, filters], secret)


def decode_token(token: str, filters: str, secret: str) -> tuple[datetime, str]:
    value = unseal(token, secret, "query")
    try:
        created, sid, f = value
        if f != filters:
            raise invalid_token("query")
        at = datetime.fromisoformat(created)
    except (ValueError, TypeError) as exc:
        raise invalid_token("query") from exc
    if at.tzinfo is None:
        at = at.replace(tzinfo=UTC)
    return at, str(sid)


def page_cursor(settings: Settings, page_size: int, page_token: str,
                filters: str) -> tuple[int, tuple[datetime, str] | None]:
    """The page size (default, capped) and the keyset cursor of a list request."""
    size = min(page_size or settings.default_page_size, settings.max_page_size)
    return size, decode_token(page_token, filters, settings.page_token_secret) if page_token else None


def next_page_token(rows: list[Any], size: int, filters: str, settings: Settings) -> str:
    """The token after a page fetched with ``limit=size + 1``; empty at the end."""
    return encode_token(rows[size - 1], filters, settings.page_token_secret) if len(rows) > size else ""


def metric_bounds(params: dict[str, str]) -> list[tuple[str, str, float]]:
    """``<metric>_<op>=value`` query parameters; the metric must be one the service computes."""
    out = []
    for key, raw in params.items():
        m = METRIC_FILTER.match(key)
        if not m:
            continue
        if m["metric"].split(".", 1)[1] not in METRIC_KEYS:
            raise InvalidScenario(f"{m['metric']} is not a metric", errors=[
                {"source": "query", "pointer": f"/{key}", "field": key,
                 "detail": f"unknown metric; metric names end in one of {sorted(METRIC_KEYS)}",
                 "code": "unknown_metric"}])
        try:
            value = float(raw)
        except ValueError:
            value = float("nan")
        if not np.isfinite(value):
            raise InvalidScenario(f"{key} must be a finite number", errors=[
                {"source": "query", "pointer": f"/{key}", "field": key, "detail": "not a finite number",
                 "code": "float_parsing"}])
        out.append((m["metric"], m["op"], value))
    return out


def timeseries(*, session: Session, sim: Simulation, channels: list[str] | None) -> tuple[np.ndarray, dict[str,
                                                                                                       np.ndarray]]:
    """Time vector and the selected channels of a succeeded run."""
    if sim.state != JobState.succeeded:
        raise NotReady(f"simulation {sim.id} is {sim.state.value}")
    hist = repo.get_history(session=session, sim_id=sim.id)
    if hist is None:
        raise NotReady(f"simulation {sim.id} has no stored histories")
    data = unpack(hist.data, len(hist.channels), hist.n_samples)
    model = scenario_model(Scenario.model_validate(sim.scenario))
    every = expand_channels(model, dict(zip(hist.channels, data, strict=True)))
    if channels:
        unknown = [c for c in channels if c not in every]
        if unknown:
            raise InvalidScenario(f"unknown channel(s): {', '.join(unknown)}", errors=[
                {"source": "query", "pointer": "/channels", "field": "channels",
                 "detail": f"unknown channel {c!r}", "code": "unknown_channel"} for c in unknown])
        names = channels
    else:
        names = list(every)
    t = np.arange(hist.n_samples, dtype=float) * hist.output_interval
    return t, {n: every[n] for n in names}


def to_csv(t: np.ndarray, channels: dict[str, np.ndarray]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time", *channels])
    cols = np.column_stack([t, *channels.values()]) if channels else t[:, None]
    for row in cols:
        w.writerow([repr(float(x)) for x in row])
    return buf.getvalue()


def simulation_severity(*, session: Session, sim: Simulation, body: str | None, cfcs: dict[str, str],
                        constants: str) -> dict[str, Any]:
    """Crash-severity metrics of a simulated body's pulse (default: the impact reference body, else chassis)."""
    model = scenario_model(Scenario.model_validate(sim.scenario))
    names = list(model.body_names)
    if body is None:
        ref = ((sim.metrics or {}).get("impact") or {}).get("reference_body")
        body = ref if ref in names else ("chassis" if "chassis" in names else names[-1])
    if body not in names:
        raise InvalidScenario(f"no body {body!r}", errors=[
            {"source": "query", "pointer": "/body", "field": "body", "detail": f"the model's bodies are {names}",
             "code": "unknown_body"}])
    t, data = timeseries(session=session, sim=sim, channels=[f"{body}.acceleration", f"{body}.velocity"])
    t, a, v0 = simulation_series(data, t, body)
    return severity_report({body: (t, a)}, impact_speed=v0, cfcs=cfcs, constants=constants, bias=False,
                           source={"simulation": sim.id, "body": body})
