"""Automated accessibility audit of every console screen with axe-core (the npm devDependency in
frontend/node_modules, injected from disk: nothing is fetched at run time).

Each screen (login, dashboard, patients, patient page, designer, runner setup and checklist,
session report, the four admin tabs) is audited in English and Italian against the WCAG 2.0 /
2.1 A and AA rules (colour contrast included); a violation of impact serious or critical fails
the test. The console has one (light) theme. In English every screen is also walked with Tab:
the skip link comes first and the STOP button is reached. The per-screen result (rules
checked, violations by impact) goes to test-artifacts/e2e/axe.json.
"""

from __future__ import annotations

import contextlib
import json
import os
from contextlib import closing
from typing import Any

import pytest
from e2e_kit import ARTIFACTS, FRONTEND, System

pytestmark = [pytest.mark.browser, pytest.mark.timeout(600)]

AXE = FRONTEND / "node_modules" / "axe-core" / "axe.min.js"
WCAG_TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]
FAILING = {"serious", "critical"}
LOCALES = os.environ.get("PNEUMARM_E2E_AXE_LOCALES", "en-GB,it-IT").split(",")

RUN_AXE = """async (tags) => {
  const r = await axe.run(document, {
    runOnly: { type: "tag", values: tags },
    resultTypes: ["violations"],
  });
  const ids = new Set();
  for (const group of [r.violations, r.passes, r.incomplete, r.inapplicable]) {
    for (const rule of group) ids.add(rule.id);
  }
  return {
    url: location.pathname + location.search,
    h1: (document.querySelector("h1") || {}).textContent || "",
    rules: [...ids].sort(),
    incomplete: r.incomplete.map((v) => ({
      id: v.id, impact: v.impact, count: v.nodes.length,
      nodes: v.nodes.slice(0, 5).map((n) => ({ target: n.target, summary: n.failureSummary })),
    })),
    violations: r.violations.map((v) => ({
      id: v.id, impact: v.impact, help: v.help,
      nodes: v.nodes.slice(0, 5).map((n) => ({ target: n.target, summary: n.failureSummary })),
      count: v.nodes.length,
    })),
  };
}"""


PLANT_LOW_CONTRAST = """() => {
  const p = document.createElement("p");
  p.textContent = "planted: grey on white";
  p.style.cssText = "color:#c8c8c8;background:#ffffff;font-size:14px";
  document.querySelector("main").appendChild(p);
}"""


def expect(obj: Any) -> Any:
    from playwright.sync_api import expect as _expect

    return _expect(obj)


def login(page: Any, system: System, who: str) -> None:
    """Log in whatever the page's language (by the fields' types, not their labels)."""
    page.goto(system.url + "/")
    page.locator("input[type=email]").fill(system.login[who]["email"])
    page.locator("input[type=password]").fill(system.login[who]["password"])
    page.locator("form button[type=submit]").click()
    expect(page.get_by_test_id("stopbar")).to_be_visible(timeout=60_000)  # a loaded machine


def settle(page: Any) -> None:
    """The screen's heading is there and its requests are done (the live WebSocket aside)."""
    expect(page.locator("main h1").first).to_be_visible()
    with contextlib.suppress(Exception):  # a poll kept the network busy: audit what is there
        page.wait_for_load_state("networkidle", timeout=15_000)
    expect(page.locator("p.loading, main [role=status]:has-text('…')")).to_have_count(0)


def keyboard_reaches_stop(page: Any, screen: str, max_tabs: int = 300) -> None:
    """From the top of the page, Tab lands first on the skip link, and reaches the STOP button
    (every control on the way is focusable in order; none traps the focus)."""
    page.evaluate("document.activeElement && document.activeElement.blur()")
    page.evaluate("window.scrollTo(0, 0)")
    page.locator("body").focus()
    page.keyboard.press("Tab")
    first = page.evaluate("document.activeElement && document.activeElement.className")
    assert "skip-link" in (first or ""), f"{screen}: the first Tab went to {first!r}"
    for _ in range(max_tabs):
        page.keyboard.press("Tab")
        if page.evaluate("document.activeElement?.dataset?.testid") == "stop-button":
            return
    raise AssertionError(f"{screen}: STOP not reached in {max_tabs} Tabs")


def audit(page: Any) -> dict[str, Any]:
    if not page.evaluate("typeof window.axe !== 'undefined'"):
        page.add_script_tag(path=str(AXE))
    out: dict[str, Any] = page.evaluate(RUN_AXE, WCAG_TAGS)
    return out


def test_every_screen_passes_axe(system: System, new_page: Any) -> None:
    assert AXE.exists(), f"{AXE} is missing: cd frontend && npm install"
    with closing(system.api()) as c:
        patients = c.get("/api/v1/patients", params={"limit": 200}).json()["items"]
        sessions = c.get("/api/v1/sessions", params={"limit": 200}).json()["items"]
        done = next(s for s in sessions if s["status"] in ("completed", "stopped"))
        patient = next(p for p in patients if p["id"] == done["patient_id"])
        r = c.post(
            "/api/v1/sessions",
            json={"patient_id": patient["id"], "exercise_id": done["exercise_id"],
                  "robot_id": system.robot_id},
        )  # fmt: skip
        assert r.status_code == 201, r.text
        planned = r.json()

    def designer(page: Any) -> None:
        expect(page.get_by_test_id("rom-region")).to_be_visible()
        expect(page.get_by_test_id("verdict")).not_to_be_empty(timeout=60_000)

    def runner_setup(page: Any) -> None:
        expect(page.get_by_test_id("prepare-session")).to_be_visible()

    def runner_checklist(page: Any) -> None:
        expect(page.locator("section.checklist")).to_be_visible()
        expect(page.get_by_test_id("preview-check")).not_to_be_empty(timeout=60_000)

    therapist_screens: list[tuple[str, str, Any]] = [
        ("dashboard", "/", None),
        ("patients", "/patients", None),
        ("patient-form", f"/patients/{patient['id']}/edit", None),
        ("patient", f"/patients/{patient['id']}", None),
        ("designer", f"/designer?patient={patient['id']}", designer),
        ("runner-setup", f"/run?robot={system.robot_id}", runner_setup),
        ("runner-checklist", f"/run?session={planned['id']}", runner_checklist),
        ("session-detail", f"/sessions/{done['id']}", None),
    ]
    admin_screens: list[tuple[str, str, Any]] = [
        (f"admin-{tab}", f"/admin/{tab}", None) for tab in ("users", "robots", "keys", "audit")
    ]
    results: dict[str, Any] = {}
    try:
        for locale in LOCALES:
            lang = locale[:2]
            page = new_page(locale=locale, bypass_csp=True)  # the injected axe script
            page.goto(system.url + "/")
            expect(page.locator("input[type=email]")).to_be_visible()
            results[f"{lang}/login"] = audit(page)
            if lang == "en":  # the audit does see a contrast failure (then the page is reloaded)
                page.evaluate(PLANT_LOW_CONTRAST)
                planted = audit(page)["violations"]
                assert any(v["id"] == "color-contrast" and v["impact"] in FAILING
                           for v in planted), planted  # fmt: skip
            for who, screens in (("therapist", therapist_screens), ("admin", admin_screens)):
                login(page, system, who)
                for name, path, ready in screens:
                    page.goto(system.url + path)
                    if ready:
                        ready(page)
                    settle(page)
                    results[f"{lang}/{name}"] = audit(page)
                    if lang == "en":
                        keyboard_reaches_stop(page, name)
                page.context.clear_cookies()
    finally:
        with closing(system.api()) as c:
            c.delete(f"/api/v1/sessions/{planned['id']}")
        shown = list(results.values())
        summary = {
            "tags": WCAG_TAGS,
            "screens": len(results),
            "rules_checked": len({r for x in shown for r in x["rules"]}),
            "incomplete_rules": sorted({i["id"] for x in shown for i in x["incomplete"]}),
            "violations_by_impact": _by_impact(results),
            "per_screen": results,
        }
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        (ARTIFACTS / "axe.json").write_text(json.dumps(summary, indent=1))
    failing = {
        screen: [f"{v['id']} ({v['impact']}, {v['count']}x): {v['help']} {v['nodes'][:2]}"
                 for v in r["violations"] if v["impact"] in FAILING]
        for screen, r in results.items()
    }  # fmt: skip
    failing = {k: v for k, v in failing.items() if v}
    assert not failing, json.dumps(failing, indent=1)


def _by_impact(results: dict[str, Any]) -> dict[str, int]:
    """Violating nodes by impact, over every screen."""
    out: dict[str, int] = {}
    for r in results.values():
        for v in r["violations"]:
            key = v["impact"] or "none"
            out[key] = out.get(key, 0) + v["count"]
    return out
