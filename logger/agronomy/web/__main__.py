"""``python -m logger.agronomy.web``: the web app until ``tlog serve`` is wired
in the command line (same options)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .db import ServeError
from .server import DEFAULT_LISTEN, build, options_for, run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m logger.agronomy.web", description="The agronomists' web app.")
    ap.add_argument("--db", default=None, help="summary database: path or SQLAlchemy URL (default $TLOG_DB, "
                    "else recordings/tlog.sqlite)")  # fmt: skip
    ap.add_argument("--listen", default=DEFAULT_LISTEN, help="HOST:PORT (default %(default)s)")
    ap.add_argument("--recordings", type=Path, default=None, help="folder of the MCAP files (time series)")
    ap.add_argument("--token", default=None, help="required by every request (needed beyond loopback)")
    ap.add_argument("--token-file", type=Path, default=None, help="the token, from a file's first line")
    a = ap.parse_args(argv)
    db = a.db or os.environ.get("TLOG_DB") or str(Path("recordings") / "tlog.sqlite")
    try:
        opts = options_for(db, a.listen, a.recordings, a.token, a.token_file)
        app = build(opts)

        def ready(server: object) -> None:
            print(f"tlog serve: http://{opts.host}:{opts.port}/ over {db}", flush=True)

        run(opts, app, ready)
    except ServeError as exc:
        print(f"tlog serve: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
