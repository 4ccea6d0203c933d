"""Where the web app listens, its token, and the command that starts it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from logger.agronomy.web.app import COOKIE, ServeOptions, create_app
from logger.agronomy.web.db import ServeError
from logger.agronomy.web.server import DEFAULT_LISTEN, is_loopback, options_for, parse_listen, read_token

TOKEN = "a-token-of-24-characters"


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("127.0.0.1:8765", ("127.0.0.1", 8765)), ("localhost:9000", ("localhost", 9000)), ("[::1]:8080", ("::1", 8080)),
        (":7000", ("127.0.0.1", 7000)), ("10.0.0.5", ("10.0.0.5", 8765)), ("0.0.0.0:80", ("0.0.0.0", 80)),
    ],
)  # fmt: skip
def test_listen_addresses_parse(text: str, expect: tuple[str, int]) -> None:
    assert parse_listen(text) == expect


@pytest.mark.parametrize("text", ["127.0.0.1:http", "::1:80", "[::1", "host:70000"])
def test_bad_listen_addresses_say_why(text: str) -> None:
    with pytest.raises(ServeError, match="--listen"):
        parse_listen(text)


def test_loopback_is_told_apart() -> None:
    assert DEFAULT_LISTEN.startswith("127.0.0.1:")
    for h in ("127.0.0.1", "127.3.2.1", "::1", "localhost"):
        assert is_loopback(h), h
    for h in ("0.0.0.0", "::", "10.1.2.3", "192.168.1.10"):
        assert not is_loopback(h), h


def test_beyond_loopback_needs_a_token(season: SimpleNamespace, tmp_path: Path) -> None:
    with pytest.raises(ServeError, match=r"not a loopback address.*--token"):
        options_for(season.db, "0.0.0.0:8765")
    o = options_for(season.db, "0.0.0.0:8765", token=TOKEN)
    assert (o.host, o.port, o.token) == ("0.0.0.0", 8765, TOKEN)
    f = tmp_path / "token"
    f.write_text(TOKEN + "\n")
    assert options_for(season.db, "192.168.1.10:80", token_file=f).token == TOKEN
    assert options_for(season.db).token is None  # loopback: no token needed
    with pytest.raises(ServeError, match="too short"):
        read_token("short", None)
    (tmp_path / "empty").write_text("")
    with pytest.raises(ServeError, match="is empty"):
        read_token(None, tmp_path / "empty")
    with pytest.raises(ServeError, match="not both"):
        read_token(TOKEN, f)
    with pytest.raises(ServeError, match="no such folder"):
        options_for(season.db, recordings=tmp_path / "nowhere")


def test_with_a_token_every_request_carries_it(season: SimpleNamespace) -> None:
    from starlette.testclient import TestClient

    app = create_app(ServeOptions(db=season.db, recordings=season.folder, token=TOKEN))
    with TestClient(app) as c:
        for path in ("/api/v1/fields", "/api/v1/passes/1", "/api/v1/openapi.json", "/static/app.js"):
            r = c.get(path)
            assert r.status_code == 401 and "token" in r.json()["detail"], path
            assert r.headers["www-authenticate"].startswith("Bearer")
        assert (
            c.get("/api/v1/fields", headers={"Authorization": "Bearer wrong-token-of-some-length"}).status_code == 401
        )
        ok = c.get("/api/v1/fields", headers={"Authorization": f"Bearer {TOKEN}"})
        assert ok.status_code == 200 and ok.json()
        doc = c.get("/api/v1/openapi.json", headers={"Authorization": f"Bearer {TOKEN}"}).json()
        assert doc["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
        # the page: a sign-in form (401) until the token is given; then a cookie carries it
        page = c.get("/")
        assert page.status_code == 401 and "<form" in page.text
        bad = c.post("/login", data={"token": "not-it-not-it-not-it"}, follow_redirects=False)
        assert bad.status_code == 401 and COOKIE not in bad.headers.get("set-cookie", "")
        good = c.post("/login", data={"token": TOKEN}, follow_redirects=False)
        assert good.status_code == 303 and "httponly" in good.headers["set-cookie"].lower()
        assert c.get("/").status_code == 200  # the client keeps the cookie
        assert c.get("/api/v1/fields").status_code == 200


def _serve(*args: str) -> Any:
    from typer.testing import CliRunner

    from logger.cli import app

    return CliRunner().invoke(app, ["serve", *args])


def test_the_command_refuses_to_serve_beyond_loopback_without_a_token(season: SimpleNamespace) -> None:
    r = _serve("--db", season.db, "--listen", "0.0.0.0:0")
    assert r.exit_code == 2 and "not a loopback address" in r.output and "--token" in r.output


def test_the_command_says_what_is_wrong_with_the_database(tmp_path: Path) -> None:
    r = _serve("--db", str(tmp_path / "none.sqlite"))
    assert r.exit_code == 2 and "tlog serve: no summary database at" in r.output
    assert "Traceback" not in r.output
    r = _serve("--db", str(tmp_path / "none.sqlite"), "--recordings", str(tmp_path / "nowhere"))
    assert r.exit_code == 2 and "no such folder" in r.output


def test_a_token_server_on_loopback_refuses_requests_without_it(season: SimpleNamespace) -> None:
    import socket
    import time
    import urllib.error
    import urllib.request

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(
        [str(Path(sys.executable).parent / "tlog"), "serve", "--db", season.db, "--listen", f"127.0.0.1:{port}",
         "--token", TOKEN], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        base = f"http://127.0.0.1:{port}/api/v1/info"
        deadline = time.monotonic() + 30
        code: Any = None
        while time.monotonic() < deadline:
            try:
                urllib.request.urlopen(base, timeout=2)
                code = 200
                break
            except urllib.error.HTTPError as e:
                code = e.code
                e.close()
                break
            except OSError:
                time.sleep(0.2)
        assert code == 401
        req = urllib.request.Request(base, headers={"Authorization": f"Bearer {TOKEN}"})
        with urllib.request.urlopen(req, timeout=5) as r:
            assert r.status == 200
    finally:
        proc.terminate()
        proc.wait(timeout=10)
