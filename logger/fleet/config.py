"""Zenoh configurations of the fleet: the office router, a tractor, the office's clients.

Who runs in which Zenoh mode, and why:

- the **office router** (``tlog node router``) is a Zenoh router: it listens,
  checks every link's user and password against the users file
  (``transport/auth/usrpwd/dictionary_file``) and applies the access-control
  rules (:func:`fleet_acl`) to everything that passes it;
- a **tractor** that connects to the office runs its session as a router of
  its own (``mode: "router"``): its nodes keep talking to each other whether
  the field link is up or not, the session opens while the office is out of
  reach, and it reconnects by itself (Zenoh retries a router's connect
  endpoints for ever); it authenticates to the office as the tractor's user.
  A tractor process that talks to the appliance's own router instead (the
  systemd units in ``deploy/``) is a client of it (``mode="client"``);
- the **office's programs** (office node, ``tlog fleet status``) are clients
  of the office router with the office's user.

Every fleet session has multicast scouting and gossip off: nothing is found
except the endpoints named, and no tractor learns another's addresses.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from logger.runtime.bus import BusConfig
from processing.errors import TlogError

#: a tractor id: one key-expression segment, as ``logger.live.tractor_id`` makes them
TRACTOR_ID = re.compile(r"[a-z0-9][a-z0-9_-]{0,62}")
OFFICE_USER = "office"
DEFAULT_PORT = 7447


class FleetError(TlogError, RuntimeError):
    """A fleet setting, file or peer is not usable; the message says which and why."""


def check_tractor_id(tractor: str) -> str:
    """``tractor`` if it is a valid id (lower-case letters, digits, ``-``, ``_``)."""
    if not TRACTOR_ID.fullmatch(tractor or ""):
        raise FleetError(
            f"tractor id {tractor!r}: use 1-63 lower-case letters, digits, '-' or '_' "
            "(it is a key-expression segment: tlog/<id>/...)"
        )
    return tractor


@dataclass(frozen=True)
class Credentials:
    """A Zenoh user and password (``transport/auth/usrpwd``)."""

    user: str
    password: str = field(repr=False)

    @classmethod
    def from_file(cls, user: str, password_file: str | os.PathLike[str]) -> Credentials:
        """The user with the password held in ``password_file`` (its first line)."""
        p = Path(password_file)
        if not user or ":" in user or any(c.isspace() for c in user):
            raise FleetError(f"user {user!r}: a name without ':' or spaces is needed")
        try:
            text = p.read_text()
        except OSError as exc:
            raise FleetError(f"password file {p}: {exc.strerror or exc}") from None
        lines = text.splitlines()
        password = lines[0].strip() if lines else ""
        if not password:
            raise FleetError(f"password file {p}: empty (one line holding the password is needed)")
        return cls(user, password)


@dataclass(frozen=True)
class TlsFiles:
    """Certificates for ``tls/`` endpoints (PEM files; see docs/operations/fleet-setup.md, TLS).

    ``root_ca`` verifies the other side's certificate; ``cert``/``key`` are this
    side's own (the router's, or a client's with mutual TLS)."""

    root_ca: Path | None = None
    cert: Path | None = None
    key: Path | None = None
    mtls: bool = False
    verify_name: bool = True

    def check(self) -> None:
        for name in ("root_ca", "cert", "key"):
            p = getattr(self, name)
            if p is not None and not Path(p).is_file():
                raise FleetError(f"TLS {name.replace('_', ' ')} {p}: no such file")
        if (self.cert is None) != (self.key is None):
            raise FleetError("TLS: a certificate needs its private key and the other way round")


def _j(v: Any) -> str:
    return json.dumps(v)


def _tls_extra(tls: TlsFiles | None, listening: bool) -> dict[str, str]:
    if tls is None:
        return {}
    tls.check()
    out: dict[str, str] = {}
    base = "transport/link/tls/"
    if tls.root_ca is not None:
        out[base + "root_ca_certificate"] = _j(str(tls.root_ca))
    if tls.cert is not None and tls.key is not None:
        side = "listen" if listening else "connect"
        out[base + f"{side}_certificate"] = _j(str(tls.cert))
        out[base + f"{side}_private_key"] = _j(str(tls.key))
    if tls.mtls:
        out[base + "enable_mtls"] = "true"
    if not tls.verify_name:
        out[base + "verify_name_on_connect"] = "false"
    return out


def _auth_extra(creds: Credentials | None) -> dict[str, str]:
    if creds is None:
        return {}
    return {
        "transport/auth/usrpwd/user": _j(creds.user),
        "transport/auth/usrpwd/password": _j(creds.password),
    }


_QUIET = {"scouting/gossip/enabled": "false"}
_PRIORITIES = ("control", "real_time", "interactive_high", "interactive_low", "data_high", "data", "data_low",
               "background")

#: a tractor router's links are its uplink: a sample the link cannot take now
#: is dropped on it (the office's live file shows the gap; the sync sends the
#: file), never waited for: the tractor's own nodes and recorder, served inside
#: the session, are not held up by the field link. Everything goes up in one
#: queue, batched (16 batches of 64 KiB ride out short bursts first).
UPLINK_DROP_WAIT_US = 100
UPLINK_QOS = {
    "qos/network": json.dumps(
        [
            {
                "id": "uplink-never-blocks",
                "messages": ["put", "delete"],
                "flows": ["egress"],
                "key_exprs": ["tlog/**"],
                # one queue for the whole stream (in order with the announcements), batched:
                # the office needs no valve command in real time
                "overwrite": {"congestion_control": "drop", "priority": "data_high", "express": False},
            }
        ]
    ),
    "transport/link/tx/queue/size": json.dumps({p: (2 if p == "control" else 16) for p in _PRIORITIES}),
}


def _check_endpoints(endpoints: Sequence[str], what: str) -> tuple[str, ...]:
    for e in endpoints:
        if not re.fullmatch(r"(tcp|tls|quic|udp|unixsock-stream)/\S+", e):
            raise FleetError(f"{what} {e!r}: a Zenoh endpoint such as tcp/192.168.1.10:7447 or tls/office.lan:7447")
    return tuple(endpoints)


def tractor_bus(
    tractor: str,
    connect: Sequence[str],
    credentials: Credentials | None,
    listen: Sequence[str] = (),
    tls: TlsFiles | None = None,
    mode: str = "auto",
    drop_wait_us: int = UPLINK_DROP_WAIT_US,
) -> BusConfig:
    """A tractor's session: its own router connecting up to the office as
    ``credentials.user``, or a client of the appliance's router (``mode="client"``;
    ``"auto"``: a client when every endpoint is a ``unixsock-stream/`` one).
    ``drop_wait_us``: how long a sample may wait for room on the uplink before
    it is dropped there (never longer: the field link must not slow the tractor)."""
    check_tractor_id(tractor)
    if mode not in ("router", "client", "peer", "auto"):
        raise FleetError(f"mode {mode!r}: router, client, peer or auto")
    if mode == "auto":  # the appliance's router on its unix socket: a client of it; else its own router
        mode = "client" if connect and all(e.startswith("unixsock-stream/") for e in connect) else "router"
    if connect and credentials is None:
        raise FleetError(f"tractor {tractor}: --user and --password-file are needed to connect to {connect[0]}")
    extra = {**_QUIET, **_auth_extra(credentials), **_tls_extra(tls, listening=False)}
    if connect and mode == "router":
        extra |= UPLINK_QOS
        extra["transport/link/tx/queue/congestion_control/drop/wait_before_drop"] = str(int(drop_wait_us))
    if mode == "client":
        listen = ()
    return BusConfig(
        listen=_check_endpoints(listen, "listen"),
        connect=_check_endpoints(connect, "connect"),
        mode=mode,
        extra=extra,
    )


def office_bus(connect: Sequence[str], credentials: Credentials, tls: TlsFiles | None = None) -> BusConfig:
    """A client of the office router with the office's user (office node, ``tlog fleet status``)."""
    if not connect:
        raise FleetError("the office router's endpoint is needed (--connect tcp/HOST:7447)")
    extra = {**_QUIET, **_auth_extra(credentials), **_tls_extra(tls, listening=False)}
    return BusConfig(connect=_check_endpoints(connect, "connect"), mode="client", extra=extra)


# --- the router --------------------------------------------------------------------


def read_users(path: str | os.PathLike[str]) -> dict[str, str]:
    """The users file (``user:password`` per line, Zenoh's usrpwd dictionary):
    user -> password. Every bad line is reported with its number."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise FleetError(f"users file {p}: {exc.strerror or exc}") from None
    users: dict[str, str] = {}
    problems: list[str] = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        user, sep, pw = line.partition(":")
        if not sep or not user or not pw or any(c.isspace() for c in user):
            problems.append(f"{p}:{n}: not user:password")
        elif user in users:
            problems.append(f"{p}:{n}: user {user!r} a second time")
        else:
            users[user] = pw
    if problems:
        raise FleetError("; ".join(problems))
    if not users:
        raise FleetError(f"users file {p}: no user in it")
    return users


def _rule(rid: str, messages: list[str], flow: str, keys: list[str]) -> dict[str, Any]:
    return {"id": rid, "messages": messages, "flows": [flow], "permission": "allow", "key_exprs": keys}


def fleet_acl(tractors: Iterable[str], offices: Iterable[str] = (OFFICE_USER,)) -> dict[str, Any]:
    """Zenoh ``access_control`` for the fleet: default deny, and

    - tractor X (user X) may put, declare queryables and liveliness tokens only
      under ``tlog/X/**``, query only ``tlog/X/_sync/**`` (its sync), and
      declare subscribers only in its own key space, of which nothing reaches it
      but its control keys ``tlog/X/control/**`` (from the office), the office's
      sync replies and status queries;
    - the office may subscribe to ``tlog/**``, put only control keys
      ``tlog/*/control/**``, serve ``tlog/*/_sync/**`` and query ``tlog/*/_fleet/**``.

    Declarations of subscribers and queryables are passed on to tractors (when
    a tractor is a router, it forwards nothing to the office without them)."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    tractors = [check_tractor_id(t) for t in tractors]
    offices = list(offices)
    clash = set(tractors) & set(offices)
    if clash:
        raise FleetError(f"{sorted(clash)}: a user cannot be both a tractor and the office")
    decl = ["declare_subscriber", "declare_queryable", "declare_liveliness_subscriber"]
    for t in tractors:
        own = f"tlog/{t}/**"
        ids = [f"{t}-in", f"{t}-query", f"{t}-ctl", f"{t}-sync-reply", f"{t}-status-query", f"{t}-decl"]
        rules += [
            _rule(ids[0], ["put", "delete", "declare_subscriber", "declare_queryable", "reply", "liveliness_token"],
                  "ingress", [own]),
            _rule(ids[1], ["query"], "ingress", [f"tlog/{t}/_sync/**"]),
            _rule(ids[2], ["put", "delete"], "egress", [f"tlog/{t}/control/**"]),
            _rule(ids[3], ["reply"], "egress", [f"tlog/{t}/_sync/**"]),
            _rule(ids[4], ["query"], "egress", [f"tlog/{t}/_fleet/**"]),
            _rule(ids[5], decl, "egress", ["tlog/**"]),
        ]
        subjects.append({"id": f"tractor-{t}", "usernames": [t]})
        policies.append({"id": f"tractor-{t}", "rules": ids, "subjects": [f"tractor-{t}"]})
    for o in offices:
        ids = [f"{o}-sub", f"{o}-ctl", f"{o}-sync", f"{o}-status", f"{o}-out", f"{o}-decl"]
        rules += [
            _rule(ids[0], ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"], "ingress",
                  ["tlog/**"]),
            _rule(ids[1], ["put", "delete"], "ingress", ["tlog/*/control/**"]),
            _rule(ids[2], ["declare_queryable", "reply"], "ingress", ["tlog/*/_sync/**"]),
            _rule(ids[3], ["query"], "ingress", ["tlog/*/_fleet/**"]),
            _rule(ids[4], ["put", "delete", "liveliness_token", "query", "reply"], "egress", ["tlog/**"]),
            _rule(ids[5], decl, "egress", ["tlog/**"]),
        ]
        subjects.append({"id": f"office-{o}", "usernames": [o]})
        policies.append({"id": f"office-{o}", "rules": ids, "subjects": [f"office-{o}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def fleet_acl_for_users(users: dict[str, str], offices: Iterable[str] = (OFFICE_USER,)) -> dict[str, Any]:
    """:func:`fleet_acl` with every user of the users file not an office user as a tractor."""
    offices = list(offices)
    return fleet_acl([u for u in users if u not in offices], offices)


def load_acl(path: str | os.PathLike[str]) -> str:
    """The access-control file's text (JSON5, Zenoh's ``access_control`` object)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise FleetError(f"ACL file {p}: {exc.strerror or exc}") from None
    import zenoh

    try:  # Zenoh parses and checks it the way the router will
        zenoh.Config().insert_json5("access_control", text)
    except Exception as exc:
        raise FleetError(f"ACL file {p}: not Zenoh's access_control object (JSON5): {exc}") from None
    return text


#: the office router forwards every tractor's stream into the office node's one
#: link: deep queues (the most Zenoh allows, 16 batches of 64 KiB per priority),
#: and a sample the tractor marked droppable may wait up to 5 ms for room there
#: (the router's own process being scheduled late on a busy machine) before it is dropped
ROUTER_QUEUES = {
    "transport/link/tx/queue/size": json.dumps({p: 16 for p in _PRIORITIES}),
    "transport/link/tx/queue/congestion_control/drop/wait_before_drop": "5000",
}


@dataclass(frozen=True)
class RouterOptions:
    """The office router: where it listens, the users file, the ACL (a file or built).

    With ``tractor`` it is a tractor appliance's own router instead: it listens
    for the appliance's nodes (which authenticate with the tractor's own
    credentials), connects up to the office as the tractor's user, applies no
    ACL of its own (the office's applies), and never lets the uplink block."""

    listen: tuple[str, ...]
    users_file: Path | None = None
    acl_file: Path | None = None
    tls: TlsFiles | None = None
    #: routers to connect to: the office's, for a tractor's router
    connect: tuple[str, ...] = ()
    tractor: str | None = None
    credentials: Credentials | None = None


_NETWORK_LINKS = ["tcp", "tls", "quic", "udp", "ws"]


def tractor_router_bus(opts: RouterOptions, dictionary: Path) -> BusConfig:
    """A tractor appliance's router; ``dictionary`` is where the usrpwd dictionary
    its local nodes authenticate against is written (the tractor's own user)."""
    assert opts.tractor is not None
    check_tractor_id(opts.tractor)
    if opts.credentials is None:
        raise FleetError(f"tractor {opts.tractor}'s router needs --user and --password-file")
    if opts.users_file is None:
        dictionary.write_text(f"{opts.credentials.user}:{opts.credentials.password}\n")
        dictionary.chmod(0o600)
    else:
        read_users(opts.users_file)
        dictionary = opts.users_file
    qos = json.loads(UPLINK_QOS["qos/network"])
    qos[0]["link_protocols"] = _NETWORK_LINKS  # the uplink; the nodes on the unix socket wait as on one machine
    extra = {
        **_QUIET,
        **UPLINK_QOS,
        "qos/network": json.dumps(qos),
        "transport/link/tx/queue/congestion_control/drop/wait_before_drop": str(UPLINK_DROP_WAIT_US),
        **_auth_extra(opts.credentials),
        "transport/auth/usrpwd/dictionary_file": _j(str(Path(dictionary).resolve())),
        **_tls_extra(opts.tls, listening=False),
    }
    return BusConfig(
        listen=_check_endpoints(opts.listen, "listen"),
        connect=_check_endpoints(opts.connect, "connect"),
        mode="router",
        extra=extra,
    )


def router_bus(opts: RouterOptions) -> BusConfig:
    """The office router's session configuration (checks the users and ACL files first)."""
    if opts.users_file is None:
        raise FleetError("the office router needs its users file (--users FILE: user:password a line)")
    users = read_users(opts.users_file)
    if not opts.listen:
        raise FleetError("the router needs an endpoint to listen on (--listen tcp/0.0.0.0:7447)")
    acl = load_acl(opts.acl_file) if opts.acl_file is not None else json.dumps(fleet_acl_for_users(users))
    if any(e.startswith("tls/") for e in opts.listen) and (opts.tls is None or opts.tls.cert is None):
        raise FleetError("a tls/ endpoint needs --tls-cert and --tls-key (see docs/operations/fleet-setup.md)")
    extra = {
        **_QUIET,
        **ROUTER_QUEUES,
        "transport/auth/usrpwd/dictionary_file": _j(str(Path(opts.users_file).resolve())),
        "access_control": acl,
        **_tls_extra(opts.tls, listening=True),
    }
    return BusConfig(
        listen=_check_endpoints(opts.listen, "listen"),
        connect=_check_endpoints(opts.connect, "connect"),
        mode="router",
        extra=extra,
    )
