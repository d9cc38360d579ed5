# SPDX-License-Identifier: BSD-3-Clause
"""pulses and calibrations

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 18:26:00.300951
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op


revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "calibrations",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column(
            "state",
            sa.Enum("queued", "running", "succeeded", "failed", name="calibration_state", native_enum=False, length=16),
            nullable=False,
        ),
        sa.Column("request", sa.JSON(), nullable=False),
        sa.Column("pulse_id", sa.String(length=36), nullable=False),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("message", sa.String(length=500), nullable=True),
        sa.Column("error", sa.JSON(), nullable=True),
        sa.Column("progress", sa.JSON(), nullable=True),
        sa.Column("result", sa.JSON(), nullable=True),
        sa.Column("worker_pid", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_calibrations")),
    )
    with op.batch_alter_table("calibrations", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_calibrations_created_at"), ["created_at"], unique=False)
        batch_op.create_index("ix_calibrations_created_at_id", ["created_at", "id"], unique=False)
        batch_op.create_index(batch_op.f("ix_calibrations_name"), ["name"], unique=False)
        batch_op.create_index(batch_op.f("ix_calibrations_pulse_id"), ["pulse_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_calibrations_state"), ["state"], unique=False)

    op.create_table(
        "pulses",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("source", sa.String(length=16), nullable=False),
        sa.Column("impact_speed", sa.Float(), nullable=False),
        sa.Column("test_mass", sa.Float(), nullable=True),
        sa.Column("meta", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_pulses")),
    )
    with op.batch_alter_table("pulses", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_pulses_created_at"), ["created_at"], unique=False)
        batch_op.create_index("ix_pulses_created_at_id", ["created_at", "id"], unique=False)
        batch_op.create_index(batch_op.f("ix_pulses_name"), ["name"], unique=False)

    op.create_table(
        "pulse_channels",
        sa.Column("pulse_id", sa.String(length=36), nullable=False),
        sa.Column("name", sa.String(length=100), nullable=False),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("description", sa.String(length=500), nullable=False),
        sa.Column("unit", sa.String(length=32), nullable=False),
        sa.Column("n_samples", sa.Integer(), nullable=False),
        sa.Column("first_time", sa.Float(), nullable=False),
        sa.Column("sample_interval", sa.Float(), nullable=True),
        sa.Column("codec", sa.String(length=32), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(
            ["pulse_id"], ["pulses.id"], name=op.f("fk_pulse_channels_pulse_id_pulses"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("pulse_id", "name", name=op.f("pk_pulse_channels")),
    )


def downgrade() -> None:
    op.drop_table("pulse_channels")
    with op.batch_alter_table("pulses", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_pulses_name"))
        batch_op.drop_index("ix_pulses_created_at_id")
        batch_op.drop_index(batch_op.f("ix_pulses_created_at"))

    op.drop_table("pulses")
    with op.batch_alter_table("calibrations", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_calibrations_state"))
        batch_op.drop_index(batch_op.f("ix_calibrations_pulse_id"))
        batch_op.drop_index(batch_op.f("ix_calibrations_name"))
        batch_op.drop_index("ix_calibrations_created_at_id")
        batch_op.drop_index(batch_op.f("ix_calibrations_created_at"))

    op.drop_table("calibrations")
