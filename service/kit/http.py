# SPDX-License-Identifier: BSD-3-Clause
"""HTTP pieces shared by the routes: long-running-operation responses and the request-body limit."""

from __future__ import annotations

from typing import Any

from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .problems import FastJSON, PayloadTooLarge, problem_response


def operation_response(model: Any, location: str, status: int) -> FastJSON:
    """A long-running operation (AIP-151): its resource, ``Location``, and ``Retry-After`` while not done."""
    headers = {"Location": location}
    if not model.done:
        headers["Retry-After"] = "1"
    return FastJSON(model.model_dump(mode="json"), status_code=status, headers=headers)


class BodyLimit:
    """Refuse request bodies over ``limit`` bytes with a 413 problem (declared or streamed)."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or {}).get(b"content-length")
        too_big = PayloadTooLarge(f"request body exceeds {self.limit} bytes").to_problem(scope.get("path"))
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await problem_response(too_big)(scope, receive, send)
            return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > self.limit:
                    # FastAPI turns other errors raised while reading a body into 400; it re-raises this one
                    raise StarletteHTTPException(413, f"request body exceeds {self.limit} bytes")
            return msg

        await self.app(scope, limited, send)


class StartupRefusal:
    """Report a start-up the app refuses (``app.state.refusal``, e.g. an outdated schema) as its one line, not a
    traceback: the server logs the ``lifespan.startup.failed`` message and exits."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "lifespan":
            await self.app(scope, receive, send)
            return

        async def short(message: Message) -> None:
            refusal = getattr(scope["app"].state, "refusal", None)
            if message["type"] == "lifespan.startup.failed" and refusal:
                message = {**message, "message": refusal}
            await send(message)

        await self.app(scope, receive, short)
