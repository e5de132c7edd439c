"""wss://: the server's certificate is verified (host name included) against the system store
or ``--ca-file``; an unverifiable server is never talked to."""

from __future__ import annotations

import shutil
import ssl
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from ctl_link_helpers import wait_until

from controller.link.testing import ServerThread

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")


@pytest.fixture
def tls_srv(tmp_path: Path) -> Any:
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key),
         "-out", str(cert), "-days", "1", "-subj", "/CN=localhost",
         "-addext", "subjectAltName=DNS:localhost"],
        check=True, capture_output=True,
    )  # fmt: skip
    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    ctx.load_cert_chain(cert, key)
    s = ServerThread(tmp_path / "server.db")
    s.start(tls=ctx)
    yield s, cert
    s.close()


def test_wss_with_the_ca_file_connects(tls_srv: Any, make_robot: Any) -> None:
    srv, cert = tls_srv
    assert srv.server.url.startswith("wss://localhost:")
    robot = make_robot(srv.server.url, ca_file=str(cert))
    wait_until(lambda: srv.server.hellos, what="hello over TLS")
    wait_until(lambda: robot.agent.last_heartbeat is not None)
    assert robot.agent.client.status == "connected"


def test_wss_without_a_trusted_certificate_never_connects(tls_srv: Any, make_robot: Any) -> None:
    srv, _cert = tls_srv
    robot = make_robot(srv.server.url)  # system trust store: the self-signed cert is unknown
    wait_until(lambda: "CERTIFICATE_VERIFY_FAILED" in robot.agent.client.last_error)
    time.sleep(0.3)
    assert not srv.server.hellos and robot.agent.client.connects == 0
    assert robot.agent.control.alive


def test_wss_checks_the_host_name(tls_srv: Any, make_robot: Any) -> None:
    srv, cert = tls_srv
    url = srv.server.url.replace("localhost", "127.0.0.1")  # the cert names only localhost
    robot = make_robot(url, ca_file=str(cert))
    wait_until(lambda: "mismatch" in robot.agent.client.last_error, what="host name refused")
    assert not srv.server.hellos and robot.agent.client.connects == 0
