"""Alembic's environment for the office database's own chain (storage.fleet_db).

The office database is a summary database (storage/migrations, table
``alembic_version``) plus this chain, versioned apart in
``alembic_version_fleet``, so the two move on independently."""

from __future__ import annotations

from alembic import context

connection = context.config.attributes["connection"]
context.configure(
    connection=connection, target_metadata=None, render_as_batch=True, version_table="alembic_version_fleet"
)
with context.begin_transaction():
    context.run_migrations()
