"""Hosts for the fleet tests: network namespaces joined by veth pairs (one
per tractor, to the office), addresses 10.77.N.x inside them only; a
PostgreSQL server on the office host; and, where namespaces cannot be made,
the same layout on loopback ports with a TCP relay per tractor whose cut
stands for pulling the link."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import tempfile
import threading
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path


def _ip(*args: str, ns: str | None = None) -> None:
    cmd = ["ip", *args] if ns is None else ["ip", "netns", "exec", ns, "ip", *args]
    subprocess.run(cmd, check=True, capture_output=True, text=True)


def namespaces_possible() -> str:
    """'' when this process can make network namespaces; else why not."""
    if os.geteuid() != 0:
        return "not root"
    if shutil.which("ip") is None:
        return "no ip command (iproute2)"
    name = f"tlchk{uuid.uuid4().hex[:6]}"
    try:
        _ip("netns", "add", name)
    except subprocess.CalledProcessError as exc:
        return f"ip netns add failed: {exc.stderr.strip()}"
    _ip("netns", "del", name)
    return ""


@dataclass
class Link:
    """One tractor's link to the office: its endpoint and how to cut it."""

    tractor: str
    endpoint: str
    ns: str | None = None
    office_if: str = ""
    relay: Relay | None = None

    def set(self, up: bool, office_ns: str | None) -> None:
        if self.relay is not None:
            self.relay.set_up(up)
        else:
            _ip("link", "set", self.office_if, "up" if up else "down", ns=office_ns)


@dataclass
class Fleet:
    """The office host and the tractor hosts."""

    office_ns: str | None
    links: dict[str, Link] = field(default_factory=dict)
    made: list[str] = field(default_factory=list)

    @property
    def namespaces(self) -> bool:
        return self.office_ns is not None

    def run_in(self, host: str | None) -> list[str]:
        """The command prefix that runs a program on a host."""
        if host is None or not self.namespaces:
            return []
        return ["ip", "netns", "exec", host]

    def cut(self, tractor: str) -> None:
        self.links[tractor].set(False, self.office_ns)

    def restore(self, tractor: str) -> None:
        self.links[tractor].set(True, self.office_ns)


@contextlib.contextmanager
def fleet_hosts(tractors: list[str], router_port: int) -> Iterator[Fleet]:
    """Namespaces office + one per tractor (veth pairs 10.77.N.1 <-> 10.77.N.2),
    deleted afterwards; or loopback relays where namespaces cannot be made."""
    why = namespaces_possible()
    tag = uuid.uuid4().hex[:5]
    if why:
        fleet = Fleet(None)
        relays = []
        for t in tractors:
            r = Relay(("127.0.0.1", router_port))
            relays.append(r)
            fleet.links[t] = Link(t, f"tcp/127.0.0.1:{r.port}", relay=r)
        try:
            yield fleet
        finally:
            for r in relays:
                r.close()
        return
    office = f"tlo{tag}"
    fleet = Fleet(office)
    try:
        _ip("netns", "add", office)
        fleet.made.append(office)
        _ip("link", "set", "lo", "up", ns=office)
        for n, t in enumerate(tractors, 1):
            ns = f"tl{t}{tag}"
            _ip("netns", "add", ns)
            fleet.made.append(ns)
            _ip("link", "set", "lo", "up", ns=ns)
            a, b = f"vo{n}{tag}", f"vt{n}{tag}"
            _ip("link", "add", a, "type", "veth", "peer", "name", b)
            _ip("link", "set", a, "netns", office)
            _ip("link", "set", b, "netns", ns)
            _ip("addr", "add", f"10.77.{n}.1/24", "dev", a, ns=office)
            _ip("addr", "add", f"10.77.{n}.2/24", "dev", b, ns=ns)
            _ip("link", "set", a, "up", ns=office)
            _ip("link", "set", b, "up", ns=ns)
            fleet.links[t] = Link(t, f"tcp/10.77.{n}.1:{router_port}", ns, a)
        yield fleet
    finally:
        for ns in reversed(fleet.made):  # deleting a namespace deletes its veth ends too
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


class Relay:
    """A TCP relay on loopback to ``target``; ``set_up(False)`` cuts every
    connection and refuses new ones until ``set_up(True)``."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self.up = True
        self._conns: list[socket.socket] = []
        self._lock = threading.Lock()
        self._closed = False
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while not self._closed:
            try:
                c, _ = self.srv.accept()
            except OSError:
                return
            if not self.up:
                c.close()
                continue
            try:
                u = socket.create_connection(self.target)
            except OSError:
                c.close()
                continue
            with self._lock:
                self._conns += [c, u]
            for x, y in ((c, u), (u, c)):
                threading.Thread(target=self._pipe, args=(x, y), daemon=True).start()

    def _pipe(self, a: socket.socket, b: socket.socket) -> None:
        try:
            while self.up and (d := a.recv(1 << 16)):
                b.sendall(d)
        except OSError:
            pass
        for s in (a, b):
            with contextlib.suppress(OSError):
                s.close()

    def set_up(self, up: bool) -> None:
        self.up = up
        if not up:
            with self._lock:
                conns, self._conns = self._conns, []
            for s in conns:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                    s.close()

    def close(self) -> None:
        self._closed = True
        self.set_up(False)
        self.srv.close()


@dataclass
class Postgres:
    url: str
    root: Path
    stop_cmd: list[str]


def _pg_bindir() -> Path | None:
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"), key=lambda p: int(p.parts[-3]))
    if found:
        return found[-1].parent
    w = shutil.which("initdb")
    return Path(w).parent if w else None


@contextlib.contextmanager
def postgres_on(prefix: list[str], port: int = 5432) -> Iterator[Postgres | None]:
    """A throwaway PostgreSQL server run with ``prefix`` (``ip netns exec office``,
    or nothing: loopback), listening on 127.0.0.1 there; None where not installed."""
    bindir = _pg_bindir()
    if bindir is None:
        yield None
        return
    root = Path(tempfile.mkdtemp(prefix="tlog-fleet-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:
        as_user = ["runuser", "-u", "postgres", "--"]
        shutil.chown(root, "postgres")
    data = root / "data"
    subprocess.run([*as_user, str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "tlog", "-E", "UTF8"],
                   check=True, capture_output=True)
    opts = f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off"
    subprocess.run([*prefix, *as_user, str(bindir / "pg_ctl"), "-D", str(data), "-o", opts, "-l", str(root / "log"),
                    "-w", "start"], check=True, capture_output=True)
    stop = [*prefix, *as_user, str(bindir / "pg_ctl"), "-D", str(data), "-m", "fast", "stop"]
    subprocess.run([*prefix, *as_user, str(bindir / "createdb"), "-h", str(root), "-p", str(port), "-U", "tlog",
                    "office"], check=True, capture_output=True)
    try:
        yield Postgres(f"postgresql+psycopg://tlog@127.0.0.1:{port}/office", root, stop)
    finally:
        subprocess.run(stop, capture_output=True)
        shutil.rmtree(root, ignore_errors=True)
