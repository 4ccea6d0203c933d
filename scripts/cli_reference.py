"""Write the manual's command-line reference from the Typer app, never by hand.

    python scripts/cli_reference.py            # writes docs/reference/cli/
    python scripts/cli_reference.py --check    # exit 1, naming the pages, where they are stale or missing

Walks the click command tree `typer.main.get_command(logger.cli.app.app)` gives: every
command and group, each with its usage, help, arguments and options (each parameter's own
help record, as `--help` prints it: names, type, help, default, required). One page per
top-level command (`tlog record` -> `record.md`; a group's subcommands on its page), and
`index.md` listing them all. Stale pages (a command removed) are reported by --check and
deleted by a write.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path
from typing import Any

import typer
import typer.main

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "reference" / "cli"
HEADER = "<!-- written by scripts/cli_reference.py from the Typer app: do not edit by hand -->"


def _clean(text: str | None) -> str:
    """Help text as Markdown: click's \\b paragraph markers dropped, indentation kept as written."""
    if not text:
        return ""
    lines = [line for line in text.strip().split("\n") if line.strip() != "\b"]
    return "\n".join(line.rstrip() for line in lines)


def _md(text: str) -> str:
    """One table cell: pipes escaped, lines joined."""
    return " ".join(text.split()).replace("|", "\\|")


def _is_group(cmd: Any) -> bool:
    return hasattr(cmd, "commands")


def _params(cmd: Any, ctx: typer.Context) -> list[str]:
    """The arguments' and options' tables, from each parameter's own help record (what `--help` prints)."""
    out: list[str] = []
    for kind, heading in (("argument", "argument"), ("option", "option")):
        rows = []
        for p in cmd.params:
            if p.param_type_name != kind or getattr(p, "hidden", False) or p.name == "help":
                continue
            record = p.get_help_record(ctx)
            names, helptext = record if record else (p.human_readable_name, "")
            rows.append(f"| `{names}` | {_md(helptext)} |")
        if rows:
            out += [f"**{heading.capitalize()}s**", "", f"| {heading} | help |", "| --- | --- |", *rows, ""]
    return out


def _command(cmd: Any, path: list[str], level: int, parent: typer.Context | None) -> list[str]:
    ctx = typer.Context(cmd, info_name=path[-1], parent=parent)
    name = " ".join(path)
    out = ["#" * level + f" `{name}`", ""]
    usage = " ".join(cmd.collect_usage_pieces(ctx))
    out += ["```text", f"{name} {usage}".rstrip(), "```", ""]
    helptext = _clean(cmd.help)
    if helptext:
        out += [helptext, ""]
    out += _params(cmd, ctx)
    if _is_group(cmd):
        subs = [(n, c) for n, c in sorted(cmd.commands.items()) if not c.hidden]
        if subs:
            out += ["| command | what |", "| --- | --- |"]
            out += [f"| [`{name} {n}`](#{_anchor([*path, n])}) | {_md(c.get_short_help_str(120))} |" for n, c in subs]
            out.append("")
        for n, c in subs:
            out += _command(c, [*path, n], min(level + 1, 6), ctx)
    return out


def _anchor(path: list[str]) -> str:
    """The anchor mkdocs' toc gives the heading `` `tlog a b` ``."""
    return "-".join(path)


def commands(cmd: Any, path: list[str]) -> list[list[str]]:
    """Every command's path, groups included, depth first."""
    out = [path]
    if _is_group(cmd):
        for n, c in sorted(cmd.commands.items()):
            if not c.hidden:
                out += commands(c, [*path, n])
    return out


def root_command() -> Any:
    """The `tlog` group, as click runs it."""
    from logger.cli.app import app

    return typer.main.get_command(app)


def pages() -> dict[str, str]:
    """File name -> the page's Markdown, for every top-level command and the index."""
    root = root_command()
    ctx = typer.Context(root, info_name="tlog")
    out: dict[str, str] = {}
    index = [HEADER, "", "# Command line", "", _clean(root.help), "", *_params(root, ctx)]
    index += ["Every command, each on the page of its top-level command:", "", "| command | what |", "| --- | --- |"]
    for n, c in sorted(root.commands.items()):
        if c.hidden:
            continue
        out[f"{n}.md"] = "\n".join([HEADER, "", *_command(c, ["tlog", n], 1, ctx)]).rstrip() + "\n"
        for sub in commands(c, ["tlog", n]):
            anchor = "" if len(sub) == 2 else "#" + _anchor(sub)
            target = root.commands[n]
            for part in sub[2:]:
                target = target.commands[part]
            index.append(f"| [`{' '.join(sub)}`]({n}.md{anchor}) | {_md(target.get_short_help_str(120))} |")
    out["index.md"] = "\n".join(index).rstrip() + "\n"
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 where a page is stale or missing")
    a = ap.parse_args(argv)
    want = pages()
    have = {p.name: p.read_text() for p in a.out.glob("*.md")} if a.out.is_dir() else {}
    stale = sorted(n for n in want if have.get(n) != want[n])
    extra = sorted(n for n in have if n not in want)
    if a.check:
        for n in stale:
            old = have.get(n, "").splitlines(keepends=True)
            sys.stdout.writelines(difflib.unified_diff(old, want[n].splitlines(keepends=True), f"{n} (committed)",
                                                       f"{n} (from the app)", n=1))  # fmt: skip
        for n in stale:
            print(f"{a.out / n}: {'stale' if n in have else 'missing'}")
        for n in extra:
            print(f"{a.out / n}: no such command")
        return 1 if stale or extra else 0
    a.out.mkdir(parents=True, exist_ok=True)
    for n in extra:
        (a.out / n).unlink()
    for n in stale:
        (a.out / n).write_text(want[n])
    print(f"{a.out}: {len(want)} pages, {len(stale)} written, {len(extra)} removed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
