"""The office host's programs for the fleet tests, run as a process on that
host: the router and the office node (what `tlog node router` and `tlog node
office` run), until SIGTERM; then one JSON line of what the office node saw."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path

from logger.fleet.config import Credentials, RouterOptions, office_bus
from logger.fleet.office import OfficeNode
from logger.fleet.router import FleetRouter
from logger.runtime import bus


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--listen", required=True)
    ap.add_argument("--users", type=Path, required=True)
    ap.add_argument("--password-file", type=Path, required=True)
    ap.add_argument("--db", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--ready", type=Path, required=True)
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    port = a.listen.rsplit(":", 1)[1]
    with FleetRouter(RouterOptions((a.listen,), a.users)):
        session = bus.open_session(office_bus((f"tcp/127.0.0.1:{port}",), Credentials.from_file("office",
                                                                                                   a.password_file)))
        node = OfficeNode(session, a.out, a.db, flush_s=0.5)
        a.ready.write_text("ready\n")
        stop.wait()
        node.close()
        session.close()
    s = node.stats
    print(json.dumps({"live_messages": s.live_messages, "tractors": s.tractors, "files_synced": s.files_synced,
                      "passes_written": s.passes_written, "sync_errors": s.sync_errors, "error": s.last_error}))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
