"""docs/reports.md stays true: every metric of the registry is defined there, the endpoints
it lists exist, and its signature-verification snippets verify what the dispatcher signs."""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from backend.reports import webhooks as wh
from backend.reports.definitions import METRICS

DOC = Path(__file__).resolve().parents[3] / "docs" / "reports.md"


def test_every_metric_is_defined_in_the_docs() -> None:
    text = DOC.read_text()
    missing = [m.key for m in METRICS if f"`{m.key}` (`{m.code}`)" not in text]
    assert not missing, f"add these metrics to docs/reports.md: {missing}"


def test_documented_routes_exist(tmp_path: Path) -> None:
    from backend.core.settings import Settings
    from backend.main import create_app

    app = create_app(Settings(mode="dev", data_dir=tmp_path, auto_migrate=False,
                              database_url=f"sqlite:///{tmp_path / 'docs.db'}"))
    paths = set(app.openapi()["paths"])
    app.state.db.dispose()
    for p in ("/api/v1/sessions/{session_id}/report.pdf", "/api/v1/patients/{patient_id}/fhir",
              "/api/v1/fhir/CodeSystem/pneumarm-metrics", "/api/v1/webhooks/{endpoint_id}/ping",
              "/api/v1/sessions/{session_id}/telemetry.parquet",
              "/api/v1/sessions/{session_id}/rom-assessment"):
        assert p in paths, p


def test_python_verification_snippet() -> None:
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S)
    assert code is not None
    ns: dict[str, object] = {}
    exec(code.group(1), ns)  # our own documentation
    verify = ns["verify"]
    secret, body = wh.new_secret(), b'{"id":"x","type":"report.ready"}'
    header = wh.sign(secret, int(time.time()), body)
    assert verify(secret, header, body) is True  # type: ignore[operator]
    assert verify(secret, header, body + b"x") is False  # type: ignore[operator]


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")
def test_shell_verification_snippet(tmp_path: Path) -> None:
    blocks = re.findall(r"```sh\n(.*?)```", DOC.read_text(), re.S)
    script = blocks[0]
    secret, body = wh.new_secret(), b'{"id":"y","type":"session.completed","data":{}}'
    (tmp_path / "body.json").write_bytes(body)
    for header, want in ((wh.sign(secret, int(time.time()), body), "valid signature"),
                         (wh.sign("whsec_wrong", int(time.time()), body), "INVALID")):
        out = subprocess.run(["bash", "-c", script], cwd=tmp_path, capture_output=True,
                             text=True, env={"SIG_HEADER": header, "SECRET": secret,
                                             "PATH": "/usr/bin:/bin"}, check=True)
        assert out.stdout.strip() == want, out
