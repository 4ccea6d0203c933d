"""Issue 25's target table from saved ``tlog sim compare --format json``
outputs, never by hand: each figure's ratio of means (tlog over the best
tractor mode at that lowering speed, or over position control), and the
paired difference's 95 % interval over the seeds where one JSON holds both.

    python scripts/controller_targets.py --once once.json [--oracle oracle.json]
        [--guarantee-depth g.json] [--guarantee-fuel g.json] [--no-wheel nw.json]
        [--readme docs/engineer/controller.md --name NAME]

The oracle run may hold position control alone: tlog runs at its set depth
whatever the dial, so its rows come from --once (same seeds and field), and
the ratio then has no paired interval. With --readme the table replaces the
text between ``<!-- targets:NAME -->`` and ``<!-- /targets:NAME -->``."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path
from typing import Any

TRACTOR = ("position", "draught", "mixed")


def _rows(doc: dict[str, Any]) -> dict[tuple[str, Any], dict[str, Any]]:
    return {(r["hitch"], r.get("lower_speed_mm_s")): r for r in doc["rows"]}


def _pair(doc: dict[str, Any], tlog: str, tractor: str, speed: Any, fig: str) -> str:
    for p in doc.get("paired", []):
        if p.get("tlog") == tlog and p.get("tractor") == tractor and p.get("lower_speed_mm_s") == speed:
            f = p["figures"].get(fig)
            if f and f.get("ci95"):
                return f"{f['mean_diff']:+.2f} [{f['ci95'][0]:+.2f}, {f['ci95'][1]:+.2f}]"
    return "—"


def _best(rows: dict[tuple[str, Any], dict[str, Any]], speed: Any, fig: str) -> str:
    have = [h for h in TRACTOR if (h, speed) in rows and math.isfinite(float(rows[(h, speed)][fig]))]
    return min(have, key=lambda h: float(rows[(h, speed)][fig]))


def _speeds(doc: dict[str, Any]) -> list[Any]:
    return list(dict.fromkeys(r.get("lower_speed_mm_s") for r in doc["rows"]))


def table(a: argparse.Namespace) -> str:
    out = ["| figure | lowering mm/s | tlog | reference | ratio | target | paired difference tlog − reference [95 %] |",
           "| --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip

    def line(fig: str, sp: Any, tl: float, ref_name: str, ref: float, target: str, ok: bool, pair: str) -> None:
        ratio = tl / ref
        out.append(f"| {fig} | {sp:g} | {tl:.2f} | {ref_name} {ref:.2f} | {ratio:.3f} | {target} "
                   f"{'met' if ok and ratio <= float(target.split()[-1]) else 'missed'} | {pair} |")

    once = json.loads(Path(a.once).read_text())
    ro = _rows(once)
    for sp in _speeds(once):
        if ("tlog-depth", sp) not in ro:
            continue
        b = _best(ro, sp, "depth_rmse_to_set_mm")
        pair = _pair(once, "tlog-depth", b, sp, "depth_rmse_to_set_mm")
        hi_ok = pair == "—" or float(pair.split("[")[1].split(",")[1].rstrip("]")) < 0.0
        line("`--dial once` rmse to set mm", sp, ro[("tlog-depth", sp)]["depth_rmse_to_set_mm"], b,
             ro[(b, sp)]["depth_rmse_to_set_mm"], "≤ 0.75", hi_ok, pair)
    if a.oracle:
        orc = _rows(json.loads(Path(a.oracle).read_text()))
        for sp in _speeds(once):
            if ("position", sp) in orc and ("tlog-depth", sp) in ro:
                line("`--dial oracle` std mm", sp, ro[("tlog-depth", sp)]["depth_std_mm"], "position",
                     orc[("position", sp)]["depth_std_mm"], "≤ 0.90", True, "— (two runs)")
    for path, tl, target in ((a.guarantee_depth, "tlog-depth", "≤ 0.98"), (a.guarantee_fuel, "tlog-fuel", "≤ 0.95")):
        if not path:
            continue
        g = json.loads(Path(path).read_text())
        rg = _rows(g)
        mode = "depth" if tl == "tlog-depth" else "fuel"
        for sp in _speeds(g):
            if (tl, sp) not in rg:
                continue
            b = _best(rg, sp, "fuel_l_per_ha")
            line(f"`--equal-guarantee --mode {mode}` {tl} L/ha", sp, rg[(tl, sp)]["fuel_l_per_ha"], b,
                 rg[(b, sp)]["fuel_l_per_ha"], target, True, _pair(g, tl, b, sp, "fuel_l_per_ha"))
    if a.no_wheel:
        nw = json.loads(Path(a.no_wheel).read_text())
        for r in nw["rows"]:
            if r["hitch"] != "tlog-depth":
                continue
            d = r["depth_mean_mm"] - r["set_depth_mm"]
            sd = r["spread"]["depth_mean_mm"]
            out.append(f"| no depth wheel, `--dial once`: mean depth − set mm | {r.get('lower_speed_mm_s'):g} | "
                       f"{r['depth_mean_mm']:.1f} | set {r['set_depth_mm']:.0f} | {d:+.1f} mm | within ±10 mm "
                       f"{'met' if abs(d) <= 10.0 else 'missed'} | spread over seeds ± {sd:.1f} |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--once", required=True)
    ap.add_argument("--oracle")
    ap.add_argument("--guarantee-depth")
    ap.add_argument("--guarantee-fuel")
    ap.add_argument("--no-wheel")
    ap.add_argument("--readme")
    ap.add_argument("--name", default="targets")
    ap.add_argument("--command", default="", help="the commands that made the JSON (named above the table)")
    a = ap.parse_args()
    text = table(a)
    if a.command:
        text = f"_Figures of {a.command}; written by `scripts/controller_targets.py`._\n\n" + text
    if not a.readme:
        print(text)
        return
    p = Path(a.readme)
    doc = p.read_text()
    start, end = f"<!-- targets:{a.name} -->", f"<!-- /targets:{a.name} -->"
    if start not in doc or end not in doc:
        raise SystemExit(f"{p}: no {start} ... {end} markers")
    doc = re.sub(re.escape(start) + r".*?" + re.escape(end), lambda _m: f"{start}\n{text}\n{end}", doc, flags=re.S)
    p.write_text(doc)


if __name__ == "__main__":
    main()
