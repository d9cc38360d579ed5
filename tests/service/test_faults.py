# SPDX-License-Identifier: BSD-3-Clause
"""Faults: killed workers, stuck jobs, a killed service with queued jobs, and 200 concurrent POSTs."""

from __future__ import annotations

import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from sqlalchemy import text

from ..conftest import LiveServer, poll, wait_done
from .faulty import DelayingPool, ManualClock


def worker_pids(client) -> list[int]:
    return client.app.state.runner.pool.worker_pids()


def in_flight(client, n):
    return poll(lambda: client.app.state.runner.pool.tasks_running() >= n)


def wait_state(client, sim_id, state):
    return poll(lambda: client.get(f"/v1/simulations/{sim_id}").json()["state"] == state)


def test_worker_killed_mid_job_is_retried_once_and_breaks_no_other_job(make_client, engine):
    with make_client(workers=2, executor_factory=DelayingPool) as client:
        victim = client.post("/v1/simulations", json={"name": "slow"}).json()["id"]
        other = client.post("/v1/simulations", json={"name": "other", "impact": {"peak_force": 1000.0}}).json()["id"]
        assert wait_state(client, victim, "running")
        time.sleep(0.3)
        for pid in worker_pids(client):
            os.kill(pid, signal.SIGKILL)
        done = wait_done(client, victim, timeout=30)
        assert done["state"] == "succeeded"
        assert wait_done(client, other, timeout=30)["state"] == "succeeded"
        later = client.post("/v1/simulations", json={"name": "later"}, params={"wait": "true"}).json()
        assert later["state"] == "succeeded"
        assert client.app.state.runner.pool.rebuilds >= 1
        assert client.get("/readyz").status_code == 200
    with engine.connect() as conn:
        attempts = conn.execute(text("SELECT attempts FROM simulations WHERE id = :i"), {"i": victim}).scalar()
    assert attempts == 2


def running_attempt(engine, sim_id, attempt):
    def check():
        with engine.connect() as conn:
            row = conn.execute(text("SELECT state, attempts FROM simulations WHERE id = :i"), {"i": sim_id}).first()
        return row is not None and tuple(row) == ("running", attempt)

    return poll(check)


def test_worker_killed_on_every_attempt_fails_with_a_problem(make_client, engine):
    with make_client(workers=1, executor_factory=DelayingPool) as client:
        sim = client.post("/v1/simulations", json={"name": "slow"}).json()["id"]
        for attempt in (1, 2):
            assert running_attempt(engine, sim, attempt)
            assert in_flight(client, 1) and poll(lambda: bool(worker_pids(client)))
            time.sleep(0.3)
            for pid in worker_pids(client):
                os.kill(pid, signal.SIGKILL)
        done = wait_done(client, sim, timeout=30)
        assert done["state"] == "failed" and done["metrics"] is None
        assert done["error"]["title"] == "Worker crashed" and done["error"]["type"].endswith("worker-crashed")
        ok = client.post("/v1/simulations", json={"name": "fine"}, params={"wait": "true"}).json()
        assert ok["state"] == "succeeded"


def test_stuck_job_hits_the_time_limit(make_client):
    # the time limit runs on a clock the test moves: no real solve comes near it, however busy the machine
    clock = ManualClock()
    with make_client(workers=2, job_timeout=0.5, executor_factory=DelayingPool, clock=clock) as client:
        stuck = client.post("/v1/simulations", json={"name": "stuck"}).json()["id"]
        assert in_flight(client, 1)
        clock.advance(0.6)
        done = wait_done(client, stuck, timeout=20)
        assert done["state"] == "failed" and done["error"]["type"].endswith("job-timeout")
        assert done["error"]["detail"] == "the job exceeded its 0.5 s limit"
        ok = client.post("/v1/simulations", json={"name": "fine"}, params={"wait": "true"}).json()
        assert ok["state"] == "succeeded"


def _server(database_url: str, **env: str) -> LiveServer:
    return LiveServer(database_url, **env).start(own_group=True)


def _kill_group(srv: LiveServer) -> None:
    assert srv.proc is not None
    os.killpg(srv.proc.pid, signal.SIGKILL)
    srv.proc.wait(10)
    srv.proc = None


def test_service_killed_with_queued_jobs_loses_nothing(database_url, clean_db, engine):
    srv = _server(database_url, CRASHLPM_WORKERS="1", CRASHLPM_REUSE_RESULTS="false")
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            ids = [
                c.post(
                    "/v1/simulations",
                    json={"name": f"job-{i}", "simulation": {"end_time": 19.0, "output_interval": 1e-4}},
                ).json()["id"]
                for i in range(12)
            ]
        _kill_group(srv)  # the whole process group, workers included: a crash, not a shutdown
        with engine.connect() as conn:
            states = dict(conn.execute(text("SELECT id, state FROM simulations")).all())
        assert set(states) == set(ids)
        assert any(s in ("queued", "running") for s in states.values()), states
        srv = _server(database_url, CRASHLPM_WORKERS="2")
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            final = [wait_done(c, i, timeout=120) for i in ids]
        assert [f["state"] for f in final] == ["succeeded"] * len(ids)
    finally:
        if srv.proc is not None:
            _kill_group(srv)


def test_200_concurrent_posts_are_all_stored(database_url, clean_db, engine):
    srv = _server(database_url, CRASHLPM_WORKERS="2")
    try:
        with httpx.Client(
            base_url=srv.url, timeout=60, limits=httpx.Limits(max_connections=64, max_keepalive_connections=64)
        ) as c:

            def one(i: int) -> int:
                r = c.post("/v1/simulations", json={"name": f"c{i}", "impact": {"peak_force": 1000.0 + i}})
                return r.status_code

            with ThreadPoolExecutor(64) as pool:
                codes = list(pool.map(one, range(200)))
            assert codes.count(202) + codes.count(201) == 200, codes
            ids = []
            token = ""
            while True:
                page = c.get("/v1/simulations", params={"page_size": 100, "page_token": token}).json()
                ids += [s["id"] for s in page["simulations"]]
                token = page["next_page_token"]
                if not token:
                    break
            assert len(set(ids)) == 200
            final = [wait_done(c, i, timeout=120)["state"] for i in ids]
        assert final == ["succeeded"] * 200
    finally:
        _kill_group(srv)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM time_histories")).scalar() == 200


@pytest.mark.parametrize("signal_name", ["SIGTERM"])
def test_graceful_stop_keeps_queued_jobs_for_the_next_start(database_url, clean_db, signal_name):
    srv = _server(database_url, CRASHLPM_WORKERS="1", CRASHLPM_REUSE_RESULTS="false")
    with httpx.Client(base_url=srv.url, timeout=30) as c:
        ids = [
            c.post(
                "/v1/simulations", json={"name": f"g{i}", "simulation": {"end_time": 19.0, "output_interval": 1e-4}}
            ).json()["id"]
            for i in range(6)
        ]
    assert srv.proc is not None
    os.kill(srv.proc.pid, getattr(signal, signal_name))
    srv.proc.wait(30)
    srv.proc = None
    srv = _server(database_url, CRASHLPM_WORKERS="2")
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            assert [wait_done(c, i, timeout=120)["state"] for i in ids] == ["succeeded"] * 6
    finally:
        _kill_group(srv)


def test_a_timeout_kill_does_not_charge_the_jobs_beside_it(make_client, engine):
    clock = ManualClock()
    with make_client(workers=2, job_timeout=2.0, executor_factory=DelayingPool, clock=clock) as client:
        stuck = client.post("/v1/simulations", json={"name": "stuck"}).json()["id"]
        assert in_flight(client, 1)
        clock.advance(1.0)
        bystander = client.post("/v1/simulations", json={"name": "medium", "impact": {"peak_force": 5e4}}).json()["id"]
        assert in_flight(client, 2)
        clock.advance(1.5)  # past the stuck job's limit, not the bystander's: the kill takes both
        assert wait_done(client, stuck, timeout=20)["error"]["type"].endswith("job-timeout")
        assert wait_done(client, bystander, timeout=20)["state"] == "succeeded"
    with engine.connect() as conn:
        attempts = conn.execute(text("SELECT attempts FROM simulations WHERE id = :i"), {"i": bystander}).scalar()
    assert attempts == 1


def test_a_pool_that_cannot_start_fails_jobs_instead_of_spinning(make_client):
    from .faulty import DeadPool

    with make_client(workers=1, executor_factory=DeadPool) as client:
        t0 = time.monotonic()
        resp = client.post("/v1/simulations", json={"name": "doomed"}, params={"wait": "true"})
        body = wait_done(client, resp.json()["id"], timeout=60)
        assert body["state"] == "failed"
        assert body["error"]["type"].rsplit("/", 1)[-1] in ("pool-unavailable", "worker-crashed")
        assert time.monotonic() - t0 < 60
        assert client.get("/readyz").status_code == 503
