"""python -m logger.cli: the tlog command."""

from logger.cli import run

run()
