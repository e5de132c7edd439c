"""The console's typed API client (frontend/src/api/schema.d.ts) is generated from the server's
OpenAPI; this fails when the committed file is stale. Fix: ``cd frontend && npm run gen:api``
and commit the result."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from e2e_kit import ROOT

FRONTEND = ROOT / "frontend"
SCHEMA = FRONTEND / "src" / "api" / "schema.d.ts"
GENERATOR = FRONTEND / "node_modules" / ".bin" / "openapi-typescript"


@pytest.mark.timeout(300)
def test_committed_api_schema_matches_the_server(tmp_path: Path) -> None:
    if shutil.which("node") is None:
        pytest.skip("node is not installed")
    assert GENERATOR.exists(), "frontend dependencies missing: cd frontend && npm ci"
    openapi = tmp_path / "openapi.json"
    subprocess.run(
        [sys.executable, str(FRONTEND / "scripts" / "dump_openapi.py"), str(openapi)],
        check=True, cwd=ROOT, capture_output=True, timeout=240,
    )  # fmt: skip
    out = tmp_path / "schema.d.ts"
    subprocess.run(
        [str(GENERATOR), str(openapi), "--default-non-nullable=false", "-o", str(out)],
        check=True, cwd=FRONTEND, capture_output=True, timeout=240,
    )  # fmt: skip
    fresh = out.read_text()
    committed = SCHEMA.read_text()
    assert fresh == committed, (
        "frontend/src/api/schema.d.ts is stale: the server's API changed. Run "
        "`cd frontend && npm run gen:api` and commit src/api/schema.d.ts."
    )
