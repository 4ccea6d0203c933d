"""Write the manual's tables from `tlog sim compare` and `tlog sim validate`
JSON output, never by hand (`scripts/figures.py` runs it for every committed table).

    python scripts/tables.py compare --json out.json --command "tlog sim compare --seeds 1,2,3,4,5 --format json"
    python scripts/tables.py compare --name compare-guarantee-depth --run -- --seeds 1,2,3,4,5 --equal-guarantee
    python scripts/tables.py validate --run
    python scripts/tables.py compare --json out.json --command "..." --check

Each table sits in a Markdown file (``--readme FILE``, default README.md) between ``<!-- tables:NAME -->`` and
``<!-- /tables:NAME -->`` (NAME defaults to the command: ``compare`` or
``validate``), headed by a line naming the command that made the figures,
the date and the machine. ``--json FILE`` reads saved output (``--command``
says what made it; the date is the file's, the machine this one unless
``--machine``); ``--run -- ARGS`` runs ``tlog sim KIND ARGS --format json``
itself. ``--check`` writes nothing: it exits 1, with a diff, where the
README's table is not the one the JSON gives (the command and every table
line are compared; the date and machine say when and where, and are not).
"""

from __future__ import annotations

import argparse
import datetime as dt
import difflib
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

README = Path(__file__).resolve().parents[1] / "README.md"
STAMP = "_Figures of `{command}`, {date}, {machine}; written by `scripts/tables.py`._"


def machine() -> str:
    """This machine, as the stamp names it: system, architecture, cores, CPU model."""
    model = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores" + (f", {model}" if model else "")


def _f(v: Any, fmt: str) -> str:
    return "–" if v is None else fmt.format(float(v))


def _cell(row: dict[str, Any], key: str, fmt: str) -> str:
    text = _f(row.get(key), fmt)
    if int(row.get("seeds", 1)) > 1 and key in row.get("spread", {}):
        text += " ± " + _f(row["spread"][key], fmt)
    return text


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"] + [
        "| " + " | ".join(r) + " |" for r in rows
    ]


#: (row key, heading, format) of the comparison's rows and of its paired differences
COMPARE_COLS = [
    ("dial", "setting", "{:.1f}"),
    ("depth_mean_mm", "depth mm", "{:.1f}"),
    ("depth_std_mm", "std mm", "{:.1f}"),
    ("depth_std_detrended_mm", "std below 3 m mean mm", "{:.1f}"),
    ("depth_rmse_to_set_mm", "rmse to set mm", "{:.1f}"),
    ("in_band_share", "in ±20 mm", "{:.2f}"),
    ("share_below_guarantee", "below D_min", "{:.3f}"),
    ("drawbar_energy_kwh_per_ha", "kWh/ha", "{:.1f}"),
    ("fuel_l_per_ha", "L/ha", "{:.2f}"),
]
PAIRED_COLS = [
    ("depth_std_mm", "std mm", "{:+.1f}"),
    ("depth_std_detrended_mm", "std below 3 m mean mm", "{:+.1f}"),
    ("depth_rmse_to_set_mm", "rmse to set mm", "{:+.1f}"),
    ("share_below_guarantee", "below D_min", "{:+.3f}"),
    ("drawbar_energy_kwh_per_ha", "kWh/ha", "{:+.1f}"),
    ("fuel_l_per_ha", "L/ha", "{:+.2f}"),
]


def render_compare(doc: dict[str, Any]) -> list[str]:
    """The comparison's Markdown: its rows (mean ± spread over seeds), then
    every tlog mode less every tractor mode, paired per seed, with its 95 % interval."""
    rows, pairs = doc["rows"], doc.get("paired", [])
    several = len({r.get("lower_speed_mm_s") for r in rows}) > 1
    lead = ["hitch"] + (["lowering mm/s"] if several else [])
    body = []
    for r in rows:
        first = [str(r["hitch"])] + ([_f(r.get("lower_speed_mm_s"), "{:g}")] if several else [])
        body.append(first + [_cell(r, k, f) for k, _h, f in COMPARE_COLS])
    out = _table(lead + [h for _k, h, _f in COMPARE_COLS], body)
    if pairs:
        out += ["", "tlog − tractor on the same seeds: mean difference [95 % interval over the seeds]:", ""]
        pbody = []
        for p in pairs:
            first = [f"{p['tlog']} − {p['tractor']}"] + ([_f(p.get("lower_speed_mm_s"), "{:g}")] if several else [])
            cells = []
            for k, _h, f in PAIRED_COLS:
                fig = p["figures"].get(k, {})
                ci = fig.get("ci95")
                text = _f(fig.get("mean_diff"), f)
                text += f" [{_f(ci[0], f)}, {_f(ci[1], f)}]" if ci else " (no interval: one seed)"
                cells.append(text)
            pbody.append(first + cells)
        out += _table(["tlog − tractor"] + (["lowering mm/s"] if several else []) + [h for _k, h, _f in PAIRED_COLS],
                      pbody)  # fmt: skip
    return out


VALIDATE_FIGS = [("fx_mean_kn", "Fx kN"), ("fx_std_kn", "Fx std kN"), ("aid_mean_mm", "AID mm"),
                 ("aid_std_mm", "AID std mm"), ("iid_mean_mm", "IID mm"), ("iid_std_mm", "IID std mm")]  # fmt: skip


def render_validate(rows: list[dict[str, Any]]) -> list[str]:
    """The validation's Markdown: each treatment's figures, sim / study (Appendix C)."""
    from trials.validate import TREATMENTS

    study = {t.number: t.study for t in TREATMENTS}
    body = []
    # the 24 m windows' rows (the study's plots); the whole passes' rows are in the JSON beside them
    for r in (r for r in rows if r.get("window", "24m") == "24m"):
        s = study[int(r["treatment"])]
        cells = [str(r["treatment"]), str(r["hitch"]), f"{float(r['nominal_depth_mm']):g}", str(r["role"])]
        cells += [f"{float(r['sim'][k]):.1f} / {float(s[k]):.1f}" for k, _h in VALIDATE_FIGS]
        body.append(cells)
    return _table(["#", "control", "depth mm", "role"] + [h for _k, h in VALIDATE_FIGS], body)


def block(kind: str, doc: Any, command: str, date: str, where: str) -> list[str]:
    """The lines between the markers."""
    table = render_compare(doc) if kind == "compare" else render_validate(doc)
    return [STAMP.format(command=command, date=date, machine=where), "", *table]


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- tables:{name} -->", f"<!-- /tables:{name} -->"


def find(text: str, name: str) -> tuple[int, int, list[str]]:
    """(index of the opening marker's line, of the closing one, the lines between) in the README's lines."""
    lines = text.split("\n")
    start, end = _markers(name)
    try:
        i = next(k for k, line in enumerate(lines) if line.strip() == start)
        j = next(k for k in range(i + 1, len(lines)) if lines[k].strip() == end)
    except StopIteration:
        print(f"README has no {start} ... {end} markers", file=sys.stderr)
        raise SystemExit(2) from None
    return i, j, lines[i + 1 : j]


def _content(lines: list[str]) -> tuple[str, list[str]]:
    """(the stamp's command, the table lines) of a block: what --check compares."""
    text = [line for line in lines if line.strip()]
    if not text or not text[0].startswith("_Figures of `"):
        return "", text
    command = text[0][len("_Figures of `") :].split("`,", 1)[0]
    return command, text[1:]


def run_command(kind: str, args: list[str]) -> tuple[Any, str]:
    """Run ``tlog sim KIND ARGS --format json``: (its JSON, the command as the stamp names it)."""
    argv = [sys.executable, "-m", "logger.cli", "sim", kind, *args, "--format", "json"]
    out = subprocess.run(argv, check=True, capture_output=True, text=True).stdout
    return json.loads(out), shlex.join(["tlog", "sim", kind, *args, "--format", "json"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("kind", choices=("compare", "validate"))
    ap.add_argument("--json", type=Path, help="saved `tlog sim KIND --format json` output")
    ap.add_argument("--command", help="the command that made --json (named in the table's heading)")
    ap.add_argument("--run", action="store_true", help="run `tlog sim KIND ARGS --format json` (ARGS after --)")
    ap.add_argument("--name", help="the markers' name (default: KIND)")
    ap.add_argument("--readme", type=Path, default=README)
    ap.add_argument("--date", help="the date the figures were made (default: --json's file date, or today)")
    ap.add_argument("--machine", help="the machine that made them (default: this one)")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 where the README's table differs")
    ap.add_argument("args", nargs="*", help="with --run: the command's arguments")
    a = ap.parse_args(argv)
    if a.run == (a.json is not None):
        ap.error("give --json FILE or --run")
    if a.json is not None:
        if not a.command:
            ap.error("--json needs --command: the command that made it")
        doc, command = json.loads(a.json.read_text()), a.command
        date = a.date or dt.date.fromtimestamp(a.json.stat().st_mtime).isoformat()
    else:
        doc, command = run_command(a.kind, a.args)
        date = a.date or dt.date.today().isoformat()
    name = a.name or a.kind
    new = block(a.kind, doc, command, date, a.machine or machine())
    text = a.readme.read_text()
    i, j, old = find(text, name)
    if a.check:
        if _content(old) == _content(new):
            print(f"{a.readme}: tables:{name} matches {command}")
            return 0
        sys.stdout.writelines(difflib.unified_diff([x + "\n" for x in old], [x + "\n" for x in new],
                                                   f"{a.readme} (tables:{name})", "from the JSON"))  # fmt: skip
        print(f"{a.readme}: tables:{name} does not match {command}")
        return 1
    lines = text.split("\n")
    a.readme.write_text("\n".join(lines[: i + 1] + new + lines[j:]))
    print(f"{a.readme}: tables:{name} written from {command}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
