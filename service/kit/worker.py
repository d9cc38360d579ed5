# SPDX-License-Identifier: BSD-3-Clause
"""State of a worker process: its own database engine, and the numerics warmed up once."""

from __future__ import annotations

import gc
import importlib
import signal
import threading

from sqlalchemy.orm import Session, sessionmaker

from .db import make_engine, make_sessionmaker

_sessions: sessionmaker[Session] | None = None
_url: str | None = None


def init_worker(database_url: str, warm_up: str | None = None) -> None:
    """Worker start: ignore Ctrl-C (the server stops the pool), open an engine, run ``warm_up`` ("module:function")
    and then freeze every object made so far out of the garbage collector's generations."""
    global _sessions, _url
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if _sessions is not None and _url == database_url:
        return  # a Dask worker initialised by an earlier pool keeps its engine
    _sessions, _url = make_sessionmaker(make_engine(database_url)), database_url
    if warm_up:
        module, name = warm_up.split(":")
        getattr(importlib.import_module(module), name)()
        # the imports and the warm-up stay out of every later collection: a full one over them took 0.13-0.15 s
        gc.freeze()


def sessions() -> sessionmaker[Session]:
    """The worker's session factory (after :func:`init_worker`)."""
    assert _sessions is not None, "worker not initialised"
    return _sessions
