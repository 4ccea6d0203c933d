"""The depth estimator's compliance and climb lag (``tine_compliance``): one
row per tractor, implement and session at its start (the configured values
or the stored ones it started from) and at each pass's end once a trusted
depth wheel has taught them, with their standard deviations and how long
they were taught. ``tlog record`` starts from the latest learnt row of the
tractor and implement.

Revision ID: 0007
Revises: 0006
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision: str | None = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "tine_compliance",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("tractor", sa.String(100), nullable=False),
        sa.Column("implement", sa.String(100), nullable=False),
        sa.Column("session_id", sa.String(64), nullable=False),
        sa.Column("t_ns", sa.BigInteger(), nullable=False),
        sa.Column("basis", sa.String(16), nullable=False),
        sa.Column("compliance_mm_kn", sa.Float(), nullable=False),
        sa.Column("compliance_sd_mm_kn", sa.Float(), nullable=False),
        sa.Column("lag_s", sa.Float(), nullable=False),
        sa.Column("lag_sd_s", sa.Float(), nullable=False),
        sa.Column("taught_s", sa.Float(), nullable=False),
        sa.Column("written_utc", sa.String(32), nullable=False),
    )
    op.create_index("ix_tine_compliance_tractor", "tine_compliance", ["tractor", "implement", "id"])


def downgrade() -> None:
    op.drop_index("ix_tine_compliance_tractor", "tine_compliance")
    op.drop_table("tine_compliance")
