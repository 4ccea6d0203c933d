"""``tlog config``: check and show tractor configurations."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from logger.cli.common import EXIT_USAGE, strict_json
from logger.runtime.configfile import load_config_file
from processing.config import Config, as_plain, load_preset, preset_names, preset_text

app = typer.Typer(help="Check and show tractor configurations.", no_args_is_help=True)


def _describe(cfg: Config) -> str:
    return (
        f"tractor {cfg.tractor.name!r}, implement {cfg.implement.name!r} "
        f"({cfg.implement.width_m:g} m, {cfg.implement.tines} tines), "
        f"{len(cfg.sensors)} channels, work mode {cfg.control.work_mode} at {cfg.control.set_depth_mm:g} mm, "
        f"identity {cfg.identity()}"
    )


@app.command("check")
def config_check(file: Annotated[Path, typer.Argument(help="A TOML configuration file.")]) -> None:
    """Validate a configuration file; exit 2 with every problem named if it is not usable."""
    cfg = load_config_file(file)
    typer.echo(f"OK {file}: {_describe(cfg)}")


@app.command("show")
def config_show(
    preset: Annotated[str, typer.Option(help=f"Preset to show ({', '.join(preset_names())}).")] = "mf8480",
    file: Annotated[Optional[Path], typer.Option(help="Show this file instead of a preset.")] = None,
    fmt: Annotated[str, typer.Option("--format", help="toml (the text) or json (validated values).")] = "toml",
) -> None:
    """Print a preset (or a file) as TOML, or its validated values as JSON."""
    if file is not None:
        cfg = load_config_file(file)
        text = cfg.text
    else:
        text = preset_text(preset)
        cfg = load_preset(preset)
    if fmt == "toml":
        typer.echo(text, nl=False)
    elif fmt == "json":
        typer.echo(strict_json(as_plain(cfg), indent=2))
    else:
        typer.echo(f"unknown format {fmt!r}: use toml or json", err=True)
        raise typer.Exit(EXIT_USAGE)
