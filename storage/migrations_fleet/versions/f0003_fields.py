"""Field boundaries at the office: ``field.geom`` (MultiPolygon, SRID 4326)
from ``field.boundary_wkt`` (the summary chain's 0005) by a trigger, with a
GiST index, so a field's cells are found by where they lie (PostGIS only;
elsewhere nothing to do).

Revision ID: f0003
Revises: f0002
"""

from __future__ import annotations

from alembic import op

from storage.fleet_db import field_geom_ddl

revision = "f0003"
down_revision: str | None = "f0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    for stmt in field_geom_ddl(op.get_bind()):
        op.execute(stmt)


def downgrade() -> None:
    pass
