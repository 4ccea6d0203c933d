"""tlog's runtime: sources, publishers, controller, recorder and the CLI."""

from processing import __version__

__all__ = ["__version__"]
