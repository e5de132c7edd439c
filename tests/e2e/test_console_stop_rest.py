"""STOP at rest: once logged in the STOP bar is on every screen, also with no robot in use;
there its button and Escape e-stop every robot of the clinic (the demo clinic's simulated
robot confirms it), while Space keeps its usual job (it presses the focused button and sends
nothing). No motion is needed, so this holds on a loaded machine too."""

from __future__ import annotations

from contextlib import closing
from typing import Any

import pytest
from e2e_kit import Shots, System

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]


def expect(obj: Any) -> Any:
    from playwright.sync_api import expect as _expect

    return _expect(obj)


def test_stop_at_rest_stops_every_robot(system: System, new_page: Any, shots: Shots) -> None:
    page = new_page()
    page.goto(system.url + "/")
    page.get_by_label("Email").fill(system.login["therapist"]["email"])
    page.get_by_label("Password").fill(system.login["therapist"]["password"])
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("navigation", name="Main")).to_be_visible(timeout=60_000)

    sent: list[str] = []
    page.on(
        "request",
        lambda r: sent.append(r.url) if r.method == "POST" and r.url.endswith("/estop") else None,
    )
    for link in ("Today", "Patients", "Exercises"):
        page.get_by_role("navigation", name="Main").get_by_role("link", name=link).click()
        expect(page.get_by_test_id("stopbar")).to_be_visible()
        expect(page.get_by_test_id("stop-target")).to_contain_text("every robot of the clinic")
    page.get_by_role("navigation", name="Main").get_by_role("link", name="Patients").click()
    page.get_by_role("link", name="New patient").click()
    shots.take(page, "16-stop-at-rest")

    with closing(system.api()) as c:  # the clinic's robots (other tests may have added some)
        robots = [r["id"] for r in c.get("/api/v1/robots", params={"limit": 200}).json()["items"]]
    responses: list[Any] = []

    def on_response(r: Any) -> None:
        if r.request.method == "POST" and r.url.endswith("/estop"):
            responses.append(r)

    page.on("response", on_response)
    page.get_by_test_id("stop-button").click()
    expect(page.locator(".stop-status")).to_contain_text("confirmed")
    page.wait_for_timeout(500)
    answers = {r.url: r.json() for r in responses}
    urls = {f"{system.url}/api/v1/robots/{rid}/estop" for rid in robots}
    assert set(sent) == urls and len(sent) == len(urls), (sent, urls)  # each robot once
    demo = answers[f"{system.url}/api/v1/robots/{system.robot_id}/estop"]
    assert demo["delivered"] is True, demo  # the twin confirmed it
    for url, a in answers.items():
        assert a["delivered"] or a["status"] == "offline", (url, a)

    # Space on a focused button does that button's job (here: shows the form's errors)
    page.get_by_role("button", name="Save").focus()
    page.keyboard.press("Space")
    expect(page.locator("[data-field=given_name] .field-error")).to_have_text("Required.")
    assert len(sent) == len(urls), "Space at rest must not send a stop"

    # Escape, even from a text field, is STOP
    page.get_by_label("Given name").focus()
    with page.expect_response(lambda r: r.url.endswith(f"/robots/{system.robot_id}/estop")):
        page.keyboard.press("Escape")
    page.wait_for_timeout(500)
    assert len(sent) == 2 * len(urls)
    assert not page.js_errors, page.js_errors
