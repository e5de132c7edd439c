"""Attack: path traversal in exports and every file name / path parameter (issue 9).

- Export file names (``?filename=`` of the telemetry CSV/Parquet): ``../``, encoded, absolute,
  backslashes, NUL, quotes and CR/LF (Content-Disposition header injection) -> 422 naming
  ``query.filename``; a plain name is echoed safely.
- Ids and format suffixes in export and report paths (``../../etc/passwd`` raw and encoded)
  -> 4xx problem, never a file.
- The console's static files (the SPA mount), over a real socket so the raw ``../`` reaches
  the server unnormalised: nothing outside the built directory is served (a secret file next
  to it and the database file stay unread).
Every answer is checked not to contain the secret markers or ``/etc/passwd``.
"""

from __future__ import annotations

import http.client
from pathlib import Path
from typing import Any

import pytest
from atk_kit import is_problem, registry_and_samples
from backend_testkit import test_settings
from fastapi import FastAPI

pytestmark = pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)

PASSWD = "root:x:0:0"
BAD_NAMES = [
    "../../etc/passwd", "..%2F..%2Fetc%2Fpasswd", "/etc/passwd", "..\\..\\boot.ini",
    "a/../../b.csv", "....//....//etc/passwd.csv", "x.csv\x00.txt", 'a".csv', "a\r\nSet-Cookie: "
    "pwned=1.csv", "a\nb.csv", " .csv", ".hidden.csv", "%2e%2e%2fx.csv", "a" * 101 + ".csv",
    "con.csv;rm -rf", "☃.csv",
]


def test_export_file_names_cannot_escape(app: FastAPI, world: Any, clients: Any) -> None:
    _, ctx = registry_and_samples(app, world, clients)
    sid = ctx.samples["session_id"].id
    c = clients.a_admin
    for fmt in ("csv", "parquet"):
        url = f"/api/v1/sessions/{sid}/telemetry.{fmt}"
        for name in BAD_NAMES:
            r = c.get(url, params={"filename": name})
            assert r.status_code == 422 and is_problem(r), (fmt, name, r.status_code)
            assert r.json()["field"] == "query.filename", r.text
            assert "content-disposition" not in r.headers and "pwned" not in str(r.headers)
        ok = c.get(url, params={"filename": f"export_1.{fmt}"})
        assert ok.status_code == 200, ok.text[:200]
        assert ok.headers["content-disposition"] == f'attachment; filename="export_1.{fmt}"'
    print(f"traversal: {2 * len(BAD_NAMES)} export file names refused")


def test_ids_and_suffixes_in_paths(app: FastAPI, world: Any, clients: Any) -> None:
    _, ctx = registry_and_samples(app, world, clients)
    sid, pid = ctx.samples["session_id"].id, ctx.samples["patient_id"].id
    c = clients.a_admin
    evil = ["..%2F..%2F..%2Fetc%2Fpasswd", "%2e%2e%2f%2e%2e%2fetc%2fpasswd", "..%5c..%5cwin.ini",
            "%00", "%252e%252e%252f", sid + "%2F..%2F..%2Fetc%2Fpasswd"]
    paths = []
    for e in evil:
        paths += [f"/api/v1/sessions/{e}/telemetry.csv", f"/api/v1/sessions/{e}/report.pdf",
                  f"/api/v1/patients/{e}/report.html", f"/api/v1/patients/{e}/fhir",
                  f"/api/v1/exercises/{e}/versions/{e}"]
    paths += [f"/api/v1/sessions/{sid}/telemetry.{s}" for s in ("..%2F..%2Fetc%2Fpasswd",
                                                                "csv%00.txt", "json", "CSV")]
    paths += [f"/api/v1/sessions/{sid}/report.{s}" for s in ("..%2Fpasswd", "txt", "exe")]
    paths += [f"/api/v1/patients/{pid}/report.%2e%2e"]
    for p in paths:
        r = c.get(p)
        assert 400 <= r.status_code < 500 and is_problem(r), (p, r.status_code, r.text[:200])
        assert PASSWD not in r.text
    print(f"traversal: {len(paths)} crafted id/suffix paths refused")


def _raw_get(port: int, path: str) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.putrequest("GET", path, skip_host=True, skip_accept_encoding=True)
        conn.putheader("Host", "127.0.0.1")
        conn.endheaders()
        r = conn.getresponse()
        return r.status, r.read()
    finally:
        conn.close()


def test_static_files_stay_inside_the_build(tmp_path: Path, db_url: str) -> None:
    from link_helpers import ServerThread

    from backend.main import create_app

    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<html>SPA-INDEX</html>")
    (dist / "assets" / "app.js").write_text("console.log('ok')")
    (tmp_path / "secret.txt").write_text("TOP-SECRET-MARKER")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "secret.txt").write_text("TOP-SECRET-MARKER")
    app = create_app(test_settings(tmp_path / "data", db_url, static_dir=dist))
    server = ServerThread(app)
    server.start()
    try:
        assert _raw_get(server.port, "/assets/app.js") == (200, b"console.log('ok')")
        tried = 0
        for prefix in ("/", "/assets/", "/api/v1/", "/assets/x/"):
            for attack in ("../secret.txt", "../../secret.txt", "..%2fsecret.txt",
                           "%2e%2e/secret.txt", "%2e%2e%2f%2e%2e%2fsecret.txt",
                           "..%5csecret.txt", "..\\secret.txt", "....//secret.txt",
                           "%252e%252e%252fsecret.txt", "../data/secret.txt",
                           "..%2f..%2fdata%2fsecret.txt", "../pneumarm.db", "..%2fpneumarm.db",
                           "%2e%2e%2f..%2f..%2f..%2f..%2fetc%2fpasswd", "/etc/passwd",
                           "..%00/secret.txt", "app.js%00.html"):
                status, body = _raw_get(server.port, prefix + attack)
                tried += 1
                assert b"TOP-SECRET-MARKER" not in body, (prefix + attack, status)
                assert PASSWD.encode() not in body and b"SQLite format" not in body, prefix + attack
                assert status in (200, 400, 404, 405), (prefix + attack, status)
                if status == 200:  # only the SPA's own index (a client-side route)
                    assert b"SPA-INDEX" in body, (prefix + attack, body[:80])
        print(f"traversal: {tried} raw static paths, nothing outside the build served")
    finally:
        server.stop()
        app.state.db.dispose()
