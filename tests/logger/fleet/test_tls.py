"""TLS between tractors and the office router, with certificates made as the
README shows (openssl: a fleet CA, the router's certificate signed by it)."""

from __future__ import annotations

import shutil
import subprocess
import time
from pathlib import Path

import pytest
import zenoh

from logger.fleet.config import FleetError, RouterOptions, TlsFiles, office_bus, tractor_bus
from logger.fleet.router import FleetRouter
from logger.runtime import bus
from tests.logger.fleet.conftest import creds, free_port

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")


def make_certs(d: Path) -> TlsFiles:
    """The README's commands: a CA, and a router certificate for localhost signed by it."""
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]

    def run(*a: str) -> None:
        subprocess.run(["openssl", *a], cwd=d, check=True, capture_output=True)

    run("req", "-x509", *ec, "-days", "3650", "-subj", "/CN=tlog fleet CA", "-keyout", "ca.key", "-out", "ca.pem")
    run("req", *ec, "-subj", "/CN=localhost", "-keyout", "router.key", "-out", "router.csr")
    (d / "router.ext").write_text(
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
        "keyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\n"
    )
    run("x509", "-req", "-in", "router.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-days", "825",
        "-extfile", "router.ext", "-out", "router.pem")
    return TlsFiles(root_ca=d / "ca.pem", cert=d / "router.pem", key=d / "router.key")


def test_tractors_reach_the_router_over_tls_and_an_unknown_ca_is_refused(users_file: Path, tmp_path: Path) -> None:
    tls = make_certs(tmp_path)
    ep = f"tls/localhost:{free_port()}"
    client_tls = TlsFiles(root_ca=tls.root_ca)
    with FleetRouter(RouterOptions((ep,), users_file, tls=tls)):
        office = bus.open_session(office_bus((ep,), creds("office"), client_tls))
        t1 = bus.open_session(tractor_bus("t1", (ep,), creds("t1"), tls=client_tls))
        try:
            got: list[str] = []
            office.declare_subscriber("tlog/**", lambda s: got.append(str(s.key_expr)))
            time.sleep(0.5)
            end = time.monotonic() + 5
            while not got and time.monotonic() < end:
                t1.put("tlog/t1/derived/state", b"x")
                time.sleep(0.1)
            assert got and got[0] == "tlog/t1/derived/state"
            # a client that trusts another CA does not get in
            other = tmp_path / "other"
            other.mkdir()
            stranger = make_certs(other)
            with pytest.raises(zenoh.ZError):
                bus.open_session(office_bus((ep,), creds("office"), TlsFiles(root_ca=stranger.root_ca))).close()
        finally:
            t1.close()
            office.close()


def test_a_tls_endpoint_without_certificates_is_refused_before_listening(users_file: Path) -> None:
    with pytest.raises(FleetError, match="tls/ endpoint needs"):
        FleetRouter(RouterOptions(("tls/localhost:7447",), users_file))
    with pytest.raises(FleetError, match="no such file"):
        FleetRouter(RouterOptions(("tls/localhost:7447",), users_file, tls=TlsFiles(cert=Path("/nope.pem"),
                                                                                    key=Path("/nope.key"))))
