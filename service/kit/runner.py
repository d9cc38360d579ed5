# SPDX-License-Identifier: BSD-3-Clause
"""The one job runner: simulations, calibrations and studies share its queue, retry and time-limit policy,
recovery at start and cancel path. The job row is the source of truth; the runner only keeps it moving.

A job's body runs in a thread of its kind (at most ``slots`` at once) and does its numerics as tasks in the
:class:`~service.kit.pool.WorkerPool`. The policy, the same for every kind:

- a task past the kind's time limit fails the job (``job-timeout``); its pool is killed and rebuilt, and the jobs
  whose tasks died with it are queued again without charge;
- a worker that dies charges an attempt: the job is queued again (it resumes from what it stored) until it has
  used ``attempts``, then fails (``worker-crashed``);
- at start, jobs left unfinished are queued again; one that already used every attempt fails (``interrupted``);
- a cancel is a state change in the database plus a flag the body polls (:meth:`JobContext.cancelled`).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from . import jobs
from .db import session_scope, utcnow
from .pool import PoolUnavailable, Task, TaskTimeout, WorkerLost, WorkerPool
from .problems import TYPE_BASE

log = logging.getLogger(__name__)
FailHook = Callable[[Session, str, dict[str, Any], datetime], None]
CLAIM_TRIES = (0.2, 0.5, 1.0)  # s between attempts to claim a job while the database does not answer


class JobFailed(Exception):
    """Raised by a body: the job fails with this problem (``type`` is ``TYPE_BASE + code``)."""

    def __init__(self, code: str, title: str, detail: str, *, status: int = 500) -> None:
        super().__init__(detail)
        self.problem = {"type": TYPE_BASE + code, "title": title, "status": status, "detail": detail}


@dataclass(frozen=True)
class JobKind:
    """What the runner needs to know about one kind of job."""

    name: str
    table: jobs.JobTable
    body: Callable[[JobContext], None]
    timeout: float  # per task [s]
    attempts: int  # claims before a job whose worker keeps dying fails
    slots: int  # bodies of this kind running at once
    fail: FailHook | None = None  # how a failure is stored (default: jobs.mark_failed)


class JobContext:
    """What a job's body sees: its id, the prepared input if the submitter had one, the pool, the cancel flag."""

    def __init__(self, runner: JobRunner, kind: JobKind, job_id: str, payload: Any, cancelled: bool) -> None:
        self.runner, self.kind, self.job_id, self.payload = runner, kind, job_id, payload
        self._cancelled = cancelled

    @property
    def sessions(self) -> sessionmaker[Session]:
        """The server's session factory."""
        return self.runner.sessions

    def submit(self, fn: Callable[..., Any], *args: Any) -> Task:
        """Start ``fn(*args)`` in a worker under the kind's time limit."""
        return self.runner.pool.submit(fn, *args, timeout=self.kind.timeout)

    def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` in a worker; the pool's failures propagate to the runner's policy."""
        return self.submit(fn, *args).result()

    def cancelled(self) -> bool:
        """Whether the job was cancelled: the body winds up at its next step."""
        return self._cancelled or self.runner.cancel_requested(self.job_id)

    def submit_job(self, kind: str, job_id: str, payload: Any = None) -> None:
        """Queue another job (e.g. a study's kept rows as simulations)."""
        self.runner.submit(kind, job_id, payload)


class JobRunner:
    """Queues committed job rows per kind, runs their bodies and applies the failure policy above."""

    def __init__(self, sessions: sessionmaker[Session], pool: WorkerPool, kinds: Sequence[JobKind]) -> None:
        self.sessions, self.pool = sessions, pool
        self.kinds = {k.name: k for k in kinds}
        self._threads = {
            k.name: ThreadPoolExecutor(max_workers=k.slots, thread_name_prefix=f"job-{k.name}") for k in kinds
        }
        self._events: dict[str, threading.Event] = {}  # one per job queued or running here
        self._watchers: dict[str, list[Callable[[], None]]] = {}  # callbacks of waiting requests
        self._cancels: set[str] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()

    # lifecycle -------------------------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the pool, then queue the jobs a stopped service left unfinished (failing those out of attempts)."""
        self.pool.start()
        recovered = 0
        for kind in self.kinds.values():
            with session_scope(self.sessions) as s:
                rows = jobs.unfinished(session=s, table=kind.table)
            for job_id, attempts in rows:
                if attempts >= kind.attempts:
                    self._fail(
                        kind,
                        job_id,
                        "interrupted",
                        "Job interrupted",
                        f"the service stopped while this job was running, {attempts} times",
                    )
                else:
                    self.submit(kind.name, job_id)
            recovered += len(rows)
        if recovered:
            log.info("recovered %d unfinished jobs", recovered)

    @property
    def stopping(self) -> bool:
        """Whether :meth:`shutdown` has begun."""
        return self._stop.is_set()

    def shutdown(self) -> None:
        """Stop: queued jobs stay queued and running ones are put back, for the next start to pick up."""
        self._stop.set()
        for ex in self._threads.values():
            ex.shutdown(wait=False, cancel_futures=True)
        self.pool.shutdown()
        for ex in self._threads.values():
            ex.shutdown(wait=True)

    def alive(self) -> bool:
        """Whether jobs can run."""
        return not self.stopping and self.pool.alive()

    # submitting, waiting, cancelling ---------------------------------------------------------------------------
    def submit(self, kind: str, job_id: str, payload: Any = None) -> None:
        """Queue a committed job row (once: a job already queued or running here is left); ``payload`` is its input
        already prepared by the submitter, if any."""
        with self._lock:
            if job_id in self._events:
                return
            self._events[job_id] = threading.Event()
        self._enqueue(self.kinds[kind], job_id, payload)

    def _enqueue(self, kind: JobKind, job_id: str, payload: Any) -> None:
        try:
            self._threads[kind.name].submit(self._run, kind, job_id, payload)
        except RuntimeError:  # shutting down: the row stays queued for the next start
            self._done(job_id)

    def wait(self, job_id: str, timeout: float) -> bool:
        """Block until the job has finished here or ``timeout`` seconds pass (True at once if it is not queued)."""
        with self._lock:
            ev = self._events.get(job_id)
        return True if ev is None else ev.wait(timeout)

    async def wait_async(self, job_id: str, timeout: float) -> bool:
        """:meth:`wait` for a request handler: it awaits on the event loop and holds no thread while it waits."""
        loop = asyncio.get_running_loop()
        done: asyncio.Future[bool] = loop.create_future()

        def settle() -> None:
            if not done.done():
                done.set_result(True)

        def wake() -> None:
            loop.call_soon_threadsafe(settle)

        with self._lock:
            if job_id not in self._events:
                return True
            self._watchers.setdefault(job_id, []).append(wake)
        try:
            return await asyncio.wait_for(done, timeout)
        except TimeoutError:
            return False
        finally:
            with self._lock:
                waiting = self._watchers.get(job_id, [])
                if wake in waiting:
                    waiting.remove(wake)

    def cancel(self, kind: str, job_id: str) -> None:
        """Have the body wind up (the caller has already recorded the cancel in the job row); a job not queued here
        is queued, so that its body winds it up."""
        with self._lock:
            here = job_id in self._events
            if here:
                self._cancels.add(job_id)
        if not here:
            self.submit(kind, job_id)

    def cancel_requested(self, job_id: str) -> bool:
        """Whether :meth:`cancel` was called for a job still here."""
        with self._lock:
            return job_id in self._cancels

    # running ---------------------------------------------------------------------------------------------------
    def _run(self, kind: JobKind, job_id: str, payload: Any) -> None:
        again = False
        try:
            state = self._claim(kind, job_id)
            if state is not None:
                again = self._body(kind, job_id, payload, state)
        except Exception:  # bookkeeping against the database failed: the row is recovered at the next start
            log.exception("job %s %s could not be run", kind.name, job_id)
        finally:
            if again:
                self._enqueue(kind, job_id, None)  # waiters keep waiting for the retry
            else:
                self._done(job_id)

    def _claim(self, kind: JobKind, job_id: str) -> jobs.JobState | None:
        for pause in (*CLAIM_TRIES, None):
            try:
                with session_scope(self.sessions) as s:
                    return jobs.claim(session=s, table=kind.table, job_id=job_id, now=utcnow())
            except Exception:
                if pause is None or self.stopping:
                    raise
                time.sleep(pause)
        return None  # pragma: no cover - the loop returns or raises

    def _body(self, kind: JobKind, job_id: str, payload: Any, state: jobs.JobState) -> bool:
        """Run the body; True when the job goes back in the queue."""
        ctx = JobContext(self, kind, job_id, payload, cancelled=state == jobs.JobState.cancelled)
        try:
            kind.body(ctx)
        except JobFailed as exc:
            self._store_failure(kind, job_id, exc.problem)
        except TaskTimeout:
            self._fail(kind, job_id, "job-timeout", "Job timed out", f"the job exceeded its {kind.timeout:g} s limit")
        except WorkerLost as exc:
            return self._lost(kind, job_id, exc.collateral)
        except PoolUnavailable:
            if not self.stopping:
                self._fail(
                    kind, job_id, "pool-unavailable", "Worker pool unavailable", "the worker pool could not be started"
                )
        except Exception as exc:
            if self.stopping:
                return False  # interrupted by the shutdown: recovered at the next start
            log.exception("job %s %s failed", kind.name, job_id)
            self._fail(kind, job_id, "internal", "Internal error", f"{type(exc).__name__}: {exc}")
        return False

    def _lost(self, kind: JobKind, job_id: str, collateral: bool) -> bool:
        """A worker died under the job: queue it again, charged unless it died for another task or a shutdown."""
        now = utcnow()
        with session_scope(self.sessions) as s:
            if collateral or self.stopping:
                jobs.unclaim(session=s, table=kind.table, job_id=job_id, now=now, message="retrying")
                return not self.stopping
            used = jobs.attempts_of(session=s, table=kind.table, job_id=job_id)
            if used is None:
                return False
            if used < kind.attempts:
                jobs.requeue(session=s, table=kind.table, job_id=job_id, now=now, message="worker died; retrying")
                return True
        self._fail(
            kind,
            job_id,
            "worker-crashed",
            "Worker crashed",
            f"the worker process died {used} times while running this job",
        )
        return False

    def _fail(self, kind: JobKind, job_id: str, code: str, title: str, detail: str) -> None:
        self._store_failure(kind, job_id, {"type": TYPE_BASE + code, "title": title, "status": 500, "detail": detail})

    def _store_failure(self, kind: JobKind, job_id: str, problem: dict[str, Any]) -> None:
        with session_scope(self.sessions) as s:
            if kind.fail is not None:
                kind.fail(s, job_id, problem, utcnow())
            else:
                jobs.mark_failed(session=s, table=kind.table, job_id=job_id, problem=problem, now=utcnow())

    def _done(self, job_id: str) -> None:
        with self._lock:
            ev = self._events.pop(job_id, None)
            self._cancels.discard(job_id)
            watchers = self._watchers.pop(job_id, [])
        if ev is not None:
            ev.set()
        for wake in watchers:
            wake()
