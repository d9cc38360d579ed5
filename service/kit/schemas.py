# SPDX-License-Identifier: BSD-3-Clause
"""Base model and error helpers shared by every domain's schemas."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict
from pydantic_core import InitErrorDetails, PydanticCustomError


class Strict(BaseModel):
    """A request model that refuses unknown fields."""

    model_config = ConfigDict(extra="forbid")


def field_error(loc: tuple[str | int, ...], code: str, message: str, value: Any) -> InitErrorDetails:
    """One pydantic error at ``loc`` (raise many at once with ``ValidationError.from_exception_data``)."""
    return InitErrorDetails(type=PydanticCustomError(code, message), loc=loc, input=value)


class Advice(BaseModel):
    """A warning on a result that ran: where it points, what is wrong, what to do about it."""

    code: str
    pointer: str
    message: str
    hint: str | None = None
