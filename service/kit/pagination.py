# SPDX-License-Identifier: BSD-3-Clause
"""AIP-158 paging: opaque signed page tokens, keyset cursors over (created_at, id), page sizes."""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import Select, and_, or_

from .db import as_utc
from .problems import InvalidScenario
from .settings import Settings


def sign(payload: bytes, secret: str) -> str:
    """The HMAC of a page token's payload."""
    return hmac.new(secret.encode(), payload, hashlib.sha256).hexdigest()[:24]


def invalid_token(what: str) -> InvalidScenario:
    """The 422 for a page token that was tampered with or belongs elsewhere."""
    return InvalidScenario(
        f"page_token is not valid for this {what}",
        errors=[
            {
                "source": "query",
                "pointer": "/page_token",
                "field": "page_token",
                "detail": "invalid page token",
                "code": "invalid_page_token",
            }
        ],
    )


def seal(value: object, secret: str) -> str:
    """An opaque, signed token carrying a JSON value."""
    payload = json.dumps(value).encode()
    return base64.urlsafe_b64encode(payload).decode().rstrip("=") + "." + sign(payload, secret)


def unseal(token: str, secret: str, what: str) -> Any:
    """The JSON value of a token made by :func:`seal`; a 422 naming ``page_token`` if it was not."""
    try:
        body, sig = token.rsplit(".", 1)
        payload = base64.urlsafe_b64decode(body + "=" * (-len(body) % 4))
        if hmac.compare_digest(sig, sign(payload, secret)):
            return json.loads(payload)
    except (ValueError, TypeError) as exc:
        raise invalid_token(what) from exc
    raise invalid_token(what)


def encode_cursor(row: Any, filters: str, secret: str) -> str:
    """The token that resumes a newest-first listing after ``row`` (any row with ``created_at`` and ``id``)."""
    created = as_utc(row.created_at)
    assert created is not None
    return seal([created.isoformat(), row.id, filters], secret)


def decode_cursor(token: str, filters: str, secret: str) -> tuple[datetime, str]:
    """The (created_at, id) keyset cursor of a token made for the same ``filters``."""
    value = unseal(token, secret, "query")
    try:
        created, sid, f = value
        if f != filters:
            raise invalid_token("query")
        at = datetime.fromisoformat(created)
    except (ValueError, TypeError) as exc:
        raise invalid_token("query") from exc
    if at.tzinfo is None:
        at = at.replace(tzinfo=UTC)
    return at, str(sid)


def page_cursor(
    settings: Settings, page_size: int, page_token: str, filters: str
) -> tuple[int, tuple[datetime, str] | None]:
    """The page size (default, capped) and the keyset cursor of a list request."""
    size = min(page_size or settings.default_page_size, settings.max_page_size)
    return size, decode_cursor(page_token, filters, settings.page_token_secret) if page_token else None


def next_page_token(rows: list[Any], size: int, filters: str, settings: Settings) -> str:
    """The token after a page fetched with ``limit=size + 1``; empty at the end."""
    return encode_cursor(rows[size - 1], filters, settings.page_token_secret) if len(rows) > size else ""


def newest_first(query: Select[Any], table: Any, cursor: tuple[datetime, str] | None, limit: int) -> Select[Any]:
    """``query`` ordered newest first and resumed after ``cursor`` (keyset paging on (created_at, id))."""
    if cursor is not None:
        at, rid = cursor
        query = query.where(or_(table.created_at < at, and_(table.created_at == at, table.id < rid)))
    return query.order_by(table.created_at.desc(), table.id.desc()).limit(limit)
