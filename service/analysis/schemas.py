# SPDX-License-Identifier: BSD-3-Clause
"""Modal analysis responses."""

from __future__ import annotations

from pydantic import BaseModel, Field


class ModalMode(BaseModel):
    """One undamped mode."""

    frequency_hz: float = Field(description="Undamped natural frequency [Hz]")
    damping_ratio: float = Field(description="Modal damping ratio phi^T C phi / (2 w) [-]")
    shape: dict[str, float] = Field(description="Mass-normalised mode shape per body [kg^-1/2]")


class ModalPole(BaseModel):
    """One eigenvalue of the first-order system."""

    real: float = Field(description="Real part [1/s]")
    imag: float = Field(description="Imaginary part [rad/s]")
    frequency_hz: float = Field(description="|pole| / 2 pi [Hz]")
    damping_ratio: float = Field(description="-Re(pole) / |pole| [-]")


class ModalResponse(BaseModel):
    """Modal properties of a scenario's model."""

    modes: list[ModalMode]
    poles: list[ModalPole]
