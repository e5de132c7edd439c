"""First load of the console on loopback, measured in Debian's Chromium (fresh profile each
time, so nothing is cached), plus the size of what the browser downloaded.

    .venv/bin/pneumarm run --robots 0 --port 8123 --data-dir /tmp/pneumarm-load &
    .venv/bin/python frontend/scripts/measure_load.py http://127.0.0.1:8123 --runs 7

Prints JSON: per run the time from navigation start to the login form being visible
(``login_visible_ms``), the navigation timing's ``domContentLoadedEventEnd`` and
``loadEventEnd`` (ms), and the transferred / decoded bytes of JavaScript; then the medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

from playwright.sync_api import sync_playwright

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

JS = """() => {
  const nav = performance.getEntriesByType('navigation')[0];
  const res = performance.getEntriesByType('resource').filter(r => r.name.endsWith('.js'));
  return {
    dcl_ms: nav.domContentLoadedEventEnd, load_ms: nav.loadEventEnd,
    js_transfer_bytes: res.reduce((a, r) => a + r.transferSize, 0),
    js_decoded_bytes: res.reduce((a, r) => a + r.decodedBodySize, 0),
  };
}"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    runs = []
    with sync_playwright() as p:
        for _ in range(a.runs):
            with tempfile.TemporaryDirectory() as profile:
                ctx = p.chromium.launch_persistent_context(
                    profile, executable_path="/usr/bin/chromium", args=ARGS, headless=True
                )
                page = ctx.pages[0] if ctx.pages else ctx.new_page()
                t0 = time.perf_counter()
                page.goto(a.url + "/")
                page.get_by_role("button", name="Sign in").wait_for()
                visible = (time.perf_counter() - t0) * 1e3
                page.wait_for_load_state("load")
                runs.append({"login_visible_ms": round(visible, 1), **page.evaluate(JS)})
                ctx.close()
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    print(json.dumps({"runs": runs, "median": med}, indent=1))


if __name__ == "__main__":
    main()
