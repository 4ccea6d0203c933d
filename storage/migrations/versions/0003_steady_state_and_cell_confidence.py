"""Steady-state pass statistics (the study's per-plot statistics without
the lowering and lifting edges) and each cell's confidence; cells are placed
at the tine from this revision on.

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision: str | None = "0002"
branch_labels = None
depends_on = None

STUDY = ("dzr_kn", "dzf_kn", "aid_mm", "iid_mm", "fx_kn", "fy_kn")
STATS = ("mean", "max", "min", "std")
#: the cell's confidence: (name, type, server default for cells of an older database)
CELL = (
    ("kept_samples", sa.Integer(), "0"),
    ("resistance_sd_kn", sa.Float(), None),
    ("depth_wheel_share", sa.Float(), None),
    ("depth_source", sa.String(16), ""),
    ("fix_quality", sa.Integer(), "0"),
    ("rtk_share", sa.Float(), None),
    ("faults_seen", sa.Integer(), "0"),
    ("confidence", sa.String(8), ""),
    ("heading_deg", sa.Float(), None),
)


def upgrade() -> None:
    with op.batch_alter_table("pass") as b:
        for n in STUDY:
            for s in STATS:
                b.add_column(sa.Column(f"{n}_ss_{s}", sa.Float(), nullable=True))
        b.add_column(sa.Column("steady_samples", sa.Integer(), nullable=False, server_default="0"))
        b.add_column(sa.Column("steady_distance_m", sa.Float(), nullable=True))
    with op.batch_alter_table("cell") as b:
        for name, kind, default in CELL:
            nullable = default is None
            b.add_column(sa.Column(name, kind, nullable=nullable, server_default=default))


def downgrade() -> None:
    with op.batch_alter_table("cell") as b:
        for name, _k, _d in reversed(CELL):
            b.drop_column(name)
    with op.batch_alter_table("pass") as b:
        b.drop_column("steady_distance_m")
        b.drop_column("steady_samples")
        for n in reversed(STUDY):
            for s in reversed(STATS):
                b.drop_column(f"{n}_ss_{s}")
