"""Serve the built therapist console (``frontend/dist``) at ``/``.

One ASGI app mounted last at ``/`` (after every API route), so it only sees what no route
matched:

- ``/assets/<hashed name>``: the file, ``Cache-Control: public, max-age=31536000, immutable``
  (Vite puts a content hash in every asset name, so a new build never reuses a URL); a missing
  asset is a 404, never the HTML page (a stale tab must not parse HTML as JavaScript);
- other existing files of ``dist`` (``favicon.svg``, ...): ``Cache-Control: public,
  max-age=3600``;
- any other GET / HEAD path without a file extension (a client-side route such as
  ``/patients/<id>``): ``index.html`` with ``Cache-Control: no-cache`` (the browser revalidates
  it on every load, so a deployment is picked up at once);
- ``/api/...`` (an unknown API path), paths with an extension that do not exist, and paths
  escaping ``dist``: the app's usual 404 problem (the exception handlers render it); other
  methods than GET / HEAD: 405; WebSocket scopes: closed.

Text files (JS, CSS, HTML, SVG, JSON) of 1 KiB or more are sent gzip-compressed to clients
that accept it (compressed once per file version and kept in memory; ``Vary:
Accept-Encoding``; ``If-None-Match`` answered with 304). The security headers (CSP
``script-src 'self'``: the build has no inline script) come from
:class:`backend.core.middleware.CoreMiddleware` like every other response.
"""

from __future__ import annotations

import gzip
import hashlib
import logging
import mimetypes
from pathlib import Path, PurePosixPath
from urllib.parse import unquote

from fastapi import FastAPI
from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.responses import FileResponse, Response
from starlette.types import Receive, Scope, Send

__all__ = ["ASSET_CACHE", "FILE_CACHE", "INDEX_CACHE", "SpaFiles", "default_dist", "mount_spa"]

log = logging.getLogger("pneumarm.spa")
ASSET_CACHE = "public, max-age=31536000, immutable"
FILE_CACHE = "public, max-age=3600"
INDEX_CACHE = "no-cache"
#: Paths the SPA never answers (the API keeps its own 404s there).
RESERVED_PREFIXES = ("/api/", "/api", "/openapi.json", "/healthz", "/readyz", "/metrics")
COMPRESSIBLE = frozenset({".js", ".mjs", ".css", ".html", ".svg", ".json", ".map", ".txt"})
MIN_COMPRESS_BYTES = 1024


def default_dist() -> Path:
    """``frontend/dist`` of this checkout."""
    return Path(__file__).resolve().parents[1] / "frontend" / "dist"


class SpaFiles:
    """The ASGI app serving ``dist`` (see the module doc)."""

    def __init__(self, dist: Path) -> None:
        self.dist = dist.resolve()
        self.index = self.dist / "index.html"
        # path -> (mtime_ns, size, gzip bytes, etag)
        self._gz: dict[Path, tuple[int, int, bytes, str]] = {}

    def _compressed(self, path: Path) -> tuple[bytes, str] | None:
        """(gzip bytes, ETag) of a compressible file, cached per file version; None if the
        file is not worth compressing."""
        if path.suffix.lower() not in COMPRESSIBLE:
            return None
        st = path.stat()
        if st.st_size < MIN_COMPRESS_BYTES:
            return None
        hit = self._gz.get(path)
        if hit and hit[0] == st.st_mtime_ns and hit[1] == st.st_size:
            return hit[2], hit[3]
        raw = path.read_bytes()
        body = gzip.compress(raw, compresslevel=6, mtime=0)
        etag = '"' + hashlib.sha256(raw).hexdigest()[:32] + '-gz"'
        self._gz[path] = (st.st_mtime_ns, st.st_size, body, etag)
        return body, etag

    def _respond(self, scope: Scope, path: Path, cache: str, media_type: str | None) -> Response:
        headers = Headers(scope=scope)
        accepts_gzip = any(
            part.strip().split(";")[0] == "gzip" and "q=0" not in part.replace(" ", "")
            for part in headers.get("accept-encoding", "").split(",")
        )
        packed = self._compressed(path) if accepts_gzip and scope["method"] == "GET" else None
        if packed is None:
            return FileResponse(path, headers={"Cache-Control": cache}, media_type=media_type)
        body, etag = packed
        common = {"Cache-Control": cache, "ETag": etag, "Vary": "Accept-Encoding"}
        if etag in headers.get("if-none-match", ""):
            return Response(status_code=304, headers=common)
        kind = media_type or mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        if kind.startswith("text/") or kind in ("application/javascript", "image/svg+xml"):
            kind += "; charset=utf-8"
        return Response(body, media_type=kind, headers={**common, "Content-Encoding": "gzip"})

    def _file(self, path: str) -> Path | None:
        """The existing regular file of ``dist`` at URL path ``path``, or None (also for paths
        that would leave ``dist``)."""
        parts = PurePosixPath(unquote(path)).parts[1:]
        if any(p in ("..", "") or "\\" in p or "\x00" in p for p in parts):
            return None
        candidate = self.dist.joinpath(*parts).resolve() if parts else self.dist
        if not candidate.is_relative_to(self.dist) or not candidate.is_file():
            return None
        return candidate

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1000})
            return
        if scope["type"] != "http":
            return
        path: str = scope.get("path", "/") or "/"
        if path == "/api" or any(path.startswith(p) for p in RESERVED_PREFIXES if p != "/api"):
            raise HTTPException(status_code=404)
        if scope["method"] not in ("GET", "HEAD"):
            raise HTTPException(status_code=405, headers={"Allow": "GET, HEAD"})
        found = self._file(path) if path != "/" else None
        if found is not None and found != self.index:
            cache = ASSET_CACHE if path.startswith("/assets/") else FILE_CACHE
            response = self._respond(scope, found, cache, None)
        elif found == self.index or not _looks_like_file(path):
            response = self._respond(scope, self.index, INDEX_CACHE, "text/html")
        else:
            raise HTTPException(status_code=404)
        await response(scope, receive, send)


def _looks_like_file(path: str) -> bool:
    """A path whose last segment has an extension (``/assets/x.js``) or lies under
    ``/assets/``: never answered with the HTML page."""
    last = path.rstrip("/").rsplit("/", 1)[-1]
    return path.startswith("/assets/") or "." in last


def mount_spa(app: FastAPI, static_dir: Path | None = None) -> bool:
    """Mount the SPA of ``static_dir`` (default :func:`default_dist`) at ``/`` when its
    ``index.html`` exists; call it after every router is included. Returns whether it did."""
    dist = static_dir or default_dist()
    if not (dist / "index.html").is_file():
        log.info("no built console at %s (run `make install`): the API runs alone", dist)
        return False
    app.mount("/", SpaFiles(dist), name="spa")
    return True
