"""Capture imports of a large generated file: streamed in bounded memory.

    .venv/bin/python benchmarks/imports.py [--json] [--quick] [--size-gb 2]

`tlog can import --format polycan --out` of a J1939 logger's export and
`tlog gnss import --out` of an NMEA capture, each of about ``--size-gb``
GB (default 2; --quick: 0.1), generated in a temporary folder and removed
after: the CAN export with long description cells and three rows in four
damaged (a PGN missing), the NMEA one with a long junk line after every
sentence. Each import runs as a process of its own (the installed tlog);
its peak resident memory is set against the same import of a one-line
file. Figures: file sizes, rows and MB per second, peak RSS of each run and
the growth over the tiny file's (target: under 30 MiB, whatever the size).
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import report

from processing.nmea import sentence

_PEAK = (
    "import resource, sys\n"
    "from logger.cli import app\n"
    "try:\n"
    "    app(sys.argv[1:], standalone_mode=False)\n"
    "finally:\n"
    "    print('peak_kib', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
)
HEAD = ",time,pgn,priority,source,destination,data,description\n"


def _run(args: list[str]) -> tuple[float, float]:
    """(wall s, peak RSS MiB) of one import in a process of its own."""
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-P", "-c", _PEAK, *args], capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"tlog {' '.join(args)} failed: {r.stderr[-1000:]}")
    return wall, int(re.findall(r"peak_kib (\d+)", r.stderr)[-1]) / 1024


def _rmc(t_s: int) -> bytes:
    hh, mm, ss = t_s // 3600 % 24, t_s // 60 % 60, t_s % 60
    return sentence(f"GNRMC,{hh:02d}{mm:02d}{ss:02d}.00,A,5204.4400,N,00037.6200,W,3.0,90.0,010626,,,A").encode()


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object of figures")
    ap.add_argument("--quick", action="store_true", help="0.1 GB files: ends within 30 s")
    ap.add_argument("--size-gb", type=float, default=2.0, help="size of each generated capture, GB")
    args = ap.parse_args()
    size = int((0.1 if args.quick else args.size_gb) * 1e9)
    with tempfile.TemporaryDirectory(prefix="tlog-imports-") as d:
        tmp = Path(d)
        can, small = tmp / "big.csv", tmp / "small.csv"
        small.write_text(HEAD + "0,0.0,61444,3,0,255,F0 7D 82 40 1C FF FF FF,x\n")
        desc = "d" * 1100
        rows = 0
        with open(can, "w") as fh:
            fh.write(HEAD)
            written = len(HEAD)
            while written < size:
                block = "".join(
                    f"{i},{i * 10}.0,{'61444' if i % 4 == 0 else ''},3,0,255,F0 7D 82 40 1C FF FF FF,{desc}\n"
                    for i in range(rows, rows + 2000)
                )
                fh.write(block)
                written += len(block)
                rows += 2000
        nmea, small_n = tmp / "big.nmea", tmp / "small.nmea"
        small_n.write_bytes(_rmc(0) + b"\n")
        junk = b"J" * 20_000 + b"\n"
        lines = 0
        with open(nmea, "wb") as fh:
            written = 0
            while written < size:
                piece = b"".join(_rmc((lines + k) % 86_400) + b"\r\n" + junk for k in range(100))
                fh.write(piece)
                written += len(piece)
                lines += 200
        _w, can_base = _run(["can", "import", str(small), "--format", "polycan", "--out", str(tmp / "s.mcap")])
        can_wall, can_peak = _run(["can", "import", str(can), "--format", "polycan", "--out", str(tmp / "b.mcap")])
        _w, gnss_base = _run(["gnss", "import", str(small_n), "--out", str(tmp / "s2.mcap")])
        gnss_wall, gnss_peak = _run(["gnss", "import", str(nmea), "--out", str(tmp / "b2.mcap")])
        can_mb, nmea_mb = can.stat().st_size / 1e6, nmea.stat().st_size / 1e6
    ok = "ok"
    report(
        f"capture imports of {size / 1e9:g} GB files (peak RSS against a one-line file's)",
        [
            ("can_file_mb", can_mb, "", ""),
            ("can_rows_per_s", rows / can_wall, "", ""),
            ("can_mb_per_s", can_mb / can_wall, "", ""),
            ("can_peak_rss_mib", can_peak, "", ""),
            ("can_rss_growth_mib", can_peak - can_base, "< 30", ok if can_peak - can_base < 30 else "MISS"),
            ("nmea_file_mb", nmea_mb, "", ""),
            ("nmea_mb_per_s", nmea_mb / gnss_wall, "", ""),
            ("nmea_peak_rss_mib", gnss_peak, "", ""),
            ("nmea_rss_growth_mib", gnss_peak - gnss_base, "< 30", ok if gnss_peak - gnss_base < 30 else "MISS"),
        ],
        args.json,
    )


if __name__ == "__main__":
    main()
