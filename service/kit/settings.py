# SPDX-License-Identifier: BSD-3-Clause
"""The service's settings: one class, read from ``CRASHLPM_*`` environment variables."""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_SECRET = "development-only-page-token-secret"


class Settings(BaseSettings):
    """Runtime configuration; every field is ``CRASHLPM_<NAME>`` in the environment."""

    model_config = SettingsConfigDict(env_prefix="CRASHLPM_", env_file=".env", extra="ignore")

    environment: Literal["development", "test", "production"] = "development"
    database_url: str = Field("sqlite:///./var/crashlpm.db", description="SQLAlchemy URL (SQLite file or Postgres)")
    workers: int = Field(2, ge=1, le=64, description="Solver worker processes")
    job_timeout: float = Field(30.0, gt=0, description="Per-job time limit [s]")
    job_attempts: int = Field(2, ge=1, le=5, description="Attempts per job when a worker dies")
    wait_timeout: float = Field(10.0, gt=0, le=60, description="Longest wait of POST ?wait=true [s]")
    max_samples: int = Field(200_000, ge=10, description="Largest output grid per run")
    max_tabulated_points: int = Field(100_000, ge=2, description="Largest tabulated pulse")
    max_body_bytes: int = Field(2_000_000, ge=1024, description="Largest request body [bytes]")
    max_pulse_samples: int = Field(200_000, ge=10, description="Most samples per uploaded pulse channel")
    max_pulse_channels: int = Field(32, ge=1, description="Most channel files per EV5 upload")
    calibration_timeout: float = Field(300.0, gt=0, description="Per-calibration time limit [s]")
    max_calibration_evaluations: int = Field(400, ge=10, description="Most model runs per calibration")
    max_study_scenarios: int = Field(2_000_000, ge=1, description="Most scenarios per study")
    study_chunk_rows: int = Field(2048, ge=16, le=1_000_000, description="Scenarios per evaluated and stored chunk")
    concurrent_studies: int = Field(1, ge=1, le=16, description="Studies run at once (each uses the whole pool)")
    dask_scheduler: str | None = Field(
        None,
        description="Dask scheduler address (tcp://host:8786): run the pool on that cluster instead of local processes",
    )
    default_page_size: int = Field(20, ge=1)
    max_page_size: int = Field(100, ge=1)
    page_token_secret: str = DEFAULT_SECRET
    reuse_results: bool = Field(True, description="Identical scenarios reuse a stored result")
    migrate_at_start: bool | None = Field(
        None,
        description="Upgrade the database to the newest migration at start-up (default: on for SQLite, off "
        "for Postgres, where the service refuses to start on an outdated schema)",
    )

    @field_validator("database_url")
    @classmethod
    def _normalise_url(cls, v: str) -> str:
        if v.startswith("postgres://"):
            v = "postgresql://" + v[len("postgres://") :]
        if v.startswith("postgresql://"):
            v = "postgresql+psycopg://" + v[len("postgresql://") :]
        if not (v.startswith("sqlite") or v.startswith("postgresql+psycopg://")):
            raise ValueError("database_url must be a sqlite:/// or postgresql:// URL")
        return v

    @field_validator("dask_scheduler")
    @classmethod
    def _empty_is_local(cls, v: str | None) -> str | None:
        return v or None

    @model_validator(mode="after")
    def _secret_outside_development(self) -> Settings:
        if self.environment == "production" and self.page_token_secret == DEFAULT_SECRET:
            raise ValueError("set CRASHLPM_PAGE_TOKEN_SECRET in production")
        return self

    @property
    def is_sqlite(self) -> bool:
        """Whether the database is an embedded SQLite file."""
        return self.database_url.startswith("sqlite")

    @property
    def migrates_at_start(self) -> bool:
        """Whether start-up upgrades the schema (``migrate_at_start``, or its default for the database)."""
        return self.is_sqlite if self.migrate_at_start is None else self.migrate_at_start


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings."""
    return Settings()
