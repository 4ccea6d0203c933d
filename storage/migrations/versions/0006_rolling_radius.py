"""The driven wheels' rolling radii calibrated at zero slip on the headlands
(``rolling_radius``): one row per tractor and session each time the radius
slip uses changes (and one at the session's start: the configured radius or
the stored calibration it started from), with the time, the headlands it
rests on, its relative standard error and confidence, and the ground speed's
source. ``tlog record`` starts from the tractor's latest calibrated row.

Revision ID: 0006
Revises: 0005
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision: str | None = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "rolling_radius",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("tractor", sa.String(100), nullable=False),
        sa.Column("session_id", sa.String(64), nullable=False),
        sa.Column("t_ns", sa.BigInteger(), nullable=False),
        sa.Column("basis", sa.String(16), nullable=False),
        sa.Column("rear_mm", sa.Float(), nullable=False),
        sa.Column("front_mm", sa.Float(), nullable=False),
        sa.Column("headlands", sa.Integer(), nullable=False),
        sa.Column("rel_std", sa.Float(), nullable=True),
        sa.Column("confidence", sa.Float(), nullable=False),
        sa.Column("ground_speed", sa.String(16), nullable=False),
        sa.Column("written_utc", sa.String(32), nullable=False),
    )
    op.create_index("ix_rolling_radius_tractor", "rolling_radius", ["tractor", "id"])
    op.create_index("ix_rolling_radius_session", "rolling_radius", ["session_id", "t_ns"])


def downgrade() -> None:
    op.drop_index("ix_rolling_radius_session", "rolling_radius")
    op.drop_index("ix_rolling_radius_tractor", "rolling_radius")
    op.drop_table("rolling_radius")
