"""The ``tlog`` command line: one Typer app per command group (one module
each), mounted in one place (:mod:`logger.cli.app`). Only this package imports
typer; nothing outside it imports it."""

from __future__ import annotations

from logger.cli.app import app, run

__all__ = ["app", "run"]
