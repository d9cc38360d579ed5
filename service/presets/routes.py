# SPDX-License-Identifier: BSD-3-Clause
"""Preset routes: the named scenarios."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path

from ..kit.problems import PROBLEMS, NotFound
from .catalog import PRESETS
from .schemas import Preset

router = APIRouter(prefix="/v1/presets", tags=["presets"])


@router.get("", response_model=list[Preset])
def list_presets() -> list[Preset]:
    """Named scenarios with every field filled in."""
    return list(PRESETS.values())


@router.get("/{name}", response_model=Preset, responses=PROBLEMS)
def get_preset(name: Annotated[str, Path(max_length=100)]) -> Preset:
    """One named scenario."""
    if name not in PRESETS:
        raise NotFound(f"no preset {name!r}")
    return PRESETS[name]
