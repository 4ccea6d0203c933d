"""One root for every tlog error, and the command line's one handler of it."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from logger.cli import app
from logger.offline.verify import VerifyError
from logger.runtime.sources import SourceError
from processing.config import ConfigError
from processing.errors import TlogError
from processing.maps import MapInputError
from processing.nmea import NmeaError
from schemas import DecodeError
from storage.mcap_scan import NotMcapError
from storage.recording import DiskSpaceLow
from storage.summary_db import DatabaseError


@pytest.mark.parametrize(
    ("cls", "builtin"),
    [
        (ConfigError, ValueError),
        (SourceError, RuntimeError),
        (DecodeError, ValueError),
        (DatabaseError, RuntimeError),
        (NotMcapError, ValueError),
        (VerifyError, ValueError),
        (DiskSpaceLow, RuntimeError),
        (NmeaError, ValueError),
        (MapInputError, ValueError),
    ],
)
def test_every_tlog_error_derives_from_tlog_error(cls: type[Exception], builtin: type[Exception]) -> None:
    assert issubclass(cls, TlogError) and issubclass(cls, builtin)


def test_a_tlog_error_from_any_command_is_its_message_and_exit_2(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import logger.cli.sim as sim

    def boom(*_a: object, **_k: object) -> None:
        raise DecodeError("tlog/t/pots/data: truncated message")

    monkeypatch.setattr(sim, "load_config", boom)
    r = CliRunner().invoke(app, ["sim", "compare"])
    assert r.exit_code == 2
    assert r.stderr.strip() == "tlog sim: tlog/t/pots/data: truncated message"
    assert r.exception is None or isinstance(r.exception, SystemExit)
