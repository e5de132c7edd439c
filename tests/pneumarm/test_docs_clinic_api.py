"""docs/clinic-api.md runs: every ```bash block, in order, against a real `pneumarm serve`.

The page is the clinic-IT walk-through (curl + jq). This test seeds the demo clinic, creates an API
key with the scopes the page asks for, starts the server on a free port and runs the blocks as one
`bash -euo pipefail` script, so an example that stops working fails the build.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "clinic-api.md"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _blocks() -> list[str]:
    return re.findall(r"```bash\n(.*?)```", DOC.read_text(), re.S)


def test_doc_has_runnable_blocks_for_every_section() -> None:
    text = DOC.read_text()
    blocks = _blocks()
    assert len(blocks) >= 6
    for needed in ("/api/v1/patients", "/telemetry", "report.pdf", "/fhir", "/webhooks", "problem"):
        assert needed in text, needed
    # the key never travels in the URL
    assert not re.search(r"[?&](api_key|key|token)=", "\n".join(blocks))


def _cli(env: dict[str, str], *args: str) -> str:
    out = subprocess.run([sys.executable, "-m", "pneumarm.cli", *args], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=120, check=True)
    return out.stdout


@pytest.mark.skipif(shutil.which("curl") is None or shutil.which("jq") is None,
                    reason="curl and jq are needed (.ci/run installs jq)")
def test_clinic_api_walkthrough_runs(tmp_path: Path) -> None:
    data = tmp_path / "data"
    env = {**os.environ, "PNEUMARM_DATA_DIR": str(data),
           "PNEUMARM_ARGON2_TIME_COST": "1", "PNEUMARM_ARGON2_MEMORY_KIB": "64"}
    env.pop("PNEUMARM_DATABASE_URL", None)
    seeded = _cli(env, "demo-seed")
    info = ast.literal_eval(next(line for line in seeded.splitlines() if line.startswith("{")))
    key_out = _cli(env, "api-keys", "create", "--clinic", info["clinic"], "--name", "EHR sync",
                   "--scope", "read:patients", "--scope", "write:patients",
                   "--scope", "read:sessions", "--scope", "read:reports")
    key = next(w for w in key_out.split() if w.startswith("pk_"))

    port = _free_port()
    log = (tmp_path / "server.log").open("wb")
    server = subprocess.Popen(
        [sys.executable, "-m", "pneumarm.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
         "--log-level", "warning"], cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=log)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(600):
            try:
                if httpx.get(f"{base}/readyz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if server.poll() is not None:
                break
            time.sleep(0.1)
        else:
            pytest.fail("server did not become ready")
        assert server.poll() is None, (tmp_path / "server.log").read_text()[-2000:]

        script = "set -euo pipefail\n" + "\n".join(_blocks())
        run = subprocess.run(
            ["bash", "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300,
            env={**env, "PNEUMARM_URL": base, "PNEUMARM_KEY": key,
                 "ADMIN_EMAIL": info["admin"]["email"],
                 "ADMIN_PASSWORD": info["admin"]["password"]})
        assert run.returncode == 0, f"stdout:\n{run.stdout[-3000:]}\nstderr:\n{run.stderr[-3000:]}"
        out = run.stdout
        assert "%PDF" in out
        assert '"resourceType": "Bundle"' in out
        assert '"secret_shown_once": true' in out
        assert "seq,t_s" in out
        assert not list(tmp_path.glob("*.pdf"))  # the page cleans up after itself
        # the patient the page created is there, with the PATCHed mass
        me = httpx.get(f"{base}/api/v1/patients", params={"q": "EHR-000123"},
                       headers={"Authorization": f"Bearer {key}"}).json()
        assert me["total"] == 1 and me["items"][0]["body_mass_kg"] == 66.5
    finally:
        server.terminate()
        try:
            server.wait(timeout=15)
        except subprocess.TimeoutExpired:
            server.kill()
