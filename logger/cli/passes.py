"""``tlog passes list|show|compare``: the agronomist's browser of the summary database."""

from __future__ import annotations

import csv
import io
import math
import sys
from typing import Annotated, Any, Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from logger.cli.common import EXIT_FAILED, strict_json
from logger.cli.db import DbOption, console_out, db_target, iso_utc, open_engine, time_arg

app = typer.Typer(help="Browse and compare the passes in the summary database.", no_args_is_help=True)


#: the list's columns: (title, row key, format)
_LIST = (
    ("id", "id", "{}"),
    ("field", "field", "{}"),
    ("start (UTC)", "t_start_ns", "time"),
    ("min", "duration_s", "min"),
    ("m", "distance_m", "{:.0f}"),
    ("ha", "area_ha", "{:.3f}"),
    ("mode", "work_mode", "{}"),
    ("set mm", "set_depth_mm", "{:.0f}"),
    ("depth mm", "aid_mm_mean", "{:.0f}"),
    ("Fx kN", "fx_kn_mean", "{:.1f}"),
    ("slip r %", "slip_rear_mean", "pct"),
    ("L/ha", "fuel_l_ha", "{:.1f}"),
    ("in band %", "in_band_share", "pct"),
    ("faults", "faults", "{}"),
)


def _fmt(v: Any, f: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if f == "time":
        return iso_utc(int(v))
    if f == "min":
        return f"{v / 60:.1f}"
    if f == "pct":
        return f"{100 * v:.1f}"
    return f.format(v)


def _plain(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


#: up to this many passes the list is a rich table; beyond, aligned plain text (rich takes seconds over thousands)
RICH_ROWS = 200
_LEFT = ("field", "mode", "start (UTC)")


def _emit_rows(rows: list[dict[str, Any]], fmt: str, console: Console, title: str) -> None:
    if fmt == "json":
        sys.stdout.write(strict_json(rows, separators=(",", ":")) + "\n")
        return
    if fmt == "csv":
        buf = io.StringIO()
        if rows:
            w = csv.writer(buf)
            keys = list(rows[0])
            w.writerow(keys)
            w.writerows([("" if v is None or v != v else v) for v in r.values()] for r in rows)
        sys.stdout.write(buf.getvalue())
        return
    if len(rows) <= RICH_ROWS:
        t = Table(title=title, title_justify="left")
        for name, _k, _f in _LIST:
            t.add_column(name, justify="left" if name in _LEFT else "right", no_wrap=True)
        for r in rows:
            t.add_row(*(_fmt(r.get(k), f) for _n, k, f in _LIST))
        console.print(t)
        return
    sys.stdout.write(_text_table(rows, title))


def _column(vals: list[Any], f: str) -> list[str]:
    """One column of the list as text, formatted column-wise (fast over many rows)."""
    if f == "time":
        ok = [v is not None for v in vals]
        t = np.array([v if o else 0 for v, o in zip(vals, ok, strict=True)], dtype="datetime64[ns]")
        txt = np.datetime_as_string(t, unit="s").tolist()
        return [x.replace("T", " ") if o else "-" for x, o in zip(txt, ok, strict=True)]
    if f == "min":
        return ["-" if v is None or v != v else f"{v / 60:.1f}" for v in vals]
    if f == "pct":
        return ["-" if v is None or v != v else f"{100 * v:.1f}" for v in vals]
    fmt = f.format
    return ["-" if v is None or v != v else fmt(v) for v in vals]


def _text_table(rows: list[dict[str, Any]], title: str) -> str:
    """The list as aligned text: rich renders a few rows well and 10,000 slowly."""
    heads = [name for name, _k, _f in _LIST]
    cols = [_column([r.get(k) for r in rows], f) for _n, k, f in _LIST]
    widths = [max(len(h), max(map(len, c), default=0)) for h, c in zip(heads, cols, strict=True)]
    spec = "  ".join(f"{{:{'<' if h in _LEFT else '>'}{w}}}" for h, w in zip(heads, widths, strict=True))
    out = [title, spec.format(*heads), "  ".join("-" * w for w in widths)]
    out += [spec.format(*r) for r in zip(*cols, strict=True)]
    return "\n".join(out) + "\n"


def _check_format(fmt: str) -> None:
    if fmt not in ("table", "csv", "json"):
        raise typer.BadParameter(f"{fmt!r}: use table, csv or json", param_hint="--format")


@app.command("list")
def passes_list(
    field: Annotated[Optional[str], typer.Option(help="Only this field.")] = None,
    since: Annotated[Optional[str], typer.Option(help="Passes starting at or after (UTC date or date-time).")] = None,
    until: Annotated[Optional[str], typer.Option(help="Passes starting before (UTC date or date-time).")] = None,
    mode: Annotated[Optional[str], typer.Option(help="Only this work mode (work-rate, fuel, depth).")] = None,
    db: DbOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table, csv or json.")] = "table",
) -> None:
    """The passes, oldest first."""
    from storage.summary_db import PassFilter, list_passes

    _check_format(fmt)
    f = PassFilter(field, time_arg(since, "--since"), time_arg(until, "--until"), mode)
    columns = None if fmt != "table" else [k for _n, k, _f in _LIST]
    rows = list_passes(open_engine(db), f, columns)
    _emit_rows(rows, fmt, console_out(), f"{len(rows)} pass(es) in {db_target(db)}")


def _get(db: str | None, ids: list[int]) -> list[dict[str, Any]]:
    from storage.summary_db import PassFilter, list_passes

    rows = {r["id"]: r for r in list_passes(open_engine(db), PassFilter(ids=tuple(ids)))}
    absent = [i for i in ids if i not in rows]
    if absent:
        known = db_target(db)
        typer.echo(f"no pass {', '.join(map(str, absent))} in {known} (`tlog passes list` shows the ids)", err=True)
        raise typer.Exit(EXIT_FAILED)
    out = [rows[i] for i in ids]
    _slip_basis(db, out)
    _profile(db, out)
    return out


def _profile(db: str | None, rows: list[dict[str, Any]]) -> None:
    """Each pass's tractor profile from its recording's metadata (``tractor_profile``; retrofit
    before there was one) and, on the isobus profile, the figures it could not compute and why."""
    from sqlalchemy import text

    from processing.isobus_inputs import NOT_COMPUTED, NOT_COMPUTED_LABELS
    from storage.mcap_io import META_RECORDING, read_metadata

    with open_engine(db).connect() as conn:
        for r in rows:
            path = conn.execute(
                text("SELECT r.path FROM recording r JOIN pass p ON p.session_id = r.session_id "
                     "WHERE p.id = :i ORDER BY r.file_index LIMIT 1"), {"i": r["id"]},
            ).scalar()  # fmt: skip
            profile = "retrofit"
            try:
                profile = read_metadata(str(path)).get(META_RECORDING, {}).get("tractor_profile", "retrofit")
            except (OSError, TypeError, ValueError):
                profile = "unknown (its recording is not here)"
            except Exception:  # a damaged file: said, never a crash
                profile = "unknown (its recording does not read)"
            r["tractor_profile"] = profile
            r["not_computed"] = ""
            if profile == "isobus":
                r["not_computed"] = "; ".join(
                    f"{lab}: {NOT_COMPUTED[k]}" for k, lab in NOT_COMPUTED_LABELS.items() if k != "dzr_kn"
                )
                r["slip_basis"] = ("the tractor's 65096 wheel-based speed (its radius corrected at zero slip on "
                                   "the headlands) against its 65097 ground-based speed")


def _slip_basis(db: str | None, rows: list[dict[str, Any]]) -> None:
    """Each pass's rolling radius and ground-speed source as slip used them in it (``slip_basis``; at its
    middle: the radius changes on headlands only)."""
    from processing.rolling import GROUND_NAMES
    from storage.summary_db import radius_at

    engine = open_engine(db)
    for r in rows:
        rad = radius_at(engine, str(r.get("session_id", "")), (int(r["t_start_ns"]) + int(r["t_end_ns"])) // 2)
        if rad is None:
            r["slip_basis"] = "not recorded (before the rolling-radius calibration: the configured radius)"
            continue
        how = {"configured": "configured", "stored": "stored calibration"}.get(
            rad.basis, f"calibrated on {rad.headlands} headland(s), confidence {rad.confidence:.2f}"
        )
        r["slip_basis"] = (f"rear {rad.rear_mm:.1f} mm, front {rad.front_mm:.1f} mm ({how}); "
                           f"ground speed: {GROUND_NAMES.get(rad.ground_speed, rad.ground_speed)}")  # fmt: skip


#: the full summary's sections: (heading, [(label, key, format)])
_SHOW: list[tuple[str, list[tuple[str, str, str]]]] = [
    ("pass", [
        ("field", "field", "{}"), ("tractor", "tractor", "{}"), ("pass in session", "number", "{}"),
        ("start (UTC)", "t_start_ns", "time"), ("end (UTC)", "t_end_ns", "time"),
        ("duration s", "duration_s", "{:.1f}"), ("distance m", "distance_m", "{:.1f}"),
        ("area ha", "area_ha", "{:.4f}"), ("mean speed m/s", "speed_mean_m_s", "{:.2f}"),
        ("start lat, lon", "start", "pos"), ("end lat, lon", "end", "pos"), ("GNSS fixes", "gnss_fixes", "{}"),
        ("ended by", "ended_by", "{}"), ("file", "file", "{}"),
        ("tractor profile", "tractor_profile", "{}"), ("not computed", "not_computed", "{}"),
    ]),
    ("the study's statistics, steady state (the plots' statistics: lowering and lifting left out)", [
        ("steady distance m", "steady_distance_m", "{:.1f}"), ("steady samples", "steady_samples", "{}"),
        *[
            (f"{lab} {st}", f"{k}_ss_{st}", "{:.2f}")
            for k, lab in (("dzr_kn", "δZR kN"), ("dzf_kn", "δZF kN"), ("aid_mm", "AID mm"), ("iid_mm", "IID mm"),
                           ("fx_kn", "Fx kN"), ("fy_kn", "Fy kN"))
            for st in ("mean", "max", "min", "std")
        ],
    ]),
    ("the study's statistics, whole pass (lowered to raised)", [
        (f"{lab} {st}", f"{k}_{st}", "{:.2f}")
        for k, lab in (("dzr_kn", "δZR kN"), ("dzf_kn", "δZF kN"), ("aid_mm", "AID mm"), ("iid_mm", "IID mm"),
                       ("fx_kn", "Fx kN"), ("fy_kn", "Fy kN"))
        for st in ("mean", "max", "min", "std")
    ]),
    ("work", [
        ("work mode", "work_mode", "{}"), ("set depth mm", "set_depth_mm", "{:.0f}"),
        ("depth (controller) mm", "depth_mm_mean", "{:.1f}"), ("inside the band %", "in_band_share", "pct"),
        ("front slip %", "slip_front_mean", "pct"), ("rear slip %", "slip_rear_mean", "pct"),
        ("slip uses", "slip_basis", "{}"),
        ("fuel L", "fuel_l", "{:.2f}"), ("fuel L/ha", "fuel_l_ha", "{:.1f}"),
        ("drawbar energy kWh", "drawbar_energy_kwh", "{:.2f}"), ("drawbar kWh/L", "drawbar_kwh_l", "{:.2f}"),
        ("mean drawbar power kW", "dbp_kw_mean", "{:.1f}"), ("PDE %", "pde_mean", "pct"),
        ("work rate ha/h", "work_rate_ha_h", "{:.2f}"), ("specific draught kN/m", "specific_draught_kn_m", "{:.2f}"),
        ("soil resistance kN (at reference depth)", "soil_resistance_kn", "{:.2f}"),
        ("faults", "faults", "{}"), ("fault inputs", "fault_names", "{}"), ("samples missing", "samples_missing", "{}"),
        ("derived samples", "samples", "{}"), ("cell length m", "cell_m", "{:g}"),
    ]),
]  # fmt: skip


def _show_value(r: dict[str, Any], key: str, f: str) -> str:
    if f == "pos":
        lat, lon = r.get(f"{key}_lat_deg"), r.get(f"{key}_lon_deg")
        if lat is None or not math.isfinite(lat):
            return "-"
        return f"{lat:.7f}, {lon:.7f}"
    return _fmt(r.get(key), f)


def _show_table(
    rows: list[dict[str, Any]], title: str, more: list[tuple[str, list[tuple[str, str, str]]]] | None = None
) -> Table:
    t = Table(title=title, title_justify="left")
    t.add_column("", no_wrap=True)
    for r in rows:
        t.add_column(f"pass {r['id']}", justify="right")
    for heading, items in [*_SHOW, *(more or [])]:
        t.add_row(f"[bold]{heading}[/bold]", *([""] * len(rows)))
        for label, key, f in items:
            t.add_row(label, *(_show_value(r, key, f) for r in rows))
    return t


_DRAFT = (
    "the tractor's own draft (65093) beside tlog's draught Fx, from the recording",
    [
        ("65093 samples", "draft_samples", "{}"), ("tractor's draft kN", "draft_tractor_kn", "{:.2f}"),
        ("tlog's Fx kN", "draft_tlog_kn", "{:.2f}"), ("mean difference kN (tractor - tlog)", "draft_diff_kn", "{:.2f}"),
        ("correlation r", "draft_r", "{:.3f}"),
    ],
)  # fmt: skip


def _with_draft(db: str | None, row: dict[str, Any]) -> bool:
    """Add the side-by-side draughts to a pass's row from its session's files; False when they hold no 65093."""
    from sqlalchemy import text

    from logger.offline.draftcheck import pass_draft_agreement

    with open_engine(db).connect() as conn:
        paths = [
            r[0]
            for r in conn.execute(
                text(
                    "SELECT r.path FROM recording r JOIN pass p ON p.session_id = r.session_id "
                    "WHERE p.id = :i ORDER BY r.file_index"
                ),
                {"i": row["id"]},
            )
        ]
    a = pass_draft_agreement(paths, int(row["t_start_ns"]), int(row["t_end_ns"]))
    if a is None:
        return False
    row.update(
        draft_samples=a.samples, draft_tractor_kn=a.tractor_mean_kn, draft_tlog_kn=a.tlog_mean_kn,
        draft_diff_kn=a.mean_difference_kn, draft_r=a.correlation,
    )  # fmt: skip
    return True


@app.command("show")
def passes_show(
    pass_id: Annotated[int, typer.Argument(help="The pass's id (`tlog passes list`).")],
    db: DbOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table, csv or json.")] = "table",
) -> None:
    """One pass's full summary; where its recording holds the tractor's own
    draft (65093), its mean difference and correlation with tlog's draught."""
    _check_format(fmt)
    rows = _get(db, [pass_id])
    draft = _with_draft(db, rows[0])
    if fmt != "table":
        _emit_rows(rows, fmt, Console(), "")
        return
    console_out().print(_show_table(rows, f"pass {pass_id}", [_DRAFT] if draft else []))


@app.command("compare")
def passes_compare(
    pass_ids: Annotated[list[int], typer.Argument(help="Two or more pass ids.")],
    db: DbOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table, csv or json.")] = "table",
) -> None:
    """Passes side by side."""
    _check_format(fmt)
    if len(pass_ids) < 2:
        raise typer.BadParameter("give two or more pass ids", param_hint="PASS_IDS")
    rows = _get(db, pass_ids)
    if fmt != "table":
        _emit_rows(rows, fmt, Console(), "")
        return
    console_out().print(_show_table(rows, "passes " + ", ".join(map(str, pass_ids))))


# --- maps ------------------------------------------------------------------------
