"""The built console served at ``/`` (backend/spa.py): files, client-side route fallback,
cache headers, and the API's own 404s left untouched."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from backend_testkit import make_client, test_settings
from fastapi.testclient import TestClient

from backend.main import create_app
from backend.spa import ASSET_CACHE, FILE_CACHE, INDEX_CACHE, SpaFiles

INDEX = (
    '<!doctype html><html><body><div id="root"></div>'
    '<script type="module" src="/assets/index-abc123.js"></script></body></html>'
)


@pytest.fixture
def dist(tmp_path: Path) -> Path:
    d = tmp_path / "dist"
    (d / "assets").mkdir(parents=True)
    (d / "index.html").write_text(INDEX)
    (d / "assets" / "index-abc123.js").write_text("console.log('console');")
    (d / "favicon.svg").write_text("<svg xmlns='http://www.w3.org/2000/svg'/>")
    (tmp_path / "secret.txt").write_text("outside dist")
    return d


@pytest.fixture
def client(tmp_path: Path, dist: Path) -> Iterator[TestClient]:
    settings = test_settings(tmp_path / "data", f"sqlite:///{tmp_path / 'x.db'}", static_dir=dist)
    (tmp_path / "data").mkdir()
    yield make_client(create_app(settings))


def test_index_and_client_routes_get_the_page_revalidated(client: TestClient) -> None:
    for path in ("/", "/index.html", "/patients", "/patients/4f1c2b9e-0000-4000-8000-000000000001",
                 "/sessions/run/"):  # fmt: skip
        r = client.get(path)
        assert r.status_code == 200, path
        assert r.text == INDEX
        assert r.headers["content-type"].startswith("text/html")
        assert r.headers["cache-control"] == INDEX_CACHE
        # the security headers of every response: scripts only from the console itself
        csp = r.headers["content-security-policy"]
        assert "script-src 'self'" in csp and "'unsafe-eval'" not in csp
        assert "frame-src 'self'" in csp


def test_hashed_assets_are_immutable_other_files_short_lived(client: TestClient) -> None:
    r = client.get("/assets/index-abc123.js")
    assert r.status_code == 200 and "console" in r.text
    assert r.headers["cache-control"] == ASSET_CACHE
    assert "javascript" in r.headers["content-type"]
    r = client.get("/favicon.svg")
    assert r.status_code == 200 and r.headers["cache-control"] == FILE_CACHE
    assert client.head("/assets/index-abc123.js").status_code == 200


def test_missing_assets_and_files_are_404_not_the_page(client: TestClient) -> None:
    for path in ("/assets/index-old999.js", "/assets/chunk", "/robots.txt", "/x/y.css"):
        r = client.get(path)
        assert r.status_code == 404, path
        assert r.headers["content-type"].startswith("application/problem+json")


def test_paths_cannot_leave_dist(client: TestClient, dist: Path) -> None:
    for path in ("/../secret.txt", "/%2e%2e/secret.txt", "/assets/..%2f..%2fsecret.txt"):
        r = client.get(path)
        assert "outside dist" not in r.text, path
    spa = SpaFiles(dist)
    assert spa._file("/../secret.txt") is None
    assert spa._file("/assets/%2e%2e/%2e%2e/secret.txt") is None
    assert spa._file("/assets/index-abc123.js") == (dist / "assets" / "index-abc123.js").resolve()


def test_api_routes_and_api_404s_untouched(client: TestClient) -> None:
    assert client.get("/healthz").status_code == 200
    assert client.get("/openapi.json").json()["openapi"].startswith("3.")
    r = client.get("/api/v1/no-such-thing")
    assert r.status_code == 404
    assert r.headers["content-type"].startswith("application/problem+json")
    assert client.get("/api").status_code == 404
    # an unknown API path answers 404 for every method, never 405 from the SPA
    assert client.post("/api/v1/no-such-thing", json={}).status_code in (401, 403, 404)
    assert client.get("/api/v1/auth/me").status_code == 401
    assert client.get("/api/docs").status_code == 200


def test_unsafe_methods_on_pages_are_refused(client: TestClient) -> None:
    r = client.post("/patients", json={})
    assert r.status_code in (403, 405)  # CSRF check may answer first; never the page
    assert INDEX not in r.text


def test_no_dist_means_api_only(tmp_path: Path) -> None:
    (tmp_path / "data").mkdir()
    settings = test_settings(
        tmp_path / "data", f"sqlite:///{tmp_path / 'y.db'}", static_dir=tmp_path / "none"
    )
    c = make_client(create_app(settings))
    assert c.get("/").status_code == 404
    assert c.get("/healthz").status_code == 200


def test_text_files_are_gzipped_for_clients_that_accept_it(client: TestClient, dist: Path) -> None:

    big = "export const x = " + repr("pneumarm " * 400) + ";\n"
    (dist / "assets" / "big-1a2b3c.js").write_text(big)
    r = client.get("/assets/big-1a2b3c.js", headers={"Accept-Encoding": "gzip, br"})
    assert r.status_code == 200
    assert r.headers["content-encoding"] == "gzip"
    assert r.headers["vary"] == "Accept-Encoding"
    assert r.headers["cache-control"] == ASSET_CACHE
    assert "javascript" in r.headers["content-type"]
    assert int(r.headers["content-length"]) < len(big) / 5
    assert r.text == big  # httpx decodes it: the bytes are the file
    etag = r.headers["etag"]
    again = client.get(
        "/assets/big-1a2b3c.js", headers={"Accept-Encoding": "gzip", "If-None-Match": etag}
    )
    assert again.status_code == 304
    plain = client.get("/assets/big-1a2b3c.js", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers and plain.text == big
    # a new build of the same name is compressed anew (no stale cache)
    (dist / "assets" / "big-1a2b3c.js").write_text(big + "// v2\n")
    r2 = client.get("/assets/big-1a2b3c.js", headers={"Accept-Encoding": "gzip"})
    assert r2.text.endswith("// v2\n") and r2.headers["etag"] != etag
    # small files are sent as they are
    small = client.get("/favicon.svg", headers={"Accept-Encoding": "gzip"})
    assert "content-encoding" not in small.headers
