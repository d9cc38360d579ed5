# SPDX-License-Identifier: BSD-3-Clause
"""Better answers to common request mistakes: malformed JSON (line, column), a body that is not JSON, and the
valid names and closest match of an unknown field (found by walking the route's pydantic body model)."""

from __future__ import annotations

import difflib
import types
import typing
from typing import Any

from pydantic import BaseModel
from starlette.requests import Request

JSON_MEDIA = "application/json"
NOT_A_BODY = ("model_attributes_type", "dict_type", "model_type")


def line_column(doc: str | bytes, pos: int) -> tuple[int, int]:
    """1-based line and column of character offset ``pos`` in ``doc``."""
    text = doc.decode("utf-8", "replace") if isinstance(doc, bytes) else doc
    before = text[:pos]
    line = before.count("\n") + 1
    return line, pos - (before.rfind("\n") + 1) + 1


def is_json(request: Request) -> bool:
    """Whether the request declares a JSON body (application/json or a +json type)."""
    media = request.headers.get("content-type", "").split(";")[0].strip().lower()
    return media == JSON_MEDIA or (media.startswith("application/") and media.endswith("+json"))


def _members(annotation: Any) -> list[Any]:
    """The types an annotation admits (Optional, unions and Annotated unwrapped)."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _members(typing.get_args(annotation)[0])
    if origin is typing.Union or origin is types.UnionType:
        return [m for a in typing.get_args(annotation) for m in _members(a)]
    return [annotation]


def _step(annotation: Any, key: str | int) -> list[Any]:
    """The types found one location step below ``annotation``."""
    out: list[Any] = []
    for m in _members(annotation):
        origin = typing.get_origin(m)
        if isinstance(m, type) and issubclass(m, BaseModel):
            if isinstance(key, str) and key in m.model_fields:
                out.append(m.model_fields[key].annotation)
            elif isinstance(key, str):  # a discriminated union's tag: the member whose literal is the key
                law = m.model_fields.get("law")
                if law is not None and key in typing.get_args(law.annotation):
                    out.append(m)
        elif origin in (list, tuple) and isinstance(key, int):
            out += list(typing.get_args(m)[:1])
        elif origin is dict:
            out += list(typing.get_args(m)[1:2])
    return out


def field_choices(model: Any, loc: list[str | int]) -> list[str]:
    """The field names valid where ``loc`` (the location of an unknown field) points."""
    current = [model]
    for key in loc[:-1]:
        current = [t for a in current for t in _step(a, key)]
    names: list[str] = []
    for a in current:
        for m in _members(a):
            if isinstance(m, type) and issubclass(m, BaseModel):
                names += [n for n in m.model_fields if n not in names]
    return names


def body_model(request: Request) -> Any:
    """The pydantic type of the route's JSON body, if it has one."""
    route = request.scope.get("route")
    field = getattr(route, "body_field", None)
    return getattr(getattr(field, "field_info", None), "annotation", None)


def unknown_field_hint(request: Request, loc: list[str | int]) -> dict[str, Any]:
    """The valid names and closest match for an unknown field at ``loc`` (empty when they cannot be found)."""
    model = body_model(request)
    if model is None or not loc:
        return {}
    choices = field_choices(model, loc)
    if not choices:
        return {}
    close = difflib.get_close_matches(str(loc[-1]), choices, n=1, cutoff=0.5)
    hint = f"unknown field {loc[-1]!r}" + (f"; did you mean {close[0]!r}?" if close else "")
    return {"detail": hint, "choices": choices, "closest": close[0] if close else None}
