"""Field boundaries: ``field.farm``, ``field.boundary_wkt`` (MULTIPOLYGON WKT,
WGS84; "" for none), ``field.boundary_area_ha``, ``field.boundary_source``;
``pass.field_share``: the share of the pass's track inside the boundary of the
field it is assigned to (NULL: no boundary placed it, its field is the name
typed at the recording). ``tlog field import`` fills them.

Revision ID: 0005
Revises: 0004
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision: str | None = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("field") as b:
        b.add_column(sa.Column("farm", sa.String(200), nullable=False, server_default=""))
        b.add_column(sa.Column("boundary_wkt", sa.Text(), nullable=False, server_default=""))
        b.add_column(sa.Column("boundary_area_ha", sa.Float(), nullable=True))
        b.add_column(sa.Column("boundary_source", sa.String(1024), nullable=False, server_default=""))
    with op.batch_alter_table("pass") as b:
        b.add_column(sa.Column("field_share", sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("pass") as b:
        b.drop_column("field_share")
    with op.batch_alter_table("field") as b:
        for c in ("boundary_source", "boundary_area_ha", "boundary_wkt", "farm"):
            b.drop_column(c)
