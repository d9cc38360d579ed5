# SPDX-License-Identifier: BSD-3-Clause
"""The simulation task, run in a worker process: solve, then store the outcome there in one transaction."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from solver import simulate

from ..kit import worker
from ..kit.codec import CODEC, pack
from ..kit.db import session_scope, utcnow
from ..kit.problems import TYPE_BASE
from . import repository as repo
from .build import Run, build_run
from .metrics import derivation_of, flat_metrics, metrics_of, stored_channels
from .schemas import Scenario


def _failed(detail: str) -> dict[str, Any]:
    return {
        "ok": False,
        "problem": {"type": TYPE_BASE + "solver-failed", "title": "Solver failed", "status": 422, "detail": detail},
    }


def solve(run: Run) -> dict[str, Any]:
    """Solve a run: metrics, the metrics table's numbers and the packed histories, or a problem."""
    res = simulate(run.model, run.end_time, run.output_interval)
    if not res.success:
        return _failed(res.message)
    metrics = metrics_of(res)
    flat = flat_metrics(metrics)
    channels = stored_channels(res)
    if not all(np.all(np.isfinite(v)) for v in channels.values()) or not all(math.isfinite(x) for x in flat.values()):
        return _failed("the response is not finite")
    names, data = pack(channels)
    return {
        "ok": True,
        "metrics": metrics,
        "flat": flat,
        "history": {
            "n_samples": int(res.t.size),
            "output_interval": run.output_interval,
            "channels": names,
            "codec": CODEC,
            "data": data,
            "derivation": derivation_of(run.model),
        },
    }


def execute(sim_id: str, run: Run) -> bool:
    """Worker entry point: solve one simulation and store its outcome; True if it succeeded."""
    outcome = solve(run)
    with session_scope(worker.sessions()) as s:
        if outcome["ok"]:
            repo.save_result(session=s, sim_id=sim_id, outcome=outcome, now=utcnow(), pid=os.getpid())
        else:
            repo.save_failure(session=s, sim_id=sim_id, problem=outcome["problem"], now=utcnow(), pid=os.getpid())
    return bool(outcome["ok"])


def warm_up() -> None:
    """Import and exercise the numerics once in a fresh worker."""
    solve(build_run(Scenario(simulation={"end_time": 0.05, "output_interval": 0.001})))  # type: ignore[arg-type]
