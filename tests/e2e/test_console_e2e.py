"""The therapist console end to end, in Debian's Chromium, against the real server and a
simulated robot (``pneumarm run``): log in, create a patient, design the 300 mm circle, see it
rejected where it leaves the patient's range of motion and why, fix it, run it, watch live data
arrive, press STOP (the button, then Space on a focused button, then Escape on a focused
select), see the stopped state and the event, and open the session report (STOP at rest:
test_console_stop_rest.py). Screenshots of each screen go to test-artifacts/e2e/."""

from __future__ import annotations

import json
import re
import time
import uuid
from typing import Any

import pytest
from e2e_kit import ARTIFACTS, Shots, System
from playwright.sync_api import TimeoutError as PlaywrightTimeoutError

pytestmark = [pytest.mark.browser, pytest.mark.timeout(900)]

ROM = {"shoulder_min": "-90", "shoulder_max": "30", "elbow_min": "20", "elbow_max": "130"}
#: where the 300 mm circle leaves this patient's ROM, and where it fits (mm, shoulder frame)
BAD_CENTRE = ("380", "-100")
GOOD_CENTRE = ("500", "-100")


def expect(obj: Any) -> Any:
    from playwright.sync_api import expect as _expect

    return _expect(obj)


def login(page: Any, system: System, who: str = "therapist") -> None:
    page.goto(system.url + "/")
    page.get_by_label("Email").fill(system.login[who]["email"])
    page.get_by_label("Password").fill(system.login[who]["password"])
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("navigation", name="Main")).to_be_visible()


def samples(page: Any) -> int:
    text = page.get_by_test_id("live-numbers").inner_text()
    m = re.search(r"([\d,.]+) samples received", text)
    return int(re.sub(r"[,.]", "", m.group(1))) if m else 0


def end_current(page: Any) -> None:
    """End whatever session the runner shows (the shared machine may have protective-stopped
    the robot), then wait for the ended state."""
    for test_id in ("end-session", "stop-button"):
        button = page.get_by_test_id(test_id)
        if button.count() and button.is_visible() and button.is_enabled():
            button.click()
            break
    expect(page.get_by_test_id("ended")).to_be_visible(timeout=30_000)


def prepare_and_start(page: Any, shots: Shots | None = None, attempts: int = 4) -> None:
    """From the runner's setup (patient, exercise, robot chosen): prepare, tick the checklist,
    arm, start, and wait until live data arrives. This machine is shared: the twin's loop
    sometimes overruns, or the server's heartbeat comes later than the controller's 200 ms
    watchdog allows, and the controller answers with a protective stop (its job), or refuses to
    arm while the breach lasts. A refused arm is tried again; a session that was stopped is
    ended and another one taken; at most ``attempts`` tries in all."""
    prepare = True
    for attempt in range(attempts):
        arm = page.get_by_test_id("arm")
        if prepare:
            page.get_by_test_id("prepare-session").click()
            checklist = page.locator("section.checklist")
            expect(checklist).to_be_visible()
            expect(page.get_by_test_id("preview-check")).to_contain_text(
                "fits this patient", timeout=60_000
            )
            expect(arm).to_be_disabled()  # nothing ticked yet
            for box in checklist.get_by_role("checkbox").all():
                box.check()
            page.get_by_test_id("pain-before").fill("2")
        expect(arm).to_be_enabled()
        arm.click()
        try:
            start = page.get_by_test_id("start")
            expect(start).to_be_enabled(timeout=60_000)
            if shots:
                shots.take(page, "07-runner-armed")
            start.click()
            expect(page.get_by_test_id("robot-state")).to_contain_text("running", timeout=60_000)
            deadline = time.monotonic() + 60
            while samples(page) < 30 and time.monotonic() < deadline:
                page.wait_for_timeout(500)
            assert samples(page) >= 30, "no live telemetry arrived"
            expect(page.get_by_test_id("robot-state")).to_contain_text("running")
            return
        except (AssertionError, PlaywrightTimeoutError):  # e.g. Start gone before the click
            if attempt == attempts - 1:
                raise
            if arm.count() and arm.is_visible() and arm.is_enabled():
                prepare = False  # the arm was refused (a breach active): the same session
                page.wait_for_timeout(3000)
                continue
            end_current(page)
            page.get_by_test_id("new-session").click()
            prepare = True


def focused_control(page: Any) -> Any:
    """The Pause button while running (Space would pause it), else End the session."""
    pause = page.get_by_test_id("pause")
    return pause if pause.count() and pause.is_visible() else page.get_by_test_id("end-session")


def test_therapist_designs_runs_and_stops(system: System, new_page: Any, shots: Shots) -> None:
    page = new_page()
    t0 = time.perf_counter()
    page.goto(system.url + "/")
    expect(page.get_by_role("button", name="Sign in")).to_be_visible()
    first_load_ms = (time.perf_counter() - t0) * 1e3
    nav = page.evaluate("JSON.stringify(performance.getEntriesByType('navigation')[0])")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "first-load.json").write_text(
        json.dumps({"login_visible_ms": first_load_ms, "navigation": json.loads(nav)}, indent=1)
    )
    shots.take(page, "01-login")
    login(page, system)

    # dashboard: today's sessions, the robot with its live status
    expect(page.get_by_role("heading", name="Today", exact=True)).to_be_visible()
    demo_robot = page.get_by_test_id("robot-PNEUMARM-DEMO-CLINIC-01")
    expect(demo_robot.get_by_test_id("robot-status")).to_contain_text("Idle")
    shots.take(page, "02-dashboard")
    page.get_by_test_id("lang-switch").select_option("it")
    expect(page.get_by_role("heading", name="Sedute di oggi")).to_be_visible()
    shots.take(page, "02-dashboard-it")
    page.get_by_test_id("lang-switch").select_option("en")

    # a new patient: first the errors next to their fields, then a valid one
    page.get_by_role("link", name="Patients").click()
    page.get_by_role("link", name="New patient").click()
    mrn = f"E2E-{uuid.uuid4().hex[:8].upper()}"
    page.get_by_label("Identifier (MRN)").fill(mrn)
    page.get_by_label("Shoulder maximum").fill("-120")
    page.get_by_role("button", name="Save").click()
    expect(page.locator("[data-field=given_name] .field-error")).to_have_text("Required.")
    expect(page.locator("[data-field=shoulder_max_deg] .field-error")).to_contain_text(
        "greater than the minimum"
    )
    shots.take(page, "03-patient-form-errors", full_page=True)
    page.get_by_label("Given name").fill("Lucia")
    page.get_by_label("Family name").fill("Marino")
    page.get_by_label("Date of birth").fill("1958-03-14")
    page.get_by_label("Sex").select_option("female")
    page.get_by_label("Affected side").select_option("left")
    page.get_by_label("Body mass").fill("64,5")  # a decimal comma is fine
    page.get_by_label("Upper arm length").fill("300")
    page.get_by_label("Forearm length").fill("330")
    for key, value in ROM.items():
        label = {"shoulder_min": "Shoulder minimum", "shoulder_max": "Shoulder maximum",
                 "elbow_min": "Elbow minimum", "elbow_max": "Elbow maximum"}[key]  # fmt: skip
        page.get_by_label(label).fill(value)
    page.get_by_label("The patient gave informed consent").check()
    page.get_by_label("Date of consent").fill("2026-11-02")
    # the server's own checks land next to the field they name (the robot allows 100 mm/s)
    page.get_by_label("Hand speed limit").fill("400")
    page.get_by_role("button", name="Save").click()
    expect(page.locator("[data-field=max_ee_speed_mm_s] .field-error")).to_be_visible()
    page.locator("[data-field=max_ee_speed_mm_s]").scroll_into_view_if_needed()
    shots.take(page, "03b-patient-server-error")
    page.get_by_label("Hand speed limit").fill("80")
    page.get_by_role("button", name="Save").click()
    expect(page.get_by_role("heading", name=re.compile("Marino Lucia"))).to_be_visible()
    expect(page.get_by_test_id("rom-shoulder")).to_contain_text("-90 deg")
    patient_url = page.url
    shots.take(page, "04-patient", full_page=True)

    # the designer: the 300 mm circle, first where it leaves the patient's ROM
    page.get_by_role("link", name="Design an exercise").click()
    expect(page.get_by_test_id("rom-region")).to_be_visible()
    page.get_by_label("Circle").check()
    page.get_by_test_id("diameter").fill("300")
    page.get_by_test_id("centre-x").fill(BAD_CENTRE[0])
    page.get_by_test_id("centre-y").fill(BAD_CENTRE[1])
    page.get_by_test_id("speed").fill("60")
    page.get_by_test_id("repetitions").fill("3")
    verdict = page.get_by_test_id("verdict")
    expect(verdict).to_contain_text("No:", timeout=60_000)
    violations = page.get_by_test_id("violations")
    expect(violations).to_contain_text("Beyond the patient's range of motion")
    expect(violations).to_contain_text("the patient's")  # the why, in words, with the numbers
    expect(violations).to_contain_text("deg")
    expect(page.get_by_test_id("path-bad").first).to_be_visible()
    expect(page.get_by_test_id("violation-marker").first).to_be_visible()
    shots.take(page, "05-designer-rejected", full_page=True)
    shots.take(page, "05b-designer-rejected-screen")  # as seen: with the STOP bar
    page.get_by_test_id("centre-x").fill(GOOD_CENTRE[0])
    page.get_by_test_id("centre-y").fill(GOOD_CENTRE[1])
    expect(verdict).to_contain_text("Yes", timeout=60_000)
    assert page.get_by_test_id("path-bad").count() == 0
    shots.take(page, "06-designer-ok", full_page=True)
    page.get_by_test_id("exercise-name").fill(f"Circle 300 mm {mrn}")
    page.get_by_label("Also add it to this patient's therapy plan").check()  # a new 4-week plan
    page.get_by_test_id("save-exercise").click()
    expect(page.get_by_text(re.compile(r"Saved .*version 1"))).to_be_visible()

    # run it: checklist, arm, start, live data
    page.get_by_test_id("run-exercise").click()
    page.get_by_test_id("run-robot").select_option(system.robot_id)
    prepare_and_start(page, shots)
    expect(page.get_by_test_id("stop-button")).to_be_visible()
    deadline = time.monotonic() + 30  # let the charts show some movement
    while samples(page) < 240 and time.monotonic() < deadline:
        page.wait_for_timeout(500)
    shots.take(page, "08-runner-live")

    # STOP (the button)
    page.get_by_test_id("stop-button").click()
    expect(page.get_by_test_id("ended")).to_contain_text("stopped", timeout=30_000)
    expect(page.get_by_test_id("event-log")).to_contain_text("Emergency stop", timeout=30_000)
    expect(page.locator(".stop-status")).to_contain_text("stopped")
    shots.take(page, "09-runner-stopped")

    # after the session: pain and notes
    page.get_by_test_id("pain-after").fill("3")
    page.get_by_label("Notes").fill("Stopped by the therapist (e2e).")
    page.get_by_test_id("save-after").click()
    expect(page.get_by_text("Saved.")).to_be_visible()
    first_session = page.url

    # STOP by keyboard: Space while the Pause button has the focus stops (it does not pause)
    page.get_by_test_id("new-session").click()
    prepare_and_start(page)
    focused_control(page).focus()
    page.keyboard.press("Space")
    expect(page.get_by_test_id("ended")).to_contain_text("stopped", timeout=30_000)
    expect(page.get_by_test_id("event-log")).to_contain_text("Emergency stop", timeout=30_000)

    # and Escape, with the focus on a form control (the language select)
    page.get_by_test_id("new-session").click()
    prepare_and_start(page)
    page.get_by_test_id("lang-switch").focus()
    page.keyboard.press("Escape")
    expect(page.get_by_test_id("ended")).to_contain_text("stopped", timeout=30_000)
    expect(page.get_by_test_id("event-log")).to_contain_text("Emergency stop", timeout=30_000)
    assert page.get_by_test_id("lang-switch").input_value() == "en"

    # the first session's report
    page.goto(first_session)
    page.get_by_test_id("open-report").click()
    expect(page.get_by_role("heading", name="Session report")).to_be_visible()
    expect(page.get_by_test_id("report-links")).to_be_visible()
    expect(page.get_by_text("Stopped by the therapist (e2e).")).to_be_visible()
    page.wait_for_timeout(2500)
    shots.take(page, "10-session-detail", full_page=True)
    # the 3D replay (viser through the console's proxy), now that no robot is moving
    page.get_by_label("Show the 3D view").check()
    viewer = page.get_by_test_id("viewer-frame")
    expect(viewer).to_be_visible()
    src = viewer.get_attribute("src")
    assert src == f"/api/v1/robots/{system.robot_id}/viewer/"
    assert page.request.get(system.url + src).status == 200
    page.get_by_role("button", name="Replay").click()
    expect(page.get_by_text("Replaying in the 3D view.")).to_be_visible()
    page.wait_for_timeout(4000)
    viewer.scroll_into_view_if_needed()
    shots.take(page, "10b-session-replay-3d")
    pdf = page.get_by_test_id("report-pdf").get_attribute("href")
    r = page.request.get(system.url + pdf)
    assert r.status == 200 and r.headers["content-type"].startswith("application/pdf")

    # the patient page lists the stopped sessions
    page.goto(patient_url)
    expect(page.get_by_text("Stopped", exact=True).first).to_be_visible()
    expect(page.get_by_text(f"Plan: Circle 300 mm {mrn}")).to_be_visible()
    expect(page.get_by_text(f"Circle 300 mm {mrn}: 3 per week")).to_be_visible()
    assert page.get_by_text("Stopped", exact=True).count() >= 3

    assert not page.js_errors, page.js_errors
    assert not page.csp_errors, page.csp_errors
