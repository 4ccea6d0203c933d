"""The manual: built with warnings as errors, the command-line reference covering every
command, every table of figures still the one its JSON gives, the technician's quick
start run on the simulated tractor, and one version everywhere."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
QUICK_START = ROOT / "docs" / "technician" / "quick-start.md"


def _script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec and spec.loader
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    return mod


def _build(cwd: Path, site: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    return subprocess.run([str(BIN / "mkdocs"), "build", "--strict", "--site-dir", str(site)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


def _copy_docs(tmp_path: Path) -> Path:
    tree = tmp_path / "tree"
    shutil.copytree(ROOT / "docs", tree / "docs")
    for f in ("mkdocs.yml", "CHANGELOG.md", "README.md"):
        shutil.copy(ROOT / f, tree / f)
    return tree


def test_the_manual_builds_with_warnings_as_errors(tmp_path: Path) -> None:
    r = _build(ROOT, tmp_path / "site")
    assert r.returncode == 0, r.stderr
    for page in ("index.html", "technician/quick-start/index.html", "reference/cli/record/index.html",
                 "changelog/index.html"):  # fmt: skip
        assert (tmp_path / "site" / page).is_file(), page
    # the changelog page is CHANGELOG.md itself
    assert "Documentation people can find their way in" in (tmp_path / "site/changelog/index.html").read_text()


@pytest.mark.parametrize(
    "damage, named",
    [
        ("[the valve](no-such-page.md)", "no-such-page.md"),
        ("[the valve](display.md#no-such-heading)", "no-such-heading"),
    ],
)
def test_a_broken_link_fails_the_build(tmp_path: Path, damage: str, named: str) -> None:
    tree = _copy_docs(tmp_path)
    page = tree / "docs" / "technician" / "faults.md"
    page.write_text(page.read_text() + f"\nSee {damage}.\n")
    r = _build(tree, tmp_path / "site")
    assert r.returncode != 0
    assert named in r.stderr


def test_a_page_left_out_of_the_navigation_fails_the_build(tmp_path: Path) -> None:
    tree = _copy_docs(tmp_path)
    (tree / "docs" / "technician" / "orphan.md").write_text("# Nobody links here\n")
    r = _build(tree, tmp_path / "site")
    assert r.returncode != 0 and "orphan.md" in r.stderr


def _all_commands() -> list[list[str]]:
    """Every command and group of the program, walked here on its own (not by the generator)."""
    import typer.main

    from logger.cli.app import app

    out: list[list[str]] = []

    def walk(cmd: object, path: list[str]) -> None:
        out.append(path)
        for name, sub in sorted(getattr(cmd, "commands", {}).items()):
            if not sub.hidden:
                walk(sub, [*path, name])

    walk(typer.main.get_command(app), ["tlog"])
    return out


def test_the_cli_reference_has_a_page_for_every_command_and_is_current() -> None:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "cli_reference.py"), "--check"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    cli = ROOT / "docs" / "reference" / "cli"
    commands = _all_commands()
    assert len(commands) > 40  # the groups' subcommands too
    for path in commands[1:]:
        page = (cli / f"{path[1]}.md").read_text()
        assert re.search(rf"^#+ `{re.escape(' '.join(path))}`$", page, re.M), f"{' '.join(path)} has no heading"
        if len(path) > 2:
            assert f"`{' '.join(path)}`" in (cli / "index.md").read_text()
    # every option of `tlog record` is on its page, with its help
    import typer
    import typer.main

    from logger.cli.app import app

    record = typer.main.get_command(app).commands["record"]  # type: ignore[attr-defined]
    page = (cli / "record.md").read_text()
    for p in record.params:
        if p.param_type_name == "option":
            assert f"`{p.opts[0]}" in page, p.opts[0]
            assert " ".join(p.help.split())[:40] in page, p.opts[0]


def test_a_command_without_a_page_fails_the_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref = _script("cli_reference")
    out = tmp_path / "cli"
    assert ref.main(["--out", str(out)]) == 0
    assert ref.main(["--out", str(out), "--check"]) == 0
    from logger.cli.app import app

    @app.command("zz-new-command")
    def zz_new_command() -> None:
        """A command added after the reference was written."""

    try:
        capsys.readouterr()
        assert ref.main(["--out", str(out), "--check"]) == 1
        assert "zz-new-command.md: missing" in capsys.readouterr().out
    finally:
        app.registered_commands.pop()
    (out / "gone.md").write_text("# `tlog gone`\n")
    assert ref.main(["--out", str(out), "--check"]) == 1
    assert "gone.md: no such command" in capsys.readouterr().out


def test_every_table_of_figures_is_the_one_its_json_gives(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fig = _script("figures")
    assert fig.main(["--check"]) == 0, capsys.readouterr().out
    names = {e["name"] for e in fig.load()}
    assert {"compare", "compare-guarantee-depth", "compare-guarantee-fuel", "validate", "bench-inputs"} <= names
    # a figure changed in a JSON source: its table no longer matches
    tree = _copy_docs(tmp_path)
    fig.ROOT, fig.MANIFEST = tree, tree / "docs" / "figures" / "figures.toml"
    src = tree / "docs" / "figures" / "bench-inputs.json"
    doc = json.loads(src.read_text())
    doc["nmea_lines_per_s"] = 2 * doc["nmea_lines_per_s"] + 1000
    src.write_text(json.dumps(doc))
    capsys.readouterr()
    assert fig.main(["--check"]) == 1
    assert "tables:bench-inputs does not match" in capsys.readouterr().out
    assert fig.main([]) == 0 and fig.main(["--check"]) == 0  # written again from the JSON, it matches


def _console_commands(page: Path) -> list[str]:
    """The `$ ` lines of every ```console or ```shell-session block on a page."""
    out, inside = [], False
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            inside = line.strip() in ("```console", "```shell-session") if not inside else False
            continue
        if inside and line.startswith("$ "):
            out.append(line[2:])
    return out


def test_the_technicians_quick_start_runs_on_the_simulated_tractor(tmp_path: Path) -> None:
    commands = _console_commands(QUICK_START)
    assert len(commands) >= 5 and any(c.startswith("tlog record") for c in commands)
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}
    outputs = []
    for c in commands:
        r = subprocess.run(["bash", "-c", c], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, f"{c}\n{r.stdout}\n{r.stderr}"
        outputs.append(r.stdout)
    version = importlib.metadata.version("tlog")
    assert outputs[commands.index("tlog --version")].strip() == f"tlog {version}"
    verify = next(o for c, o in zip(commands, outputs, strict=True) if c.startswith("tlog verify"))
    assert "verified: all" in verify
    listed = next(o for c, o in zip(commands, outputs, strict=True) if c.startswith("tlog passes list"))
    assert "1 pass(es)" in listed
    # the recording names the version that made it
    from mcap.reader import make_reader

    (mcap,) = sorted((tmp_path / "recordings").glob("*.mcap"))
    with mcap.open("rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert meta["tlog.recording"]["tlog_version"] == version


def test_one_version_everywhere() -> None:
    import processing

    version = importlib.metadata.version("tlog")
    assert processing.__version__ == version
    r = subprocess.run([str(BIN / "tlog"), "--version"], capture_output=True, text=True)
    assert r.stdout.strip() == f"tlog {version}"
    releases = re.findall(r"^## (\d+\.\d+\.\d+)", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert releases and releases[0] == version


def test_the_readmes_links_lead_to_files_that_exist() -> None:
    """README.md is outside the manual's build: its relative links and pictures checked here."""
    for readme in (ROOT / "README.md", ROOT / "deploy" / "README.md"):
        targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", readme.read_text())
        local = [t for t in targets if "://" not in t]
        assert local, readme
        for t in local:
            assert (readme.parent / t).exists(), f"{readme.name}: {t}"
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250
