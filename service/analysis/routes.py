# SPDX-License-Identifier: BSD-3-Clause
"""Analysis routes: modal properties of a scenario's model."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body

from ..kit.problems import PROBLEMS, InvalidScenario
from ..simulations.schemas import PAPER_EXAMPLE, Scenario
from .schemas import ModalResponse
from .service import modal_of

router = APIRouter(prefix="/v1/analysis", tags=["analysis"])


@router.post("/modal", response_model=ModalResponse, responses=PROBLEMS)
def modal(
    scenario: Annotated[Scenario | None, Body(openapi_examples={"paper": {"value": PAPER_EXAMPLE}})] = None,
) -> ModalResponse:
    """Natural frequencies, damping ratios and mode shapes of a scenario's model (no simulation)."""
    try:
        return ModalResponse.model_validate(modal_of(scenario or Scenario()))  # type: ignore[call-arg]
    except ValueError as exc:
        raise InvalidScenario(str(exc)) from exc
