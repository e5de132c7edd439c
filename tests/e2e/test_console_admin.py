"""Administration in the browser: users, robots and their controller tokens, API keys (the
secret shown once, then revoked), the audit log; a therapist cannot open it."""

from __future__ import annotations

import uuid
from typing import Any

import pytest
from e2e_kit import Shots, System

pytestmark = [pytest.mark.browser, pytest.mark.timeout(600)]


def expect(obj: Any) -> Any:
    from playwright.sync_api import expect as _expect

    return _expect(obj)


def login(page: Any, system: System, who: str) -> None:
    page.goto(system.url + "/")
    page.get_by_label("Email").fill(system.login[who]["email"])
    page.get_by_label("Password").fill(system.login[who]["password"])
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("navigation", name="Main")).to_be_visible()


def test_admin_screens(system: System, new_page: Any, shots: Shots) -> None:
    page = new_page()
    login(page, system, "admin")
    page.get_by_role("link", name="Administration").click()

    # users: a new therapist
    email = f"new-{uuid.uuid4().hex[:6]}@demo-clinic.example"
    page.get_by_label("Email").fill(email)
    page.get_by_label("Full name").fill("Nuova Terapista")
    page.get_by_label("Password").fill("short")
    page.get_by_role("button", name="Create user").click()
    expect(page.locator(".field-invalid").first).to_be_visible()  # the server names the field
    page.get_by_label("Password").fill("a-long-enough-Passw0rd")
    page.get_by_role("button", name="Create user").click()
    expect(page.get_by_role("cell", name=email)).to_be_visible()
    shots.take(page, "12-admin-users", full_page=True)

    # robots: a new controller token is shown once
    page.get_by_role("link", name="Robots").click()
    expect(page.get_by_role("cell", name="PNEUMARM-DEMO-CLINIC-01")).to_be_visible()
    serial = f"E2E-ROBOT-{uuid.uuid4().hex[:4].upper()}"
    page.get_by_label("Serial number").fill(serial)
    page.get_by_label("Name").fill("Spare robot")
    page.get_by_role("button", name="Register").click()
    expect(page.get_by_test_id("one-time-secret")).to_contain_text("rt_")
    shots.take(page, "13-admin-robots", full_page=True)
    page.get_by_role("button", name="Done").click()
    expect(page.get_by_test_id("one-time-secret")).to_have_count(0)

    # API keys: created with scopes, shown once, revoked
    page.get_by_role("link", name="API keys").click()
    key_name = f"EHR export {uuid.uuid4().hex[:4]}"
    page.get_by_label("Name").fill(key_name)
    page.get_by_label("read:assessments").check()
    page.get_by_role("button", name="Create key").click()
    secret = page.get_by_test_id("one-time-secret")
    expect(secret).to_contain_text("pk_")
    key = secret.inner_text().strip()
    r = page.request.get(
        system.url + "/api/v1/patients?limit=1", headers={"Authorization": f"Bearer {key}"}
    )
    assert r.status == 200
    page.get_by_role("button", name="Done").click()
    page.once("dialog", lambda d: d.accept())
    page.get_by_role("row", name=key_name).get_by_role("button", name="Revoke").click()
    expect(page.get_by_role("row", name=key_name)).to_contain_text("revoked")
    r = page.request.get(
        system.url + "/api/v1/patients?limit=1", headers={"Authorization": f"Bearer {key}"}
    )
    assert r.status == 401
    shots.take(page, "14-admin-keys", full_page=True)

    # the audit log, filtered by a prefix
    page.get_by_role("link", name="Audit log").click()
    page.get_by_label("Action").fill("api_key*")
    expect(page.get_by_test_id("audit-table")).to_contain_text("api_key")
    shots.take(page, "15-admin-audit")
    assert not page.js_errors, page.js_errors


def test_therapist_cannot_open_admin(system: System, new_page: Any) -> None:
    page = new_page()
    login(page, system, "therapist")
    assert page.get_by_role("link", name="Administration").count() == 0
    page.goto(system.url + "/admin/users")
    expect(page.get_by_text("This page is for administrators.")).to_be_visible()
    assert page.request.get(system.url + "/api/v1/users").status == 403
