"""The one root of every error tlog raises on purpose.

Each tlog error (``ConfigError``, ``SourceError``, ``DecodeError``,
``DatabaseError``, ``NotMcapError``, ``VerifyError``, ``DiskSpaceLow``,
``NmeaError``) derives from :class:`TlogError`, and keeps the built-in base it
had (``ValueError``, ``RuntimeError``) so existing ``except`` clauses still
hold. The command line turns any ``TlogError`` that reaches it into its message
on stderr and exit code 2, in one place (``logger/cli/app.py``).
"""

from __future__ import annotations


class TlogError(Exception):
    """A failure tlog can explain: bad input, a missing device, a file that is not tlog's."""
