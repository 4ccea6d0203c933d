"""A tractor host's program for the fleet tests: the simulated tractor
recording locally with the fleet agent beside it (what `tlog record --connect
... --user ... --password-file ... --tractor X` runs); one JSON line at the end."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from logger.agronomy.feed import open_summary_log
from logger.fleet.config import Credentials, tractor_bus
from logger.fleet.tractor import record_simulated
from logger.runtime.record import RecordOptions
from processing.config import load_preset
from processing.simulator import FieldSpec, SimSpec
from storage.mcap_io import WriterOptions
from storage.recording import SplitPolicy


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tractor", required=True)
    ap.add_argument("--connect", required=True)
    ap.add_argument("--password-file", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--length", type=float, default=100.0)
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--speed", type=float, default=2.0)
    ap.add_argument("--split", type=float, default=20.0)
    ap.add_argument("--sync-every", type=float, default=5.0)
    a = ap.parse_args()
    opts = RecordOptions(a.out, split=SplitPolicy(duration_ns=int(a.split * 1e9)), writer=WriterOptions(fsync=False),
                         min_free_bytes=0, field_name="fleet-field", db=str(a.out / "tlog.sqlite"),
                         summary_log=open_summary_log)
    run = record_simulated(
        load_preset("mf8480"),
        SimSpec(seed=a.seed, field=FieldSpec(passes=1, length_m=a.length)),
        a.tractor,
        tractor_bus(a.tractor, (a.connect,), Credentials.from_file(a.tractor, a.password_file)),
        opts,
        speed=a.speed,
        duration_s=a.duration,
        sync_every_s=a.sync_every,
        settle_s=0.0,
        timeout_s=5.0,
    )
    s = run.summary
    print(json.dumps({
        "files": [str(f) for f in s.files], "passes": s.passes, "error": s.error, "db_error": s.db_error,
        "gaps": s.totals.gaps, "missing": s.totals.missing, "received": s.totals.received,
        "syncs": [r.as_dict() for r in run.syncs], "final": run.final.as_dict() if run.final else None,
    }))


if __name__ == "__main__":
    main()
