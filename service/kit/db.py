# SPDX-License-Identifier: BSD-3-Clause
"""Engine, sessions, the declarative base with a naming convention, and UTC timestamps."""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from typing import Any

import orjson
from sqlalchemy import MetaData, create_engine, event
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker

log = logging.getLogger(__name__)
NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    """The current time, aware, in UTC."""
    return datetime.now(UTC)


def as_utc(dt: datetime | None) -> datetime | None:
    """An aware UTC datetime (SQLite returns stored UTC timestamps naive)."""
    if dt is None:
        return None
    return dt.replace(tzinfo=UTC) if dt.tzinfo is None else dt.astimezone(UTC)


class Base(DeclarativeBase):
    """Declarative base of every table."""

    metadata = MetaData(naming_convention=NAMING)


WAL_PAGES = 4096  # SQLite's own checkpoint as a backstop, at 16 MB of WAL; the app checkpoints in the background


def _json(value: Any) -> str:
    return orjson.dumps(value).decode()


def make_engine(url: str, **kwargs: Any) -> Engine:
    """An engine for ``url``; SQLite files get WAL mode, a busy timeout and their folder created.

    JSON columns go through orjson (a tenth of the time of ``json``; NaN is stored as null, as the API shows it).
    """
    kwargs = {"json_serializer": _json, "json_deserializer": orjson.loads, **kwargs}
    if url.startswith("sqlite"):
        db = make_url(url).database
        if db and db != ":memory:":
            os.makedirs(os.path.dirname(os.path.abspath(db)), exist_ok=True)
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30}, **kwargs)

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_conn: Any, _rec: Any) -> None:
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.execute(f"PRAGMA wal_autocheckpoint={WAL_PAGES}")
            cur.close()

        return engine
    return create_engine(url, pool_size=10, max_overflow=20, pool_pre_ping=True, **kwargs)


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded attributes after commit."""
    return sessionmaker(engine, expire_on_commit=False)


@contextmanager
def session_scope(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A unit of work outside a request: commit on success, roll back on error."""
    session = factory()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


class Checkpointer:
    """Copies SQLite's write-ahead log into the database every ``period`` seconds, in a thread of its own, so that
    no commit of a request or a worker pays for it (a passive checkpoint: it never waits for a reader)."""

    def __init__(self, engine: Engine, period: float = 1.0) -> None:
        self.engine, self.period = engine, period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="crashlpm-checkpoint", daemon=True)

    def start(self) -> None:
        """Start checkpointing (SQLite only; a no-op elsewhere)."""
        if self.engine.dialect.name == "sqlite":
            self._thread.start()

    def stop(self) -> None:
        """Stop, after a last checkpoint."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    def _run(self) -> None:
        while True:
            stopping = self._stop.wait(self.period)
            try:
                with self.engine.connect() as conn:
                    conn.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)")
            except Exception:  # a busy or unreachable database: the next round tries again
                log.debug("checkpoint failed", exc_info=True)
            if stopping:
                return
