# SPDX-License-Identifier: BSD-3-Clause
"""The worker pool: a process pool (or a Dask cluster) with per-task time limits, lost-worker detection and rebuilds."""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
import weakref
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from functools import partial
from typing import Any

from .worker import init_worker

log = logging.getLogger(__name__)
ExecutorFactory = Callable[[int, str], Executor]
Clock = Callable[[], float]
SUBMIT_TRIES = 3  # a pool that refuses this many submissions in a row is unavailable
REBUILD_WAIT = 120.0  # s a submission waits for a pool being rebuilt


class TaskFailed(Exception):
    """A task did not return: the base of the pool's own failures."""


class TaskTimeout(TaskFailed):
    """The task ran past its time limit; its workers were killed."""


class WorkerLost(TaskFailed):
    """The worker running the task died. ``collateral`` when it was killed for another task or a shutdown."""

    def __init__(self, collateral: bool) -> None:
        super().__init__("worker lost" + (" (collateral)" if collateral else ""))
        self.collateral = collateral


class PoolUnavailable(TaskFailed):
    """No pool could take the task."""


def _lost_errors() -> tuple[type[BaseException], ...]:
    """Exceptions a future raises when its worker or its pool went away."""
    from concurrent.futures import CancelledError

    out: list[type[BaseException]] = [BrokenProcessPool, CancelledError]
    try:
        from distributed import KilledWorker

        out.append(KilledWorker)
    except ImportError:  # pragma: no cover - distributed is a dependency
        pass
    return tuple(out)


LOST = _lost_errors()


class Task:
    """One call running in the pool; :meth:`result` raises :class:`TaskFailed` subclasses for the pool's faults."""

    def __init__(self, future: Future[Any], executor: Executor, timeout: float, submitted: float) -> None:
        self.future, self.executor, self.timeout = future, executor, timeout
        # a local pool's task is timed from when a worker takes it (a queued task is not charged for the wait);
        # a Dask future does not say, so it is timed from its submission
        self.deadline: float | None = None if isinstance(executor, ProcessPoolExecutor) else submitted + timeout
        self.timed_out = False
        self.collateral = False
        self._settled = threading.Event()

    def done(self) -> bool:
        """Returned, failed or timed out."""
        return self._settled.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until :meth:`done` or ``timeout`` seconds pass."""
        return self._settled.wait(timeout)

    def settle(self) -> None:
        """Wake the waiters: the call returned or failed, or the task timed out."""
        self._settled.set()

    def result(self) -> Any:
        """The call's return value, or the pool's failure as :class:`TaskTimeout` / :class:`WorkerLost`."""
        self._settled.wait()
        if self.timed_out:
            raise TaskTimeout
        try:
            return self.future.result()
        except LOST as exc:
            raise WorkerLost(self.collateral) from exc


def process_pool(workers: int, database_url: str, warm_up: str | None = None) -> Executor:
    """The default executor: forkserver processes with single-threaded BLAS, each with its own engine."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    ctx = multiprocessing.get_context("forkserver")
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=init_worker, initargs=(database_url, warm_up)
    )


def _dask_init(database_url: str, warm_up: str | None) -> Any:
    """A worker plugin: every Dask worker (also one joining later) gets its engine and warm numerics."""
    from distributed import WorkerPlugin

    class Init(WorkerPlugin):  # type: ignore[misc]
        name = "crashlpm-init"

        def setup(self, worker: Any) -> None:
            init_worker(database_url, warm_up)

    return Init()


class DaskExecutor(Executor):
    """A ``distributed`` cluster as a ``concurrent.futures`` executor (``Client.get_executor``)."""

    def __init__(self, address: Any, database_url: str, warm_up: str | None = None) -> None:
        from distributed import Client

        self.client = address if isinstance(address, Client) else Client(address, set_as_default=False)
        self._own = not isinstance(address, Client)
        self.client.register_plugin(_dask_init(database_url, warm_up))
        self._ex = self.client.get_executor(pure=False)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        return self._ex.submit(fn, *args, **kwargs)  # type: ignore[no-any-return]

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._ex.shutdown(wait=wait)
        if self._own:
            self.client.close()


def dask_pool(address: Any, warm_up: str | None = None) -> ExecutorFactory:
    """Executor factory for a Dask scheduler address (or a ``distributed.Client``)."""

    def factory(workers: int, database_url: str) -> Executor:
        return DaskExecutor(address, database_url, warm_up)

    return factory


def _processes(ex: Executor) -> list[Any]:
    return list((getattr(ex, "_processes", None) or {}).values())


def _kill_workers(ex: Executor) -> None:
    for p in _processes(ex):
        try:
            os.kill(p.pid, signal.SIGKILL)
        except (ProcessLookupError, TypeError):
            pass


class WorkerPool:
    """Owns the executor: submits tasks with a time limit, kills and rebuilds it when a task overruns or a worker dies.

    A process pool cannot cancel a running call, so a task past its deadline has its pool's workers killed; the
    other tasks on that pool fail as collateral (:class:`WorkerLost` with ``collateral``) and their jobs are
    retried without charge. ``clock`` is injectable so that tests can move time instead of waiting for it.
    """

    def __init__(
        self,
        factory: ExecutorFactory,
        *,
        workers: int,
        database_url: str,
        clock: Clock = time.monotonic,
        tick: float = 0.05,
    ) -> None:
        self.factory, self.workers, self.database_url = factory, workers, database_url
        self.clock, self.tick = clock, tick
        self.rebuilds = 0
        self._executor: Executor | None = None
        self._tasks: set[Task] = set()
        self._killed: weakref.WeakSet[Executor] = weakref.WeakSet()  # by the watchdog or the shutdown
        self._lock = threading.Lock()
        self._ready = threading.Condition(self._lock)  # notified when an executor is in place
        self._stop = threading.Event()
        self._watchdog = threading.Thread(target=self._watch, name="crashlpm-watchdog", daemon=True)

    # lifecycle -------------------------------------------------------------------------------------------------
    def start(self) -> None:
        """Create the executor (workers spawned and warmed up) and start the watchdog."""
        self._executor = self._new_executor()
        self._watchdog.start()

    def shutdown(self, grace: float = 2.0) -> None:
        """Stop taking tasks; workers still busy after ``grace`` seconds are killed."""
        self._stop.set()
        with self._lock:
            ex, self._executor = self._executor, None
            if ex is not None:
                self._killed.add(ex)
            self._ready.notify_all()
        if ex is None:
            return
        procs = _processes(ex)
        ex.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + grace
        for p in procs:
            p.join(max(0.0, deadline - time.monotonic()))
        for p in procs:
            if p.is_alive():
                p.kill()

    def alive(self) -> bool:
        """Whether the pool can take work."""
        with self._lock:
            ex = self._executor
        if ex is None or self._stop.is_set() or getattr(ex, "_broken", False):
            return False
        return all(p.is_alive() for p in _processes(ex))

    def tasks_running(self) -> int:
        """Tasks taken by a worker and not yet returned (their time limit is running)."""
        with self._lock:
            return sum(t.deadline is not None for t in self._tasks)

    def worker_pids(self) -> list[int]:
        """Process ids of the local workers (empty on Dask)."""
        with self._lock:
            ex = self._executor
        return [p.pid for p in _processes(ex)] if ex is not None else []

    # tasks -----------------------------------------------------------------------------------------------------
    def submit(self, fn: Callable[..., Any], *args: Any, timeout: float) -> Task:
        """Run ``fn(*args)`` in a worker with a time limit [s]; raises :class:`PoolUnavailable`."""
        for _ in range(SUBMIT_TRIES):
            with self._ready:
                self._ready.wait_for(lambda: self._executor is not None or self._stop.is_set(), REBUILD_WAIT)
                ex = self._executor
            if self._stop.is_set():
                raise PoolUnavailable("the service is stopping")
            if ex is None:
                break
            try:
                fut = ex.submit(fn, *args)
            except (BrokenProcessPool, RuntimeError):
                self._rebuild(ex)
                continue
            task = Task(fut, ex, timeout, self.clock())
            with self._lock:
                self._tasks.add(task)
            fut.add_done_callback(partial(self._finished, task))
            return task
        raise PoolUnavailable("the worker pool could not be started")

    def _finished(self, task: Task, fut: Future[Any]) -> None:
        with self._lock:
            self._tasks.discard(task)
            task.collateral = task.executor in self._killed and not task.timed_out
        task.settle()
        if not fut.cancelled() and isinstance(fut.exception(), BrokenProcessPool):
            # the rebuild waits for fresh workers: not on the thread that delivers futures
            threading.Thread(target=self._rebuild, args=(task.executor,), daemon=True).start()

    def _new_executor(self) -> Executor:
        """An executor whose workers are spawned and initialised, so task clocks measure only the task."""
        ex = self.factory(self.workers, self.database_url)
        try:
            wait([ex.submit(os.getpid) for _ in range(self.workers)], timeout=120)
        except Exception:  # a pool that cannot start shows up as broken on first use
            log.exception("worker pool warm-up failed")
        return ex

    def _rebuild(self, broken: Executor) -> None:
        """Replace ``broken`` (once, whoever notices first)."""
        with self._lock:
            if self._executor is not broken or self._stop.is_set():
                return
            self._executor = None
        try:
            fresh = self._new_executor()
        except Exception:
            log.exception("could not create a worker pool")
            with self._lock:
                self._executor = broken  # submissions keep failing and give up after SUBMIT_TRIES
                self._ready.notify_all()
            return
        with self._lock:
            stopped = self._stop.is_set()
            if not stopped:
                self._executor = fresh
                self.rebuilds += 1
                self._ready.notify_all()
        if stopped:
            _kill_workers(fresh)
            fresh.shutdown(wait=False, cancel_futures=True)
            return
        log.warning("worker pool rebuilt (%d)", self.rebuilds)
        broken.shutdown(wait=False, cancel_futures=True)

    def _watch(self) -> None:
        while not self._stop.wait(self.tick):
            now = self.clock()
            with self._lock:
                for t in self._tasks:
                    if t.deadline is None and t.future.running():
                        t.deadline = now + t.timeout
                late = [t for t in self._tasks if t.deadline is not None and now > t.deadline and not t.done()]
                for t in late:
                    t.timed_out = True
                    if _processes(t.executor):
                        self._killed.add(t.executor)
            for t in late:
                t.settle()  # a Dask task cannot be killed: it runs on and its result is dropped
                _kill_workers(t.executor)
