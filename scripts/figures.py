"""Every table of measured figures in the manual, from its committed JSON source.

    python scripts/figures.py --check             # each table against its JSON (the test command runs this)
    python scripts/figures.py                     # write each table from its JSON
    python scripts/figures.py --run bench-inputs  # run a table's command again: new JSON, new table
    python scripts/figures.py --run bench         # every benchmark's table (the benchmarks at full length)

The tables are listed in ``docs/figures/figures.toml``: each its markers' name, its kind
(``compare`` and ``validate`` through ``scripts/tables.py``; ``bench``: a benchmark's
``--json`` object, one row a figure), the page it sits in, its JSON under ``docs/figures/``,
the command that made the JSON, and the date and machine it was made on (the table's heading
names all three). ``--check`` writes nothing and exits 1, with a diff, where a committed table
is not the one its JSON gives (the date and machine are not compared). ``--run`` runs the
command (``tlog sim ...`` through this Python, ``benchmarks/...``), saves its JSON, and
records today's date and this machine.
"""

from __future__ import annotations

import argparse
import datetime as dt
import difflib
import json
import math
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import tables

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "docs" / "figures" / "figures.toml"
BENCH_STAMP = "_Figures of `{command}`, {date}, {machine}; written by `scripts/figures.py`._"


def _value(v: Any) -> str:
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return "–" if v is None else str(v)
    x = float(v)
    if not math.isfinite(x):
        return "–"
    if x == int(x) and abs(x) < 1e15:
        return f"{int(x):,}"
    digits = max(0, 3 - math.floor(math.log10(abs(x))) - 1) if x else 0
    return f"{x:,.{digits}f}"


def _flat(doc: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in doc.items():
        if isinstance(v, dict):
            out += _flat(v, f"{prefix}{k}.")
        elif not isinstance(v, list):
            out.append((prefix + k, v))
    return out


def render_bench(doc: dict[str, Any]) -> list[str]:
    """A benchmark's JSON object as a table: each figure (its key names the unit), its value to 3 digits."""
    return ["| figure | value |", "| --- | --- |"] + [f"| `{k}` | {_value(v)} |" for k, v in _flat(doc)]


def block(entry: dict[str, Any], doc: Any) -> list[str]:
    if entry["kind"] == "bench":
        stamp = BENCH_STAMP.format(command=entry["command"], date=entry["date"], machine=entry["machine"])
        return [stamp, "", *render_bench(doc)]
    return tables.block(entry["kind"], doc, entry["command"], entry["date"], entry["machine"])


def _content(lines: list[str]) -> tuple[str, list[str]]:
    text = [line for line in lines if line.strip()]
    if not text or not text[0].startswith("_Figures of `"):
        return "", text
    return text[0][len("_Figures of `") :].split("`,", 1)[0], text[1:]


def load() -> list[dict[str, Any]]:
    return list(tomllib.loads(MANIFEST.read_text())["table"])


def _save_manifest(entries: list[dict[str, Any]]) -> None:
    head = [line for line in MANIFEST.read_text().split("\n") if line.startswith("#")]
    out = [*head, ""]
    for e in entries:
        out.append("[[table]]")
        out += [f"{k} = {json.dumps(v, ensure_ascii=False)}" for k, v in e.items()]
        out.append("")
    MANIFEST.write_text("\n".join(out))


def run(entry: dict[str, Any]) -> Any:
    """Run the entry's command; its JSON (saved), the manifest's date and machine updated."""
    argv = shlex.split(entry["run"])
    if argv[0] == "tlog":  # the installed command, as the figures' users run it
        argv = [str(Path(sys.executable).with_name("tlog")), *argv[1:]]
    elif argv[0].endswith(".py"):
        argv = [sys.executable, *argv]
    out = subprocess.run(argv, check=True, capture_output=True, text=True, cwd=ROOT).stdout
    doc = json.loads(out)
    (ROOT / entry["json"]).write_text(json.dumps(doc, indent=1) + "\n")
    entry["date"] = dt.date.today().isoformat()
    entry["machine"] = tables.machine()
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 where a table differs from its JSON")
    ap.add_argument("--run", nargs="*", metavar="NAME",
                    help="run these tables' commands again (`bench`: every benchmark table)")  # fmt: skip
    a = ap.parse_args(argv)
    entries = load()
    names = {e["name"] for e in entries}
    if a.run:
        unknown = [n for n in a.run if n not in names and n != "bench"]
        if unknown:
            ap.error(f"no table {', '.join(unknown)} in {MANIFEST.relative_to(ROOT)}")
    bad = 0
    for e in entries:
        page = ROOT / e["page"]
        rerun = a.run is not None and (e["name"] in a.run or ("bench" in a.run and e["kind"] == "bench"))
        if a.run is not None and not rerun:
            continue
        doc = run(e) if rerun else json.loads((ROOT / e["json"]).read_text())
        new = block(e, doc)
        text = page.read_text()
        i, j, old = tables.find(text, e["name"])
        if a.check:
            if _content(old) != _content(new):
                bad += 1
                sys.stdout.writelines(difflib.unified_diff([x + "\n" for x in old], [x + "\n" for x in new],
                                                           f"{e['page']} (tables:{e['name']})", e["json"]))  # fmt: skip
                print(f"{e['page']}: tables:{e['name']} does not match {e['json']}")
            continue
        lines = text.split("\n")
        page.write_text("\n".join(lines[: i + 1] + new + lines[j:]))
        print(f"{e['page']}: tables:{e['name']} written from {e['json']}")
    if a.run:
        _save_manifest(entries)
    if a.check and not bad:
        print(f"{len(entries)} tables match their JSON")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
