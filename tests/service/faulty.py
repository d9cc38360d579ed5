# SPDX-License-Identifier: BSD-3-Clause
"""Pools whose tasks misbehave on demand, and a clock the tests move, for fault tests (imported by workers)."""

from __future__ import annotations

import multiprocessing
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from service.kit import worker
from service.kit.worker import init_worker
from service.simulations.models import Simulation
from service.simulations.worker import execute

DELAYS = {"slow": 1.5, "medium": 1.5, "stuck": 60.0}


def delayed(fn: Callable[..., Any], *args: Any) -> Any:
    """Run a simulation task after a delay chosen by the simulation's name; other tasks at once."""
    if fn is execute:
        with worker.sessions()() as s:
            sim = s.get(Simulation, args[0])
            time.sleep(DELAYS.get(sim.name if sim is not None else "", 0.0))
    return fn(*args)


class DelayingPool(ProcessPoolExecutor):
    """Runs each simulation after a delay chosen by its name (``slow``, ``medium``, ``stuck``)."""

    def __init__(self, workers: int, database_url: str) -> None:
        super().__init__(
            max_workers=workers,
            mp_context=multiprocessing.get_context("forkserver"),
            initializer=init_worker,
            initargs=(database_url,),
        )

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        return super().submit(delayed, fn, *args, **kwargs)


def _die() -> None:
    import os

    os._exit(3)


class DeadPool(ProcessPoolExecutor):
    """A pool whose workers die while starting."""

    def __init__(self, workers: int, database_url: str) -> None:
        super().__init__(max_workers=workers, mp_context=multiprocessing.get_context("forkserver"), initializer=_die)


class ManualClock:
    """The pool's clock of time limits, moved by the test: a job overruns when the test says so."""

    def __init__(self) -> None:
        self._now = 0.0
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self._now

    def advance(self, seconds: float) -> None:
        with self._lock:
            self._now += seconds
