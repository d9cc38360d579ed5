# SPDX-License-Identifier: BSD-3-Clause
"""RFC 9457 problem documents: the domain errors, their schema, and the handlers that render every error."""

from __future__ import annotations

import difflib
import logging
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from . import mistakes

log = logging.getLogger(__name__)
PROBLEM = "application/problem+json"
TYPE_BASE = "https://crashlpm.dev/problems/"


class Problem(BaseModel):
    """RFC 9457 problem details."""

    model_config = ConfigDict(extra="allow")

    type: str = Field("about:blank", description="URI identifying the problem type")
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[dict[str, Any]] | None = Field(None, description="Per-field errors with a JSON pointer")


#: the ``responses=`` of a route: its problem documents in the OpenAPI description
PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}}
    for code in (400, 404, 409, 413, 415, 422, 503)
}


class FastJSON(JSONResponse):
    """JSON via orjson (numpy arrays and shortest round-trip floats)."""

    def render(self, content: Any) -> bytes:
        return orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY)


class ProblemError(Exception):
    """A domain error rendered as a problem document."""

    status = 400
    type = "about:blank"
    title = "Bad request"

    def __init__(self, detail: str | None = None, *, errors: list[dict[str, Any]] | None = None, **extra: Any) -> None:
        super().__init__(detail or self.title)
        self.detail = detail
        self.errors = errors
        self.extra = extra

    def to_problem(self, instance: str | None = None) -> dict[str, Any]:
        body: dict[str, Any] = {"type": self.type, "title": self.title, "status": self.status}
        if self.detail:
            body["detail"] = self.detail
        if instance:
            body["instance"] = instance
        if self.errors:
            body["errors"] = self.errors
        body.update(self.extra)
        return body


class NotFound(ProblemError):
    status, type, title = 404, TYPE_BASE + "not-found", "Not found"


class InvalidScenario(ProblemError):
    status, type, title = 422, TYPE_BASE + "invalid-request", "Invalid request"


class IdempotencyConflict(ProblemError):
    status, type, title = 422, TYPE_BASE + "idempotency-key-reused", "Idempotency key reused with another body"


class PayloadTooLarge(ProblemError):
    status, type, title = 413, TYPE_BASE + "payload-too-large", "Request body too large"


class UnsupportedMedia(ProblemError):
    status, type, title = 415, "about:blank", "Unsupported media type"


class NotReady(ProblemError):
    status, type, title = 409, TYPE_BASE + "not-ready", "Simulation has no results yet"


class Conflict(ProblemError):
    status, type, title = 409, TYPE_BASE + "conflict", "Conflict with the resource's state"


class Unavailable(ProblemError):
    status, type, title = 503, TYPE_BASE + "unavailable", "Service unavailable"


def problem_response(body: dict[str, Any], headers: dict[str, str] | None = None) -> JSONResponse:
    """A problem document with its media type."""
    return FastJSON(body, status_code=int(body["status"]), media_type=PROBLEM, headers=headers)


def pointer(loc: tuple[Any, ...] | list[Any]) -> str:
    """JSON pointer of a pydantic error location (the leading 'body'/'query' is kept apart)."""
    parts = [str(p).replace("~", "~0").replace("/", "~1") for p in loc]
    return "/" + "/".join(parts)


def _validation_errors(exc: RequestValidationError, request: Request) -> list[dict[str, Any]]:
    out = []
    for err in exc.errors():
        loc = list(err.get("loc", ()))
        source = loc.pop(0) if loc and loc[0] in ("body", "query", "path", "header") else "body"
        one = {
            "source": source,
            "pointer": pointer(loc),
            "field": ".".join(map(str, loc)) or source,
            "detail": err.get("msg", "invalid"),
            "code": err.get("type", "invalid"),
        }
        if one["code"] == "extra_forbidden" and source == "body":
            one.update(mistakes.unknown_field_hint(request, loc))
        out.append(one)
    return out


def _malformed(exc: RequestValidationError, request: Request) -> JSONResponse | None:
    """400 for a body that does not parse (line, column, reason); 415 for a body that is not JSON at all."""
    errors = exc.errors()
    first = errors[0] if errors else {}
    if first.get("type") == "json_invalid":
        at = tuple(first.get("loc", ()))
        pos = at[-1] if at and isinstance(at[-1], int) else 0
        line, column = mistakes.line_column(exc.body or "", pos)
        reason = (first.get("ctx") or {}).get("error", "invalid JSON")
        return problem_response(
            {
                "type": TYPE_BASE + "malformed-json",
                "title": "Malformed JSON",
                "status": 400,
                "detail": f"the body is not valid JSON: {reason} at line {line}, column {column}",
                "instance": str(request.url.path),
                "line": line,
                "column": column,
                "reason": reason,
            }
        )
    body_level = [e for e in errors if tuple(e.get("loc", ())) == ("body",) and e.get("type") in mistakes.NOT_A_BODY]
    if body_level and not mistakes.is_json(request):
        given = request.headers.get("content-type") or "none"
        return problem_response(
            {
                "type": TYPE_BASE + "unsupported-media-type",
                "title": "Unsupported media type",
                "status": 415,
                "detail": f"send the body as {mistakes.JSON_MEDIA} (content-type: {given})",
                "instance": str(request.url.path),
                "accepted": [mistakes.JSON_MEDIA],
            },
            headers={"Accept-Post": mistakes.JSON_MEDIA},
        )
    return None


def add_exception_handlers(app: FastAPI) -> None:
    """Render every error as ``application/problem+json``."""

    @app.exception_handler(ProblemError)
    async def _problem(request: Request, exc: ProblemError) -> JSONResponse:
        return problem_response(exc.to_problem(str(request.url.path)))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        malformed = _malformed(exc, request)
        if malformed is not None:
            return malformed
        errors = _validation_errors(exc, request)
        fields = ", ".join(e["field"] for e in errors[:5])
        return problem_response(
            {
                "type": TYPE_BASE + "invalid-request",
                "title": "Invalid request",
                "status": 422,
                "detail": f"invalid field(s): {fields}",
                "instance": str(request.url.path),
                "errors": errors,
            }
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        titles = {
            404: "Not found",
            405: "Method not allowed",
            406: "Not acceptable",
            413: "Request body too large",
            415: "Unsupported media type",
        }
        return problem_response(
            {
                "type": "about:blank",
                "title": titles.get(exc.status_code, "Error"),
                "status": exc.status_code,
                "detail": str(exc.detail),
                "instance": str(request.url.path),
            },
            headers=getattr(exc, "headers", None),
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s", request.url.path)
        return problem_response(
            {
                "type": TYPE_BASE + "internal",
                "title": "Internal error",
                "status": 500,
                "detail": "unexpected error; it has been logged",
                "instance": str(request.url.path),
            }
        )


def field_problem(pointer: str, detail: str, code: str, **extra: Any) -> InvalidScenario:
    """A 422 naming one field of the request body (``extra`` adds members such as ``closest`` and ``choices``)."""
    field = pointer.strip("/").replace("/", ".")
    return InvalidScenario(
        detail,
        errors=[{"source": "body", "pointer": pointer, "field": field, "detail": detail, "code": code, **extra}],
    )


def unknown_choice(
    given: str, choices: list[str], *, what: str, pointer: str, source: str = "query", code: str | None = None
) -> InvalidScenario:
    """A 422 for a name that is not one of ``choices``: it lists them and names the closest match."""
    close = difflib.get_close_matches(given, choices, n=1, cutoff=0.4)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    shown = choices if len(choices) <= 60 else [*choices[:60], f"... ({len(choices) - 60} more)"]
    return InvalidScenario(
        f"unknown {what} {given!r}{hint}",
        errors=[
            {
                "source": source,
                "pointer": pointer,
                "field": pointer.strip("/").replace("/", ".") or source,
                "detail": f"unknown {what} {given!r}{hint}",
                "code": code or f"unknown_{what.replace(' ', '_')}",
                "choices": shown,
                "closest": close[0] if close else None,
            }
        ],
    )
