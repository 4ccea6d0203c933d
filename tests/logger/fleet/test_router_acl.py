"""The office router: users and passwords, and the access-control rules."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import pytest
import zenoh

from logger.fleet.config import (
    Credentials,
    FleetError,
    RouterOptions,
    fleet_acl,
    office_bus,
    read_users,
    router_bus,
    tractor_bus,
)
from logger.fleet.router import FleetRouter
from logger.runtime import bus


def _collect(session: zenoh.Session, key: str) -> list[str]:
    got: list[str] = []
    session.declare_subscriber(key, lambda s: got.append(f"{s.key_expr}={s.payload.to_bytes().decode()}"))
    return got


def _wait(cond: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def test_a_wrong_password_and_no_credentials_are_refused(router: SimpleNamespace) -> None:
    for c in (Credentials("t1", "not-its-password"), Credentials("nobody", "x"), None):
        cfg = bus.BusConfig(connect=(router.endpoint,), mode="client",
                            extra=tractor_bus("t1", (), None).extra | (
                                {"transport/auth/usrpwd/user": json.dumps(c.user),
                                 "transport/auth/usrpwd/password": json.dumps(c.password)} if c else {}))
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            bus.open_session(cfg).close()


def test_a_tractor_puts_only_under_its_own_keys(
    open_tractor: Callable[..., zenoh.Session], open_office: Callable[[], zenoh.Session]
) -> None:
    office = open_office()
    got = _collect(office, "tlog/**")
    a = open_tractor("t1")
    time.sleep(0.5)
    a.put("tlog/t1/pots/data", b"own")
    a.put("tlog/t2/pots/data", b"forged")  # tractor t1 publishing as t2
    a.put("elsewhere/x", b"outside")
    assert _wait(lambda: "tlog/t1/pots/data=own" in got)
    time.sleep(0.5)
    assert got == ["tlog/t1/pots/data=own"]


def test_a_tractor_cannot_subscribe_to_another_tractors_data(
    open_tractor: Callable[..., zenoh.Session], open_office: Callable[[], zenoh.Session]
) -> None:
    office = open_office()
    seen_by_office = _collect(office, "tlog/**")
    t1, t2 = open_tractor("t1"), open_tractor("t2")
    spy = _collect(t2, "tlog/t1/**")  # t2 listening to t1
    spy_all = _collect(t2, "tlog/**")
    own_control = _collect(t1, "tlog/t1/control/**")
    time.sleep(0.5)
    t1.put("tlog/t1/derived/state", b"d")
    office.put("tlog/t1/control/request", b"depth")  # the office may send t1 its control keys
    office.put("tlog/t1/derived/state", b"fake")  # but put nothing else under a tractor's keys
    assert _wait(lambda: own_control == ["tlog/t1/control/request=depth"])
    assert _wait(lambda: "tlog/t1/derived/state=d" in seen_by_office)
    time.sleep(0.5)
    assert spy == [] and spy_all == []
    assert own_control == ["tlog/t1/control/request=depth"]


def test_a_tractor_queries_only_its_own_sync_keys(
    open_tractor: Callable[..., zenoh.Session], open_office: Callable[[], zenoh.Session]
) -> None:
    office = open_office()
    office.declare_queryable("tlog/*/_sync/**", lambda q: q.reply(q.key_expr, str(q.key_expr).encode()))
    t1 = open_tractor("t1")
    time.sleep(0.5)
    own = [r.ok.payload.to_bytes() for r in t1.get("tlog/t1/_sync/passes/have", timeout=3) if r.ok]
    other = [r.ok.payload.to_bytes() for r in t1.get("tlog/t2/_sync/passes/have", timeout=3) if r.ok]
    assert own == [b"tlog/t1/_sync/passes/have"]
    assert other == []


def test_the_users_file_and_acl_are_checked_before_anything_listens(tmp_path: Path) -> None:
    bad = tmp_path / "users.txt"
    bad.write_text("t1:pw\nno-colon-here\nt1:again\n")
    with pytest.raises(FleetError) as e:
        read_users(bad)
    assert "users.txt:2: not user:password" in str(e.value) and "users.txt:3: user 't1' a second time" in str(e.value)
    with pytest.raises(FleetError, match=r"(no such|No such) file"):
        router_bus(RouterOptions(("tcp/127.0.0.1:1",), tmp_path / "absent.txt"))
    good = tmp_path / "u.txt"
    good.write_text("t1:pw\noffice:po\n")
    acl = tmp_path / "acl.json5"
    acl.write_text("not json")
    with pytest.raises(FleetError, match="not Zenoh's access_control"):
        router_bus(RouterOptions(("tcp/127.0.0.1:1",), good, acl))
    with pytest.raises(FleetError, match="tractor id"):
        fleet_acl(["T 1"])
    with pytest.raises(FleetError, match="both a tractor and the office"):
        fleet_acl(["office"])


def test_an_acl_file_written_by_hand_is_the_one_applied(users_file: Path, tmp_path: Path) -> None:
    """A JSON5 file (comments allowed) that lets t1 put nothing: its put is dropped."""
    from tests.logger.fleet.conftest import creds, free_port

    acl = fleet_acl(["t2", "t3"])
    acl_file = tmp_path / "acl.json5"
    acl_file.write_text("// t1 left out on purpose\n" + json.dumps(acl, indent=1))
    ep = f"tcp/127.0.0.1:{free_port()}"
    with FleetRouter(RouterOptions((ep,), users_file, acl_file)):
        office = bus.open_session(office_bus((ep,), creds("office")))
        t1 = bus.open_session(tractor_bus("t1", (ep,), creds("t1")))
        t2 = bus.open_session(tractor_bus("t2", (ep,), creds("t2")))
        try:
            got = _collect(office, "tlog/**")
            time.sleep(0.5)
            t1.put("tlog/t1/x", b"1")
            t2.put("tlog/t2/x", b"2")
            assert _wait(lambda: "tlog/t2/x=2" in got)
            time.sleep(0.3)
            assert got == ["tlog/t2/x=2"]
        finally:
            for s in (t2, t1, office):
                s.close()


def test_an_appliance_router_serves_its_nodes_whether_the_office_is_there_or_not(
    router: SimpleNamespace, open_office: Callable[[], zenoh.Session], tmp_path: Path
) -> None:
    """deploy/tractor: the tractor's router on a unix socket; its nodes are clients of it
    with the tractor's credentials; their data goes up to the office and stays local when the uplink is cut."""
    from tests.logger.fleet.conftest import creds

    sock = f"unixsock-stream/{tmp_path / 'bus.sock'}"
    with FleetRouter(RouterOptions((sock,), connect=(router.endpoint,), tractor="t3", credentials=creds("t3"))):
        cfg = tractor_bus("t3", (sock,), creds("t3"))
        assert cfg.mode == "client"
        node_a, node_b = bus.open_session(cfg), bus.open_session(cfg)
        try:
            with pytest.raises(zenoh.ZError):  # the appliance's bus wants the tractor's credentials too
                bus.open_session(tractor_bus("t3", (sock,), Credentials("t3", "wrong"))).close()
            office = open_office()
            at_office = _collect(office, "tlog/**")
            local = _collect(node_b, "tlog/t3/**")
            time.sleep(0.5)
            node_a.put("tlog/t3/pots/data", b"1")
            assert _wait(lambda: "tlog/t3/pots/data=1" in at_office and "tlog/t3/pots/data=1" in local)
            router.router.close()  # the office goes away: the appliance goes on
            node_a.put("tlog/t3/pots/data", b"2")
            assert _wait(lambda: "tlog/t3/pots/data=2" in local)
        finally:
            node_b.close()
            node_a.close()
