"""A therapist of another clinic cannot see a patient of the demo clinic: not in the list, not
in a search, not by its address (page and API), not in the designer; and the demo clinic's
robot is not theirs either."""

from __future__ import annotations

import subprocess
import sys
import uuid
from contextlib import closing
from typing import Any

import pytest
from e2e_kit import ROOT, Shots, System

pytestmark = [pytest.mark.browser, pytest.mark.timeout(600)]

OTHER_PASSWORD = "other-clinic-Pa55word!"


def expect(obj: Any) -> Any:
    from playwright.sync_api import expect as _expect

    return _expect(obj)


def test_other_clinic_cannot_see_the_patient(system: System, new_page: Any, shots: Shots) -> None:
    mrn = f"SECRET-{uuid.uuid4().hex[:8].upper()}"
    with closing(system.api()) as c:
        r = c.post(
            "/api/v1/patients",
            json={
                "identifier": mrn,
                "given_name": "Segreta",
                "family_name": "Paziente",
                "birth_date": "1950-05-05",
                "sex": "female",
                "affected_side": "right",
                "body_mass_kg": 60,
                "upper_arm_length_mm": 290,
                "forearm_length_mm": 320,
                "rom": {
                    "shoulder_min_deg": -90,
                    "shoulder_max_deg": 30,
                    "elbow_min_deg": 20,
                    "elbow_max_deg": 130,
                },
            },
        )
        assert r.status_code == 201, r.text
        patient_id = r.json()["id"]
    email = f"therapist-{uuid.uuid4().hex[:6]}@other-clinic.example"
    made = subprocess.run(
        [sys.executable, "-m", "pneumarm.cli", "users", "create", "--clinic", "Other Clinic",
         "--email", email, "--role", "therapist", "--password-stdin",
         "--data-dir", str(system.data_dir)],
        input=OTHER_PASSWORD + "\n", text=True, capture_output=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert made.returncode == 0, made.stdout + made.stderr

    page = new_page()
    page.goto(system.url + "/")
    page.get_by_label("Email").fill(email)
    page.get_by_label("Password").fill(OTHER_PASSWORD)
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("navigation", name="Main")).to_be_visible()
    expect(page.get_by_text("Other Clinic")).to_be_visible()
    # the demo clinic's robot is not listed on their dashboard
    expect(page.get_by_text("No robots registered for this clinic.")).to_be_visible()

    page.get_by_role("link", name="Patients").click()
    expect(page.get_by_text("0 patients")).to_be_visible()
    page.get_by_label("Search").fill(mrn)
    expect(page.get_by_text("0 patients")).to_be_visible()
    assert page.get_by_text("Paziente Segreta").count() == 0

    page.goto(f"{system.url}/patients/{patient_id}")
    alert = page.get_by_role("alert")
    expect(alert).to_contain_text("Not found")
    assert page.get_by_text(mrn).count() == 0
    shots.take(page, "11-other-clinic-denied")

    api = page.request.get(f"{system.url}/api/v1/patients/{patient_id}")
    assert api.status == 404
    assert mrn not in api.text()
    live = page.request.get(f"{system.url}/api/v1/robots/{system.robot_id}")
    assert live.status == 404
    report = page.request.get(f"{system.url}/api/v1/patients/{patient_id}/report.pdf")
    assert report.status == 404

    page.goto(f"{system.url}/designer?patient={patient_id}")
    expect(page.get_by_role("alert").first).to_contain_text("Not found")
    assert page.get_by_text("Segreta").count() == 0
    assert not page.js_errors, page.js_errors
