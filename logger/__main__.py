"""python -m logger: the tlog command."""

from logger.cli import run

run()
