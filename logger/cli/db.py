"""What the summary-database commands share: the ``--db`` option, opening
the database, time arguments, the MCAP files named on the command line."""

from __future__ import annotations

import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.console import Console

from logger.cli.common import EXIT_FAILED

DbOption = Annotated[
    Optional[str],
    typer.Option(
        "--db",
        help="Summary database: a path or SQLAlchemy URL (default: $TLOG_DB, else recordings/tlog.sqlite).",
    ),
]


def console_out() -> Console:
    """Standard output; wide enough for the tables when it is not a terminal (a file, a pipe)."""
    c = Console()
    return c if c.is_terminal else Console(width=200)


def db_target(db: str | None) -> str:
    return db or os.environ.get("TLOG_DB") or str(Path("recordings") / "tlog.sqlite")


def open_engine(db: str | None, must_exist: bool = True) -> Any:
    from storage.summary_db import DatabaseError, open_db

    target = db_target(db)
    if must_exist and "://" not in target and not Path(target).exists():
        typer.echo(f"no summary database at {target} (record with `tlog record`, or `tlog reindex FILE...`)", err=True)
        raise typer.Exit(EXIT_FAILED)
    try:
        return open_db(target)
    except DatabaseError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(EXIT_FAILED) from None


def time_arg(text: str | None, name: str) -> int | None:
    """An ISO date or date-time (UTC unless it says otherwise) as ns."""
    if text is None:
        return None
    try:
        d = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise typer.BadParameter(
            f"{text!r}: use a date or date-time, e.g. 2026-06-01 or 2026-06-01T14:00", param_hint=name
        ) from None
    if d.tzinfo is None:
        d = d.replace(tzinfo=UTC)
    return int(d.timestamp() * 1e9)


def iso_utc(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S")


def mcap_files(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            out += sorted(q for q in p.glob("*.mcap"))
        else:
            out.append(p)
    return out
