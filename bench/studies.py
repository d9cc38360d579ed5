# SPDX-License-Identifier: BSD-3-Clause
"""Study benchmark: a 100,000-scenario sample study end to end through a real server, against an odeint loop.

Run: ``.venv/bin/python bench/studies.py``. A uvicorn process with two solver workers and SQLite runs the
study; the throughput is rows stored per second between the job's creation and its end (server clock), and
the odeint loop integrates the first 200 of the same scenarios (their parameters read back from the API) in
this process on the same grid, taking sampled peaks. The two alternate over five rounds; the figures are
medians, the ratio the median of the rounds' ratios. Peak memory is the server process's high-water mark
(VmHWM) after a 1,000,000-scenario study, plus that of each worker.
"""

from __future__ import annotations

import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import httpx
import numpy as np
from scipy.integrate import odeint

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver import paper_model  # noqa: E402

PARAMETERS = [
    {"path": "vehicle.crash_box_left.stiffness", "lower": 20000, "upper": 80000},
    {"path": "vehicle.crash_box_right.stiffness", "lower": 20000, "upper": 80000},
    {"path": "vehicle.chassis.stiffness", "lower": 50000, "upper": 200000},
    {"path": "vehicle.chassis.damping", "lower": 2500, "upper": 10000},
    {"path": "vehicle.bumper_beam.mass", "lower": 1.0, "upper": 4.0},
    {"path": "impact.peak_force", "lower": 36000, "upper": 108000},
]
ROUNDS = 5
METRICS = ["chassis.max_displacement", "chassis.max_velocity", "chassis.max_acceleration", "chassis.min_acceleration"]


def study(n: int) -> dict:
    return {
        "name": f"bench-{n}",
        "kind": "sample",
        "preset": "paper-2026",
        "n": n,
        "sampler": "sobol",
        "seed": 1,
        "parameters": PARAMETERS,
        "metrics": METRICS,
    }


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def hwm_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0


def descendants(pid: int) -> list[int]:
    """Worker processes (the forkserver's children included)."""
    out = [int(p) for p in subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()]
    return out + [d for p in out for d in descendants(p)]


def run_study(c: httpx.Client, n: int) -> tuple[str, float, float]:
    """Study id, server-side seconds from creation to the last row, client wall seconds."""
    t0 = time.perf_counter()
    sid = c.post("/v1/studies", json=study(n)).raise_for_status().json()["id"]
    while True:
        body = c.get(f"/v1/studies/{sid}").json()
        if body["done"]:
            break
        time.sleep(0.1)
    wall = time.perf_counter() - t0
    assert body["state"] == "succeeded" and body["progress"]["done"] == n, body
    created, finished = (datetime.fromisoformat(body[k]) for k in ("created_at", "finished_at"))
    return sid, (finished - created).total_seconds(), wall


def odeint_loop(rows: list[dict]) -> float:
    """Seconds per scenario for odeint (LSODA, default tolerances) on the 2 s, 1 ms grid, with sampled peaks."""
    t = np.linspace(0.0, 2.0, 2001)
    t0 = time.perf_counter()
    for r in rows:
        p = r["parameters"]
        k2l, k2r = p["vehicle.crash_box_left.stiffness"], p["vehicle.crash_box_right.stiffness"]
        k3, c3 = p["vehicle.chassis.stiffness"], p["vehicle.chassis.damping"]
        model = paper_model(k2L=k2l, k2R=k2r, k3L=k3, k3R=k3, B3L=c3, B3R=c3, M1=p["vehicle.bumper_beam.mass"])
        A, Bz = model.state_matrices()
        b = Bz[:, 0]
        F, T = p["impact.peak_force"], 0.2
        n = len(model.bodies)

        def rhs(z, tt, A=A, b=b, F=F, T=T):
            return A @ z + b * (F * math.sin(math.pi * tt / T) if tt < T else 0.0)

        y = odeint(rhs, np.zeros(2 * n), t)
        acc = A[n:] @ y.T + np.outer(b[n:], np.where(t < T, F * np.sin(math.pi * t / T), 0.0))
        np.max(y, axis=0), acc.max(axis=1), acc.min(axis=1)
    return (time.perf_counter() - t0) / len(rows)


def main() -> None:
    tmp = tempfile.mkdtemp(prefix="crashlpm-bench-")
    env = {
        **os.environ,
        "CRASHLPM_DATABASE_URL": f"sqlite:///{tmp}/bench.db",
        "CRASHLPM_WORKERS": "2",
        "CRASHLPM_ENVIRONMENT": "test",
    }
    subprocess.run(
        [sys.executable, "-m", "alembic", "upgrade", "head"], cwd=ROOT, env=env, check=True, capture_output=True
    )
    port = free_port()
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
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60) as c:
            for _ in range(300):
                try:
                    if c.get("/readyz").status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                time.sleep(0.1)
            run_study(c, 20_000)  # warm-up: workers import, evaluators built
            # the study and the odeint loop alternate round by round (the server idle during the loop), so that
            # a drift in machine speed moves both sides of a round's ratio together
            rounds: list[tuple[float, float, float]] = []
            for _ in range(ROUNDS):
                sid, server_s, wall_s = run_study(c, 100_000)
                rows = c.get(f"/v1/studies/{sid}/rows", params={"page_size": 200}).json()["rows"]
                rounds.append((server_s, wall_s, odeint_loop(rows)))
            _, server_1m, wall_1m = run_study(c, 1_000_000)
            mem_server = hwm_kib(proc.pid) / 1024
            mem_workers = [hwm_kib(p) / 1024 for p in descendants(proc.pid)]
    finally:
        proc.terminate()
        proc.wait(30)
    server_s = statistics.median(r[0] for r in rounds)
    wall_s = statistics.median(r[1] for r in rounds)
    t_odeint = statistics.median(r[2] for r in rounds)
    rate = 100_000 / server_s
    ratio = statistics.median(100_000 / s * t for s, _, t in rounds)
    print("Sample study (Sobol, 6 parameters of the paper model, 4 chassis metrics), uvicorn + SQLite, 2 workers")
    print(
        f"  100,000 scenarios     {server_s:7.2f} s server-side ({wall_s:.2f} s wall)  {rate:9.0f} scenarios/s  "
        f"(median of {ROUNDS} rounds: " + ", ".join(f"{100_000 / r[0]:.0f}" for r in rounds) + ")"
    )
    print(
        f"  1,000,000 scenarios   {server_1m:7.2f} s server-side ({wall_1m:.2f} s wall)  "
        f"{1e6 / server_1m:9.0f} scenarios/s"
    )
    print(
        f"  odeint loop (first 200 of the same scenarios, one core)  {t_odeint * 1e3:.2f} ms/scenario  "
        f"{1 / t_odeint:7.0f} scenarios/s   median ratio of the rounds {ratio:.0f}x ("
        + ", ".join(f"{100_000 / s * t:.0f}" for s, _, t in rounds)
        + ")"
    )
    print(
        f"  peak memory after the 1,000,000 study: server {mem_server:.0f} MiB, workers "
        + ", ".join(f"{m:.0f}" for m in mem_workers)
        + " MiB"
    )
    print(
        f"GOAL study_throughput: {rate:.0f} scenarios/s (goal >= 15000 scenarios/s) "
        f"{'met' if rate >= 15000 else 'missed'}"
    )
    print(f"GOAL study_vs_odeint_loop: {ratio:.0f}x (goal >= 200x) {'met' if ratio >= 200 else 'missed'}")
    print(f"GOAL study_memory_1m: {mem_server:.0f} MiB (goal < 1024 MiB) {'met' if mem_server < 1024 else 'missed'}")


if __name__ == "__main__":
    main()
