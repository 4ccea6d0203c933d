"""How a pass ended (raised at the headland, or the recording stopped) and
the cell length its cells were cut with.

Revision ID: 0002
Revises: 0001
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision: str | None = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("pass") as b:
        # passes of an older database were all closed at a headland; their cells were 5 m
        b.add_column(sa.Column("ended_by", sa.String(16), nullable=False, server_default="raised"))
        b.add_column(sa.Column("cell_m", sa.Float(), nullable=True, server_default="5.0"))


def downgrade() -> None:
    with op.batch_alter_table("pass") as b:
        b.drop_column("cell_m")
        b.drop_column("ended_by")
