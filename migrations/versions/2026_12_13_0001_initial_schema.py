# SPDX-License-Identifier: BSD-3-Clause
"""initial schema

Revision ID: 0001
Revises:
Create Date: 2026-12-13 14:29:53.094218
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op


revision: str = "0001"
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "simulations",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column(
            "state",
            sa.Enum("queued", "running", "succeeded", "failed", name="job_state", native_enum=False, length=16),
            nullable=False,
        ),
        sa.Column("scenario", sa.JSON(), nullable=False),
        sa.Column("request_hash", sa.String(length=64), nullable=False),
        sa.Column("idempotency_key", sa.String(length=200), nullable=True),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("message", sa.String(length=500), nullable=True),
        sa.Column("error", sa.JSON(), nullable=True),
        sa.Column("metrics", sa.JSON(), nullable=True),
        sa.Column("worker_pid", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_simulations")),
        sa.UniqueConstraint("idempotency_key", name=op.f("uq_simulations_idempotency_key")),
    )
    with op.batch_alter_table("simulations", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_simulations_created_at"), ["created_at"], unique=False)
        batch_op.create_index("ix_simulations_created_at_id", ["created_at", "id"], unique=False)
        batch_op.create_index(batch_op.f("ix_simulations_name"), ["name"], unique=False)
        batch_op.create_index(batch_op.f("ix_simulations_request_hash"), ["request_hash"], unique=False)
        batch_op.create_index(batch_op.f("ix_simulations_state"), ["state"], unique=False)

    op.create_table(
        "simulation_metrics",
        sa.Column("simulation_id", sa.String(length=36), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("value", sa.Float(), nullable=False),
        sa.ForeignKeyConstraint(
            ["simulation_id"],
            ["simulations.id"],
            name=op.f("fk_simulation_metrics_simulation_id_simulations"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("simulation_id", "name", name=op.f("pk_simulation_metrics")),
    )
    with op.batch_alter_table("simulation_metrics", schema=None) as batch_op:
        batch_op.create_index("ix_simulation_metrics_name_value", ["name", "value"], unique=False)

    op.create_table(
        "time_histories",
        sa.Column("simulation_id", sa.String(length=36), nullable=False),
        sa.Column("n_samples", sa.Integer(), nullable=False),
        sa.Column("output_interval", sa.Float(), nullable=False),
        sa.Column("channels", sa.JSON(), nullable=False),
        sa.Column("codec", sa.String(length=32), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(
            ["simulation_id"],
            ["simulations.id"],
            name=op.f("fk_time_histories_simulation_id_simulations"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("simulation_id", name=op.f("pk_time_histories")),
    )


def downgrade() -> None:
    op.drop_table("time_histories")
    with op.batch_alter_table("simulation_metrics", schema=None) as batch_op:
        batch_op.drop_index("ix_simulation_metrics_name_value")

    op.drop_table("simulation_metrics")
    with op.batch_alter_table("simulations", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_simulations_state"))
        batch_op.drop_index(batch_op.f("ix_simulations_request_hash"))
        batch_op.drop_index(batch_op.f("ix_simulations_name"))
        batch_op.drop_index("ix_simulations_created_at_id")
        batch_op.drop_index(batch_op.f("ix_simulations_created_at"))

    op.drop_table("simulations")
