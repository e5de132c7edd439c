"""End-to-end fixtures: the real system (``pneumarm run``: server, SQLite, demo seed, one
simulated robot as a child process) on a temporary data directory and a free port, and
Debian's Chromium driven by Playwright (never a downloaded browser).

- ``system`` (session scope): :class:`System` with the base URL, the demo logins, the data
  directory and the robot id; the robot is online when the fixture returns. Stopped at the end
  with SIGINT to its process group (the command stops its controllers, then the server), then
  SIGKILL for whatever is left.
- ``new_page``: a factory of pages, each in its own browser profile (a fresh user-data
  directory: separate cookies, so two logins never mix).
- ``shots``: where screenshots go (``test-artifacts/e2e/``); ``shots.take(page, name)``.

Browser tests are marked ``browser`` and skipped only when ``/usr/bin/chromium`` is missing
(``.ci/run`` installs it).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import closing
from pathlib import Path
from typing import Any

import pytest
from e2e_kit import (
    ARTIFACTS,
    CHROMIUM,
    CHROMIUM_ARGS,
    ROOT,
    START_TIMEOUT_S,
    Shots,
    System,
    ensure_built,
    wait_for,
)

#: systemd's ``Nice=-10`` of the controller service (docs/operations.md); the server gets it
#: too here, as it sends the heartbeats of the controller's 200 ms watchdog (see ``system``)
CONTROLLER_NICE = -10
SERVER_NICE = -10
#: the twin's control rate here (the product's default is 500 Hz: see ``system`` for why)
E2E_RATE_HZ = 200


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if CHROMIUM.exists():
        return
    skip = pytest.mark.skip(reason=f"{CHROMIUM} is not installed (apt-get install chromium)")
    for item in items:
        if "browser" in item.keywords:
            item.add_marker(skip)


def _spawn(
    cmd: list[str], log: Path, env: dict[str, str], nice: int = 0
) -> subprocess.Popen[bytes]:
    def child() -> None:
        # Ctrl-C semantics even when this pytest inherited an ignored SIGINT
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if nice:
            with contextlib.suppress(PermissionError):
                os.nice(nice)

    with log.open("ab") as out:
        return subprocess.Popen(
            cmd,
            cwd=ROOT,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=env,
            preexec_fn=child,
        )


@pytest.fixture(scope="session")
def system(tmp_path_factory: pytest.TempPathFactory) -> Iterator[System]:
    """``pneumarm run --robots 0`` (server, SQLite, demo seed) plus one
    ``pneumarm controller --sim`` for the demo robot, both started here."""
    ensure_built()
    data = tmp_path_factory.mktemp("pneumarm-e2e")
    log = data / "run.log"
    # Not the product's defaults, on purpose. This machine is shared (2 cores, up to 8 test
    # suites at once). Tried on 2026-12-13 with the defaults (500 Hz loop, the server's own
    # offline timeout) and the controller at the production priority (docs/operations.md:
    # systemd ``Nice=-10``), load average 6.6: the twin's loop raised ``loop_overrun``
    # (controller/runtime/rules.py: 5 consecutive ticks starting more than 0.5 periods late,
    # i.e. about 10 ms of degraded scheduling at 500 Hz) every 2-3 s, so 3 of the 4 sessions
    # were protective-stopped before or while the UI drove them, and the flow failed. A bare
    # 500 Hz loop measured here under 3 busy processes: 20 such trips in 20 s at nice 0, 2 at
    # nice -10, 1 under SCHED_FIFO. That rule is the product's safety policy, with its own tests
    # (tests/controller); what this test checks is the console. So: a 200 Hz loop (the same
    # 5-tick rule then tolerates 25 ms), and the server declares the robot offline (aborting
    # its session) after 6 s instead of 1 s. The controller's 200 ms heartbeat watchdog stays
    # the product's: no setting outside the runtime can relax it (controller/link/config.py),
    # and it tripped every few seconds at load average 30+ ("no heartbeat for 2xx ms": the
    # server's event loop starved), a re-arm refused while it lasts; so the server runs at
    # Nice=-10 as well, and prepare_and_start in test_console_e2e.py ends a session that was
    # protective-stopped anyway and takes another.
    env = {
        **os.environ,
        "PYTHONUNBUFFERED": "1",
        "PNEUMARM_LINK_OFFLINE_TIMEOUT_S": "6.0",
    }
    procs: list[subprocess.Popen[bytes]] = []
    try:
        server = _spawn(
            [sys.executable, "-m", "pneumarm.cli", "run", "--robots", "0", "--port", "0",
             "--data-dir", str(data)],
            log, env, nice=SERVER_NICE,
        )  # fmt: skip
        procs.append(server)

        def started() -> str | None:
            if server.poll() is not None:
                raise AssertionError(f"pneumarm run exited with {server.returncode}")
            m = re.search(
                r"Pneumarm console: (http://[0-9.]+:\d+)/", log.read_text(errors="replace")
            )
            return m.group(1) if m else None

        url = wait_for(started, START_TIMEOUT_S, "the console server", log)
        login = json.loads((data / "demo-login.json").read_text())
        sysm = System(url=url, data_dir=data, login=login, robot_id="", log=log)
        with closing(sysm.api("admin")) as admin:
            robot = admin.get("/api/v1/robots").json()["items"][0]
            token = admin.post(f"/api/v1/robots/{robot['id']}/token").json()["token"]
        sysm.robot_id = robot["id"]
        procs.append(
            _spawn(
                [sys.executable, "-m", "pneumarm.cli", "controller", "--server",
                 url.replace("http://", "ws://"), "--robot-id", robot["id"], "--sim",
                 "--rate", str(E2E_RATE_HZ), "--spool", str(data / "robot.spool.db")],
                log, {**env, "PNEUMARM_ROBOT_TOKEN": token}, nice=CONTROLLER_NICE,
            )
        )  # fmt: skip
        with closing(sysm.api()) as c:

            def online() -> bool:
                r = c.get(f"/api/v1/robots/{robot['id']}/link").json()
                return bool(r["online"]) and r["state"] == "idle"

            wait_for(online, START_TIMEOUT_S, "the simulated robot (online, idle)", log)
        yield sysm
    finally:
        for p in reversed(procs):
            _stop(p)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """SIGINT to the process group we started (the command stops its controllers, then the
    server), then SIGKILL to what is left of that group."""
    try:
        pgid = os.getpgid(proc.pid)
    except ProcessLookupError:
        return
    try:
        os.killpg(pgid, signal.SIGINT)
        proc.wait(timeout=30)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        pass
    time.sleep(1.0)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pgid, signal.SIGKILL)
    proc.wait(timeout=10)


@pytest.fixture(scope="session")
def playwright_driver() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        yield p


@pytest.fixture
def new_page(playwright_driver: Any) -> Iterator[Callable[..., Any]]:
    """``new_page(locale="en-GB", viewer3d=False, bypass_csp=False)``: a page in a fresh browser
    profile (the 3D view off unless asked for: it renders in software here; ``bypass_csp`` for
    pages that inject a test script, such as the axe audit)."""
    contexts: list[Any] = []
    dirs: list[tempfile.TemporaryDirectory[str]] = []

    def make(
        locale: str = "en-GB",
        width: int = 1440,
        height: int = 1000,
        viewer3d: bool = False,
        bypass_csp: bool = False,
    ) -> Any:
        d = tempfile.TemporaryDirectory(prefix="pneumarm-chromium-")
        dirs.append(d)
        ctx = playwright_driver.chromium.launch_persistent_context(
            d.name,
            executable_path=str(CHROMIUM),
            args=CHROMIUM_ARGS,
            headless=True,
            locale=locale,
            viewport={"width": width, "height": height},
            bypass_csp=bypass_csp,
        )
        ctx.set_default_timeout(30_000)
        if not viewer3d:  # software WebGL would take a core of this shared machine
            ctx.add_init_script("try { localStorage.setItem('pneumarm.viewer3d', 'off') } catch {}")
        contexts.append(ctx)
        page = ctx.pages[0] if ctx.pages else ctx.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.js_errors = errors  # type: ignore[attr-defined]
        csp: list[str] = []  # the CSP must allow everything the console does
        page.on(
            "console",
            lambda m: csp.append(m.text) if "Content Security Policy" in m.text else None,
        )
        page.csp_errors = csp  # type: ignore[attr-defined]
        return page

    yield make
    for ctx in contexts:
        ctx.close()
    for d in dirs:
        d.cleanup()


@pytest.fixture(scope="session")
def shots() -> Shots:
    return Shots(ARTIFACTS)
