# SPDX-License-Identifier: BSD-3-Clause
"""API benchmark against a real uvicorn process: GET /healthz vs POST /v1/simulations?wait=true (paper scenario).

Run: ``.venv/bin/python bench/api.py``. Uses a temporary SQLite database (migrated at start-up), 2 solver workers and
result reuse off, so every POST really simulates and stores its histories. The goals are ratios to ``GET /healthz``
measured in the same run, on the same machine, with the client sharing its cores.
"""

from __future__ import annotations

import http.client
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
PAPER = {"name": "paper baseline"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q / 100 * (len(xs) - 1))))]


class Conn:
    """A light keep-alive HTTP/1.1 client (the load generator shares the machine with the server)."""

    def __init__(self, port: int) -> None:
        self.c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)

    def get(self, path: str) -> tuple[int, bytes]:
        self.c.request("GET", path)
        r = self.c.getresponse()
        return r.status, r.read()

    def post(self, path: str, body: dict) -> tuple[int, bytes]:
        self.c.request("POST", path, body=json.dumps(body), headers={"Content-Type": "application/json"})
        r = self.c.getresponse()
        return r.status, r.read()

    def close(self) -> None:
        self.c.close()


def sequential(client: Conn, fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn(client)
        out.append(time.perf_counter() - t0)
    return out


def concurrent(port: int, fn, n: int, threads: int) -> float:
    """Requests per second with ``threads`` clients sharing ``n`` requests."""
    per = n // threads
    clients = [Conn(port) for _ in range(threads)]

    def run(c: Conn) -> None:
        for _ in range(per):
            fn(c)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(run, clients))
    dt = time.perf_counter() - t0
    for c in clients:
        c.close()
    return per * threads / dt


def healthz(c: Conn) -> None:
    assert c.get("/healthz")[0] == 200


def simulate(c: Conn) -> None:
    status, body = c.post("/v1/simulations?wait=true", PAPER)
    assert status == 201 and json.loads(body)["state"] == "succeeded", body[:300]


def main() -> None:
    tmp = tempfile.mkdtemp(prefix="crashlpm-bench-")
    db = f"sqlite:///{tmp}/bench.db"
    env = {**os.environ, "CRASHLPM_DATABASE_URL": db, "CRASHLPM_WORKERS": "2", "CRASHLPM_REUSE_RESULTS": "false"}
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "uvicorn",
            "service.main:app",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--log-level",
            "warning",
            "--no-access-log",
        ],
        cwd=ROOT,
        env=env,
    )
    try:
        for _ in range(300):
            try:
                if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        c = Conn(port)
        sequential(c, healthz, 50)
        sequential(c, simulate, 20)
        lat_h = sequential(c, healthz, 500)
        lat_s = sequential(c, simulate, 300)
        c.close()
        rate_h = concurrent(port, healthz, 2000, 8)
        rate_s = concurrent(port, simulate, 800, 8)
    finally:
        proc.terminate()
        proc.wait(30)
    p50h, p99h = pct(lat_h, 50) * 1e3, pct(lat_h, 99) * 1e3
    p50s, p99s = pct(lat_s, 50) * 1e3, pct(lat_s, 99) * 1e3
    print("Real uvicorn process, SQLite (WAL), 2 solver workers, client on the same 2-core machine")
    print(f"  GET /healthz                   p50 {p50h:7.2f} ms  p99 {p99h:7.2f} ms  {rate_h:7.0f} req/s (8 clients)")
    print(f"  POST /v1/simulations?wait=true p50 {p50s:7.2f} ms  p99 {p99s:7.2f} ms  {rate_s:7.0f} sim/s (8 clients)")
    print(
        f"  ratio POST/healthz: p50 {p50s / p50h:.1f}x, throughput {rate_h / rate_s:.1f}x   "
        f"(mean POST {statistics.mean(lat_s) * 1e3:.2f} ms)"
    )
    lat, thr = p50s / p50h, rate_h / rate_s
    print(f"GOAL post_wait_p50_vs_healthz: {lat:.1f}x (goal <= 10x) {'met' if lat <= 10 else 'missed'}")
    print(f"GOAL post_wait_throughput_vs_healthz: 1/{thr:.1f} (goal >= 1/10) {'met' if thr <= 10 else 'missed'}")


if __name__ == "__main__":
    main()
