"""Presets, modal analysis and health routes."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Path, Request
from sqlalchemy import text

from solver import CAMRY_10146, barrier_four_mass, camry_sdof

from ..errors import InvalidScenario, NotFound, Unavailable
from ..schemas import PAPER_EXAMPLE, ModalResponse, Preset, Problem, Scenario
from ..simulation import barrier_scenario, modal_of

router = APIRouter()
PRESETS = {
    "paper-2026": Preset(
        name="paper-2026",
        description="Four-mass model of the 2026 Evergreen paper: Table 1, 72 kN half-sine over 0.2 s, zero initial "
                    "conditions, 2 s at 1 ms (corrected equations; see docs/model.md)",
        scenario=Scenario(name="paper-2026")),
    "camry-2018-sdof": Preset(
        name="camry-2018-sdof",
        description="One-mass elastic-plastic model of the 1719 kg 2018 Toyota Camry of NHTSA test 10146 "
                    "(56 km/h full frontal rigid barrier): loading stiffness from the measured dynamic crush, "
                    "unloading stiffness from the measured rebound (docs/model.md)",
        scenario=barrier_scenario("camry-2018-sdof", camry_sdof(), CAMRY_10146["speed"], 0.2, 1e-4)),
    "barrier-four-mass": Preset(
        name="barrier-four-mass",
        description="The paper's topology as a free vehicle (no ground springs) hitting a rigid wall at 15.6 m/s: "
                    "bumper contact, crash boxes and rails as crush elements (docs/model.md)",
        scenario=barrier_scenario("barrier-four-mass", barrier_four_mass(), 15.6, 0.15, 1e-4)),
}
PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}} for code in (404, 422, 503)}


@router.get("/v1/presets", response_model=list[Preset], tags=["presets"])
def list_presets() -> list[Preset]:
    """Named scenarios with every field filled in."""
    return list(PRESETS.values())


@router.get("/v1/presets/{name}", response_model=Preset, tags=["presets"], responses=PROBLEMS)
def get_preset(name: Annotated[str, Path(max_length=100)]) -> Preset:
    """One named scenario."""
    if name not in PRESETS:
        raise NotFound(f"no preset {name!r}")
    return PRESETS[name]


@router.post("/v1/analysis/modal", response_model=ModalResponse, tags=["analysis"], responses=PROBLEMS)
def modal(scenario: Annotated[Scenario | None, Body(openapi_examples={"paper": {"value": PAPER_EXAMPLE}})] = None
          ) -> ModalResponse:
    """Natural frequencies, damping ratios and mode shapes of a scenario's model (no simulation)."""
    try:
        return ModalResponse.model_validate(modal_of(scenario or Scenario()))
    except ValueError as exc:
        raise InvalidScenario(str(exc)) from exc


@router.get("/healthz", tags=["health"])
def healthz() -> dict[str, str]:
    """The process is up."""
    return {"status": "ok"}


@router.get("/readyz", tags=["health"], responses=PROBLEMS)
def readyz(request: Request) -> dict[str, Any]:
    """Database reachable, migrations at head, worker pool alive."""
    from alembic.runtime.migration import MigrationContext

    from ..migrate import head_revision

    state = request.app.state
    try:
        with state.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
            current = MigrationContext.configure(conn).get_current_revision()
    except Exception as exc:
        raise Unavailable(f"database unreachable: {type(exc).__name__}") from exc
    head = head_revision()
    if current != head:
        raise Unavailable(f"database at migration {current}, code expects {head}")
    if not state.jobs.alive():
        raise Unavailable("worker pool is not alive")
    return {"status": "ready", "migration": current, "workers": state.settings.workers}
