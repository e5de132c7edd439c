"""Helpers of the end-to-end tests (import them from here, not from ``conftest``: several
test directories have a ``conftest.py`` and the name is ambiguous in a full run)."""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts" / "e2e"
START_TIMEOUT_S = 180.0


FRONTEND = ROOT / "frontend"


def ensure_built() -> None:
    """Build the console (``npm run build``) when ``frontend/dist`` is missing or older than its
    sources (``make test`` builds it first; this covers a bare ``pytest tests/e2e``)."""
    index = FRONTEND / "dist" / "index.html"
    sources = [*FRONTEND.joinpath("src").rglob("*"), FRONTEND / "index.html",
               FRONTEND / "vite.config.ts", FRONTEND / "package.json"]  # fmt: skip
    newest = max(p.stat().st_mtime for p in sources if p.is_file())
    if index.exists() and index.stat().st_mtime >= newest:
        return
    npm = shutil.which("npm")
    if npm is None or not (FRONTEND / "node_modules").exists():
        raise AssertionError("frontend/dist is missing or stale and cannot be built: make install")
    subprocess.run([npm, "run", "build", "--silent"], cwd=FRONTEND, check=True, timeout=600)


@dataclass
class System:
    url: str
    data_dir: Path
    login: dict[str, dict[str, str]]
    robot_id: str
    log: Path

    def api(self, who: str = "therapist") -> httpx.Client:
        """An API client logged in as a demo user (CSRF header set)."""
        c = httpx.Client(base_url=self.url, timeout=60.0)
        r = c.post("/api/v1/auth/login", json=self.login[who])
        r.raise_for_status()
        c.headers["X-CSRF-Token"] = c.cookies["pneumarm_csrf"]
        return c


def wait_for(pred: Callable[[], Any], timeout: float, what: str, log: Path) -> Any:
    deadline = time.monotonic() + timeout
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            out = pred()
            if out:
                return out
        except Exception as exc:  # not up yet
            last = exc
        time.sleep(0.5)
    tail = log.read_text(errors="replace")[-3000:] if log.exists() else ""
    raise AssertionError(f"timed out waiting for {what} (last error: {last})\n{tail}")


class Shots:
    def __init__(self, root: Path) -> None:
        self.root = root
        root.mkdir(parents=True, exist_ok=True)

    def take(self, page: Any, name: str, full_page: bool = False) -> Path:
        path = self.root / f"{name}.png"
        page.screenshot(path=str(path), full_page=full_page)
        return path
