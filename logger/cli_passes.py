"""``tlog reindex``, ``tlog passes list|show|compare`` and ``tlog map``: the
agronomist's side, over the summary database."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any, Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from logger.cli import app
from logger.cli_record import CellMOption

EXIT_FAILED = 1
EXIT_USAGE = 2
passes_app = typer.Typer(help="Browse and compare the passes in the summary database.", no_args_is_help=True)
app.add_typer(passes_app, name="passes")

DbOption = Annotated[
    Optional[str],
    typer.Option(
        "--db",
        help="Summary database: a path or SQLAlchemy URL (default: $TLOG_DB, else recordings/tlog.sqlite).",
    ),
]


def _console() -> Console:
    """Standard output; wide enough for the tables when it is not a terminal (a file, a pipe)."""
    c = Console()
    return c if c.is_terminal else Console(width=200)


def _db(db: str | None) -> str:
    return db or os.environ.get("TLOG_DB") or str(Path("recordings") / "tlog.sqlite")


def _engine(db: str | None, must_exist: bool = True) -> Any:
    from storage.summary_db import DatabaseError, open_db

    target = _db(db)
    if must_exist and "://" not in target and not Path(target).exists():
        typer.echo(f"no summary database at {target} (record with `tlog record`, or `tlog reindex FILE...`)", err=True)
        raise typer.Exit(EXIT_FAILED)
    try:
        return open_db(target)
    except DatabaseError as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(EXIT_FAILED) from None


def _time_arg(text: str | None, name: str) -> int | None:
    """An ISO date or date-time (UTC unless it says otherwise) as ns."""
    if text is None:
        return None
    try:
        d = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise typer.BadParameter(
            f"{text!r}: use a date or date-time, e.g. 2026-06-01 or 2026-06-01T14:00", param_hint=name
        ) from None
    if d.tzinfo is None:
        d = d.replace(tzinfo=UTC)
    return int(d.timestamp() * 1e9)


def _iso(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S")


def _files(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            out += sorted(q for q in p.glob("*.mcap"))
        else:
            out.append(p)
    return out


@app.command("reindex")
def reindex_cmd(
    files: Annotated[list[Path], typer.Argument(help="MCAP files or folders of them (a session's files together).")],
    db: DbOption = None,
    cell_m: CellMOption = 5.0,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Rebuild the pass summaries and map cells of recordings from their MCAP
    files. Idempotent: unchanged passes are left as they are."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from logger.passes import reindex

    paths = _files(files)
    missing = [p for p in paths if not p.exists()]
    for p in missing:
        typer.echo(f"{p}: no such file", err=True)
    paths = [p for p in paths if p.exists()]
    if not paths:
        typer.echo("nothing to reindex", err=True)
        raise typer.Exit(EXIT_FAILED)
    engine = _engine(db, must_exist=False)
    err = Console(stderr=True, width=None if Console(stderr=True).is_terminal else 200)
    t0 = time.perf_counter()
    total = sum(p.stat().st_size for p in paths)
    done: dict[str, int] = {}
    with Progress(
        TextColumn("{task.description}"), BarColumn(), TimeRemainingColumn(), console=err, disable=quiet, transient=True
    ) as prog:
        task = prog.add_task("reindexing", total=total)

        def progress(path: str, at: int, size: int) -> None:
            done[path] = at
            prog.update(task, completed=sum(done.values()), description=f"reindexing {Path(path).name}")

        report = reindex(engine, paths, cell_m, progress)
    wall = time.perf_counter() - t0
    c = report.counts
    console = _console()
    for f in report.files:
        for w in f.warnings:
            err.print(f"warning: {w}", highlight=False, soft_wrap=True)
        if f.error:
            err.print(f"error: {f.error}", highlight=False, soft_wrap=True)
    console.print(
        f"{len(paths)} file(s), {report.recorded_s:.0f} s recorded, in {wall:.2f} s: {report.passes} pass(es), "
        f"{report.cells} cells; {c.inserted} new, {c.updated} updated, {c.unchanged} unchanged, "
        f"{c.deleted} removed -> {_db(db)}",
        highlight=False,
        soft_wrap=True,
    )
    if missing or any(f.error for f in report.files):
        raise typer.Exit(EXIT_FAILED)


# --- passes ----------------------------------------------------------------------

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
        return _iso(int(v))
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
        nan_free = [{k: (None if v != v else v) for k, v in r.items()} for r in rows]  # NaN != NaN
        sys.stdout.write(json.dumps(nan_free, separators=(",", ":")) + "\n")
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


@passes_app.command("list")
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
    f = PassFilter(field, _time_arg(since, "--since"), _time_arg(until, "--until"), mode)
    columns = None if fmt != "table" else [k for _n, k, _f in _LIST]
    rows = list_passes(_engine(db), f, columns)
    _emit_rows(rows, fmt, _console(), f"{len(rows)} pass(es) in {_db(db)}")


def _get(db: str | None, ids: list[int]) -> list[dict[str, Any]]:
    from storage.summary_db import PassFilter, list_passes

    rows = {r["id"]: r for r in list_passes(_engine(db), PassFilter(ids=tuple(ids)))}
    absent = [i for i in ids if i not in rows]
    if absent:
        typer.echo(f"no pass {', '.join(map(str, absent))} in {_db(db)} (`tlog passes list` shows the ids)", err=True)
        raise typer.Exit(EXIT_FAILED)
    return [rows[i] for i in ids]


#: the full summary's sections: (heading, [(label, key, format)])
_SHOW: list[tuple[str, list[tuple[str, str, str]]]] = [
    ("pass", [
        ("field", "field", "{}"), ("tractor", "tractor", "{}"), ("pass in session", "number", "{}"),
        ("start (UTC)", "t_start_ns", "time"), ("end (UTC)", "t_end_ns", "time"),
        ("duration s", "duration_s", "{:.1f}"), ("distance m", "distance_m", "{:.1f}"),
        ("area ha", "area_ha", "{:.4f}"), ("mean speed m/s", "speed_mean_m_s", "{:.2f}"),
        ("start lat, lon", "start", "pos"), ("end lat, lon", "end", "pos"), ("GNSS fixes", "gnss_fixes", "{}"),
        ("ended by", "ended_by", "{}"), ("file", "file", "{}"),
    ]),
    ("the study's statistics", [
        (f"{lab} {st}", f"{k}_{st}", "{:.2f}")
        for k, lab in (("dzr_kn", "δZR kN"), ("dzf_kn", "δZF kN"), ("aid_mm", "AID mm"), ("iid_mm", "IID mm"),
                       ("fx_kn", "Fx kN"), ("fy_kn", "Fy kN"))
        for st in ("mean", "max", "min", "std")
    ]),
    ("work", [
        ("work mode", "work_mode", "{}"), ("set depth mm", "set_depth_mm", "{:.0f}"),
        ("depth (controller) mm", "depth_mm_mean", "{:.1f}"), ("inside the band %", "in_band_share", "pct"),
        ("front slip %", "slip_front_mean", "pct"), ("rear slip %", "slip_rear_mean", "pct"),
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


def _show_table(rows: list[dict[str, Any]], title: str) -> Table:
    t = Table(title=title, title_justify="left")
    t.add_column("", no_wrap=True)
    for r in rows:
        t.add_column(f"pass {r['id']}", justify="right")
    for heading, items in _SHOW:
        t.add_row(f"[bold]{heading}[/bold]", *([""] * len(rows)))
        for label, key, f in items:
            t.add_row(label, *(_show_value(r, key, f) for r in rows))
    return t


@passes_app.command("show")
def passes_show(
    pass_id: Annotated[int, typer.Argument(help="The pass's id (`tlog passes list`).")],
    db: DbOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table, csv or json.")] = "table",
) -> None:
    """One pass's full summary."""
    _check_format(fmt)
    rows = _get(db, [pass_id])
    if fmt != "table":
        _emit_rows(rows, fmt, Console(), "")
        return
    _console().print(_show_table(rows, f"pass {pass_id}"))


@passes_app.command("compare")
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
    _console().print(_show_table(rows, "passes " + ", ".join(map(str, pass_ids))))


# --- maps ------------------------------------------------------------------------


@app.command("map")
def map_cmd(
    out: Annotated[Path, typer.Option(help="The map: .geojson, .html or .png.")],
    layer: Annotated[str, typer.Option(help="What to map (see --help for the layers).")] = "soil-resistance",
    field: Annotated[Optional[str], typer.Option(help="The passes of this field.")] = None,
    pass_ids: Annotated[Optional[list[int]], typer.Option("--pass", help="This pass (repeatable).")] = None,
    since: Annotated[Optional[str], typer.Option(help="Passes starting at or after (UTC).")] = None,
    until: Annotated[Optional[str], typer.Option(help="Passes starting before (UTC).")] = None,
    db: DbOption = None,
) -> None:
    """A map of the passes' cells, coloured by a layer: soil-resistance,
    draught, specific-draught, depth, depth-error, slip, fuel, altitude, pitch,
    roughness, sinkage."""
    from logger.maps import LAYERS, map_data, write_geojson, write_html, write_png
    from storage.summary_db import PassFilter, cells_for, list_passes

    if layer not in LAYERS:
        raise typer.BadParameter(f"{layer!r}: layers are {', '.join(LAYERS)}", param_hint="--layer")
    suffix = out.suffix.lower()
    if suffix not in (".geojson", ".json", ".html", ".png"):
        raise typer.BadParameter(f"{out}: the map is written as .geojson, .html or .png", param_hint="--out")
    engine = _engine(db)
    err = Console(stderr=True)
    t0 = time.perf_counter()
    with err.status("reading the cells", spinner="dots"):
        rows = list_passes(
            engine,
            PassFilter(field, _time_arg(since, "--since"), _time_arg(until, "--until"), ids=tuple(pass_ids or ())),
        )
        if pass_ids:
            found = {r["id"] for r in rows}
            absent = [i for i in pass_ids if i not in found]
            if absent:
                typer.echo(f"no pass {', '.join(map(str, absent))} in {_db(db)}", err=True)
                raise typer.Exit(EXIT_FAILED)
        if not rows:
            typer.echo("no passes match: nothing to map", err=True)
            raise typer.Exit(EXIT_FAILED)
        cells = cells_for(engine, [r["id"] for r in rows])
        width = {r["id"]: (r["area_ha"] * 10_000.0 / r["distance_m"]) if r["distance_m"] else 3.0 for r in rows}
        data = map_data(cells, width, layer)
    no_gnss = [r["id"] for r in rows if r["gnss_fixes"] == 0]
    if no_gnss:
        err.print(
            f"pass(es) {', '.join(map(str, no_gnss))} have no GNSS position: not on the map",
            highlight=False,
            soft_wrap=True,
        )
    if not len(data):
        typer.echo("no cell has a position: nothing to map", err=True)
        raise typer.Exit(EXIT_FAILED)
    title = f"tlog: {layer}" + (f", field {field}" if field else "") + f", {len(rows)} pass(es)"
    with err.status(f"writing {out}", spinner="dots"):
        if suffix in (".geojson", ".json"):
            extra = {
                r["id"]: {"field": r["field"], "pass_number": r["number"], "work_mode": r["work_mode"]} for r in rows
            }
            n = write_geojson(data, out, extra)
        elif suffix == ".html":
            n = write_html(data, out, title)
        else:
            n = write_png(data, out, title)
    Console().print(
        f"{n} cells of {len(rows)} pass(es) -> {out} ({time.perf_counter() - t0:.2f} s)"
        + (f"; {data.unplaced} cells without a position left out" if data.unplaced else ""),
        highlight=False,
    )
