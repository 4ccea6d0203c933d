"""tlog's pure core: models, calibrations, configuration and the control law.

No I/O (beyond reading the presets shipped in the package), no clock, no
import of ``logger`` or ``storage``. Every model takes a float or a numpy
array alike.
"""

__version__ = "0.3.0"  # the same as pyproject.toml's (a test holds them together)
