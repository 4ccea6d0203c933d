"""The fleet's commands: tlog sync, tlog fleet acl and status, tlog node router's checks."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import zenoh
from typer.testing import CliRunner

from logger.cli import app
from logger.fleet.office import OfficeNode
from tests.logger.fleet.conftest import PASSWORDS


def _pw(tmp_path: Path, user: str, text: str | None = None) -> Path:
    p = tmp_path / f"{user}.pw"
    p.write_text((PASSWORDS[user] if text is None else text) + "\n")
    return p


def test_tlog_sync_sends_everything_once_and_says_the_office_is_complete(
    router: SimpleNamespace, open_office: Callable[[], zenoh.Session], pg_url: str, t1_dir: Path, tmp_path: Path
) -> None:
    office = OfficeNode(open_office(), tmp_path / "office", pg_url, flush_s=0.2)
    try:
        args = ["sync", "--connect", router.endpoint, "--user", "t1", "--password-file", str(_pw(tmp_path, "t1")),
                "--out", str(t1_dir), "--settle", "0"]
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 0, r.output
        assert "2 of 2 pass(es) sent (2 new" in r.output and "3 sent" in r.output and "office complete" in r.output
        again = CliRunner().invoke(app, [*args, "--format", "json"])
        assert again.exit_code == 0, again.output
        rep = json.loads(again.output)
        assert (rep["passes_sent"], rep["files_sent"], rep["files_have"], rep["complete"]) == (0, 0, 3, True)
        time.sleep(0.5)
        st = CliRunner().invoke(app, ["fleet", "status", "--db", pg_url, "--format", "json"])
        assert st.exit_code == 0, st.output
        (row,) = json.loads(st.output)
        assert (row["tractor"], row["passes"], row["files"], row["pending_files"]) == ("t1", 2, 3, 0)
        table = CliRunner().invoke(app, ["fleet", "status", "--db", pg_url])
        assert table.exit_code == 0 and "t1" in table.output and "tlog fleet status" in table.output
    finally:
        office.close()


def test_tlog_sync_with_a_wrong_password_or_no_office_fails_clearly(
    router: SimpleNamespace, t1_dir: Path, tmp_path: Path
) -> None:
    wrong = CliRunner().invoke(app, ["sync", "--connect", router.endpoint, "--user", "t1", "--password-file",
                                     str(_pw(tmp_path, "t1", "not-it")), "--out", str(t1_dir), "--wait", "1"])
    assert wrong.exit_code == 1 and "office NOT complete" in wrong.output
    nofile = CliRunner().invoke(app, ["sync", "--connect", router.endpoint, "--user", "t1", "--password-file",
                                      str(tmp_path / "absent.pw"), "--out", str(t1_dir)])
    assert nofile.exit_code == 2 and "password file" in nofile.output


def test_tlog_fleet_acl_writes_the_rules_the_router_takes(users_file: Path, tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["fleet", "acl", "--users", str(users_file)])
    assert r.exit_code == 0, r.output
    acl = json.loads(r.output)
    assert acl["default_permission"] == "deny"
    assert sorted(s["usernames"][0] for s in acl["subjects"]) == ["office", "t1", "t2", "t3"]
    own = next(x for x in acl["rules"] if x["id"] == "t2-in")
    assert own["key_exprs"] == ["tlog/t2/**"] and "put" in own["messages"] and own["flows"] == ["ingress"]
    bad = tmp_path / "bad.txt"
    bad.write_text("t1\n")
    r2 = CliRunner().invoke(app, ["node", "router", "--listen", "tcp/127.0.0.1:1", "--users", str(bad)])
    assert r2.exit_code == 2 and "bad.txt:1: not user:password" in r2.output
