# SPDX-License-Identifier: BSD-3-Clause
"""Views benchmark against a real uvicorn process: a plot and a report page of the paper run against its JSON
time series.

Run: ``.venv/bin/python bench/views.py`` (from a worktree: ``PYTHONPATH=$PWD``). Uses a temporary SQLite database
and 2 solver workers. Each round fetches, interleaved, the run's whole time series as JSON (every channel, 2001
samples), its kinematics plot of the chassis (PNG, the paper's Figs 7-9, rendered afresh each time) and its report
page; the goals are ratios of medians measured in the same run.
"""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
ROUNDS = 40


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def timed(client: httpx.Client, path: str) -> float:
    t0 = time.perf_counter()
    r = client.get(path)
    dt = time.perf_counter() - t0
    assert r.status_code == 200 and len(r.content) > 1000, (path, r.status_code, r.text[:200])
    return dt


def main() -> None:
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        env = {
            **os.environ,
            "CRASHLPM_DATABASE_URL": f"sqlite:///{tmp}/bench.db",
            "CRASHLPM_ENVIRONMENT": "test",
            "CRASHLPM_WORKERS": "2",
            "PYTHONPATH": str(ROOT),
        }
        cmd = [sys.executable, "-m", "uvicorn", "service.main:app", "--port", str(port), "--log-level", "warning"]
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
        try:
            base = f"http://127.0.0.1:{port}"
            with httpx.Client(base_url=base, timeout=60) as c:
                deadline = time.monotonic() + 120
                while True:
                    try:
                        if c.get("/readyz").status_code == 200:
                            break
                    except httpx.HTTPError:
                        pass
                    assert time.monotonic() < deadline, "server did not become ready"
                    time.sleep(0.2)
                sim = c.post("/v1/simulations?wait=true", json={"preset": "paper-2026"}).json()
                assert sim["state"] == "succeeded", sim
                paths = {
                    "json": f"/v1/simulations/{sim['id']}/timeseries",
                    "plot": f"/v1/simulations/{sim['id']}/plot?view=kinematics&body=chassis",
                    "page": f"/simulations/{sim['id']}",
                }
                for p in paths.values():  # warm-up: imports, font cache, templates
                    timed(c, p)
                times: dict[str, list[float]] = {k: [] for k in paths}
                for _ in range(ROUNDS):
                    for k, p in paths.items():
                        times[k].append(timed(c, p))
        finally:
            proc.terminate()
            proc.wait(30)
    med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
    for k, v in med.items():
        print(f"{k}: median {v:.1f} ms over {ROUNDS} interleaved rounds")
    plot_ratio, page_ratio = med["plot"] / med["json"], med["page"] / med["json"]
    print(f"GOAL plot_vs_json: {plot_ratio:.1f}x (goal <20x) {'met' if plot_ratio < 20 else 'missed'}")
    print(f"GOAL page_vs_json: {page_ratio:.1f}x (goal <30x) {'met' if page_ratio < 30 else 'missed'}")


if __name__ == "__main__":
    main()
