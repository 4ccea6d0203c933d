"""Alembic's environment for tlog: run on the connection storage.summary_db passes in."""

from __future__ import annotations

from alembic import context

connection = context.config.attributes["connection"]
# batch mode: SQLite cannot ALTER most things, Alembic copies the table instead
context.configure(connection=connection, target_metadata=None, render_as_batch=True)
with context.begin_transaction():
    context.run_migrations()
