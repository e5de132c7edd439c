"""Optional: the real viser page in Debian's Chromium through the proxy (Playwright, no browser
download). Runs only with ``PNEUMARM_BROWSER_TESTS=1`` (about 90 s with software WebGL on 2
cores) and is skipped when Playwright or /usr/bin/chromium is absent. Checks that the page loads
under the console's CSP (no violation reported), connects through the proxy, and saves light
and dark screenshots (``PNEUMARM_VIZ_SHOTS=<dir>`` keeps them) of a running session with a
patient: camera framing and labels are checked by eye (docs/viz.md shows them)."""

from __future__ import annotations

import math
import os
import shutil
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from viz_helpers import wait_until

from backend.core.security import SESSION_COOKIE
from backend.viz.wire import live_telemetry

CHROMIUM = "/usr/bin/chromium"
pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]
if os.environ.get("PNEUMARM_BROWSER_TESTS") != "1":  # pragma: no cover - opt-in
    pytest.skip("set PNEUMARM_BROWSER_TESTS=1 to drive Chromium", allow_module_level=True)
playwright = pytest.importorskip("playwright.sync_api")
if not Path(CHROMIUM).exists():  # pragma: no cover - depends on the machine
    pytest.skip("Debian's chromium is not installed", allow_module_level=True)


def _circle(k: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """(measured, reference) joint angles of sample k on a small circle, rad."""
    import numpy as np

    from controller.kinematics.planar import ik_batch
    from controller.model.params import default_robot

    a = 2 * math.pi * k / 150
    ref = np.array([[0.42 + 0.08 * math.cos(a), -0.30 + 0.08 * math.sin(a)]])
    lag = np.array([[0.42 + 0.08 * math.cos(a - 0.25), -0.30 + 0.08 * math.sin(a - 0.25)]])
    m = default_robot()
    qr, q = ik_batch(ref, m).q[0], ik_batch(lag, m).q[0]
    return (float(q[0]), float(q[1])), (float(qr[0]), float(qr[1]))


def test_viewer_page_in_chromium(vw: Any, tmp_path: Path) -> None:
    from clinical_factories import make_exercise, make_patient, make_session

    rid = vw.robot()
    c = vw.clients.a_therapist
    patient = make_patient(c)
    session = make_session(c, patient["id"], make_exercise(c)["id"])
    r = c.put(f"/api/v1/robots/{rid}/viewer/patient", json={"patient_id": patient["id"]})
    assert r.status_code == 204, r.text

    def stream(stop: threading.Event) -> None:
        k = 0
        while not stop.is_set():
            ks = [k, k + 1, k + 2]
            pairs = [_circle(i) for i in ks]
            msg = live_telemetry(
                rid, session["id"], ks, [i / 30 for i in ks], [p[0] for p in pairs],
                [p[1] for p in pairs],
            )  # fmt: skip
            vw.publish(rid, msg)
            k += 3
            time.sleep(0.1)

    out = Path(os.environ.get("PNEUMARM_VIZ_SHOTS") or tmp_path)
    out.mkdir(parents=True, exist_ok=True)
    console: list[str] = []
    if True:
        with playwright.sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM,
                args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
            )
            ctx = browser.new_context(viewport={"width": 1280, "height": 800})
            token = c.cookies[SESSION_COOKIE]
            base = f"http://127.0.0.1:{vw.server.port}"
            ctx.add_cookies([{"name": SESSION_COOKIE, "value": token, "url": base}])
            for theme, query in (("light", ""), ("dark", "?darkMode")):
                page = ctx.new_page()
                page.on("console", lambda m: console.append(m.text))
                page.goto(vw.page_url(rid) + query)
                page.wait_for_selector("canvas", timeout=60_000)
                wait_until(lambda: vw.hub.get(rid) and vw.hub.get(rid).viewers >= 1, 30, "viewer")
                stop = threading.Event()
                feeder = threading.Thread(target=stream, args=(stop,), daemon=True)
                feeder.start()
                page.wait_for_timeout(5000)  # scene replay, HDRI, a few seconds of the circle
                stop.set()
                feeder.join(5)
                # The page renders on demand and rasterises label glyphs within a per-frame
                # budget; with software WebGL the labels sometimes wait for more frames: a
                # pointer moving over the canvas (as a user's does) renders them.
                for i in range(40):
                    page.mouse.move(300 + i, 300 + (i % 3))
                    page.wait_for_timeout(100)
                page.wait_for_timeout(1000)
                page.screenshot(path=str(out / f"viz-{theme}.png"), timeout=120_000)
                page.close()
            browser.close()
    (out / "console.txt").write_text("\n".join(console))
    problems = [m for m in console if "Content Security Policy" in m or "Refused to" in m]
    assert problems == [], problems
    for theme in ("light", "dark"):
        shot = out / f"viz-{theme}.png"
        assert shot.stat().st_size > 20_000, f"{shot} looks empty"
    if os.environ.get("PNEUMARM_VIZ_SHOTS"):
        shutil.copy(out / "viz-light.png", out / "viz.png")
