"""tlog's logger: the live runtime (``runtime/``), the offline tools
(``offline/``), the agronomists' side (``agronomy/``) and the ``tlog`` command
(``cli/``)."""

from processing import __version__

__all__ = ["__version__"]
