# SPDX-License-Identifier: BSD-3-Clause
"""Application factory and lifespan: the database (schema checked or migrated), the worker pool, the job runner."""

from __future__ import annotations

import logging
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from functools import partial
from typing import Any

from fastapi import FastAPI

from .analysis import routes as analysis
from .calibrations import routes as calibrations
from .calibrations import service as calibration_jobs
from .health import routes as health
from .kit.db import Checkpointer, make_engine, make_sessionmaker
from .kit.http import BodyLimit, StartupRefusal
from .kit.migrations import SchemaOutdated, prepare_schema
from .kit.pool import Clock, ExecutorFactory, WorkerPool, dask_pool, process_pool
from .kit.problems import FastJSON, add_exception_handlers
from .kit.runner import JobRunner
from .kit.settings import Settings, get_settings
from .presets import routes as presets
from .pulses import routes as pulses
from .simulations import routes as simulations
from .simulations import service as simulation_jobs
from .studies import driver as study_jobs
from .studies import routes as studies
from .views import docs, pages
from .views import routes as plots

log = logging.getLogger(__name__)
WARM_UP = "service.simulations.worker:warm_up"


def _executor_factory(settings: Settings) -> ExecutorFactory:
    if settings.dask_scheduler:
        return dask_pool(settings.dask_scheduler, WARM_UP)
    return partial(process_pool, warm_up=WARM_UP)


def create_app(
    settings: Settings | None = None, *, executor_factory: ExecutorFactory | None = None, clock: Clock | None = None
) -> FastAPI:
    """Build the ASGI app; the engine, the pool and the runner are created in the lifespan.

    ``executor_factory`` replaces the process pool (tests, a Dask client); ``clock`` the pool's clock of time limits.
    """
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = make_engine(settings.database_url)
        try:
            prepare_schema(settings, engine)
        except SchemaOutdated as exc:
            app.state.refusal = f"crashlpm refuses to start: {exc}"
            engine.dispose()
            raise
        sessions = make_sessionmaker(engine)
        pool = WorkerPool(
            executor_factory or _executor_factory(settings),
            workers=settings.workers,
            database_url=settings.database_url,
            clock=clock or time.monotonic,
        )
        runner = JobRunner(
            sessions,
            pool,
            [simulation_jobs.job_kind(settings), calibration_jobs.job_kind(settings), study_jobs.job_kind(settings)],
        )
        app.state.settings, app.state.engine, app.state.sessions, app.state.runner = settings, engine, sessions, runner
        checkpointer = Checkpointer(engine)
        checkpointer.start()
        runner.start()
        try:
            yield
        finally:
            runner.shutdown()
            checkpointer.stop()
            engine.dispose()

    app = FastAPI(
        default_response_class=FastJSON,
        title="crashlpm",
        version="0.1.0",
        summary="Exact lumped-parameter vehicle crash simulations over HTTP",
        description="Post a crash scenario (SI units), get time histories, peak and energy metrics. The solver is "
        "exact for linear lumped models; see docs/model.md for the model and the paper's typos.",
        lifespan=lifespan,
        docs_url=None,  # served from the service's own assets by views.docs, not from a CDN
        redoc_url=None,
        # no OpenTelemetry exporter is configured: its spans per operation cost a third of a request
        telemetry={"tracing": False, "metrics": False, "logs": False, "operation_spans": False},
    )
    add_exception_handlers(app)
    for module in (simulations, pulses, calibrations, studies, presets, analysis, health, plots, docs, pages):
        app.include_router(module.router)
    docs.mount_static(app)
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(StartupRefusal)
    return app


def __getattr__(name: str) -> Any:
    # ``service.main:app`` is built on first access, not at import time
    if name == "app":
        app = create_app()
        globals()["app"] = app
        return app
    raise AttributeError(name)
