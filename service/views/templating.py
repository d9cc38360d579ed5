# SPDX-License-Identifier: BSD-3-Clause
"""The Jinja2 environment of the report pages (autoescaped HTML templates beside this module)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi.responses import HTMLResponse
from jinja2 import Environment, FileSystemLoader, select_autoescape

TEMPLATES = Path(__file__).parent / "templates"
ENV = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(["html"]), auto_reload=False)


def number(value: Any, digits: int = 5) -> str:
    """A number for a table cell: ``digits`` significant digits; anything else as text."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return "" if value is None else str(value)
    return f"{value:.{digits}g}"


ENV.filters["number"] = number


def render(template: str, status: int = 200, **context: Any) -> HTMLResponse:
    """A rendered page."""
    return HTMLResponse(ENV.get_template(template).render(**context), status_code=status)
