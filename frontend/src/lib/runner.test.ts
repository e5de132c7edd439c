import { describe, expect, it } from "vitest";
import type { Session } from "../api/types";
import { armReadiness, CHECKLIST, eventAlarm, phaseOf } from "./runner";
import { alignSeries, interpAt } from "./series";

const all = Object.fromEntries(CHECKLIST.map((c) => [c, true])) as Record<(typeof CHECKLIST)[number], boolean>;
const ok = { checks: all, consent: true, feasible: true, robotOnline: true, robotState: "idle", painBefore: 2 };

describe("session runner logic", () => {
  it("arms only when every check holds", () => {
    expect(armReadiness(ok)).toEqual({ ok: true, missing: [] });
    expect(armReadiness({ ...ok, checks: { ...all, strapped: false } }).missing).toEqual(["check.strapped"]);
    expect(armReadiness({ ...ok, consent: false }).missing).toContain("runner.missing_consent");
    expect(armReadiness({ ...ok, feasible: false }).missing).toContain("runner.missing_feasible");
    expect(armReadiness({ ...ok, feasible: null }).missing).toContain("runner.missing_preview");
    expect(armReadiness({ ...ok, robotOnline: false }).missing).toContain("runner.missing_online");
    expect(armReadiness({ ...ok, robotState: "fault" }).missing).toContain("runner.missing_fault");
    expect(armReadiness({ ...ok, robotState: "running" }).missing).toContain("runner.missing_busy");
    expect(armReadiness({ ...ok, robotState: "estopped" }).ok).toBe(true); // a new session re-arms
    expect(armReadiness({ ...ok, painBefore: null }).missing).toContain("runner.missing_pain");
  });
  it("phase from the session and the robot", () => {
    const s = (status: Session["status"]) => ({ status }) as Session;
    expect(phaseOf(null, "idle", false)).toBe("setup");
    expect(phaseOf(s("planned"), "idle", false)).toBe("checklist");
    expect(phaseOf(s("planned"), "armed", false)).toBe("checklist"); // armed by someone else
    expect(phaseOf(s("planned"), "armed", true)).toBe("armed");
    expect(phaseOf(s("running"), "running", true)).toBe("running");
    expect(phaseOf(s("running"), "paused", true)).toBe("paused");
    expect(phaseOf(s("stopped"), "estopped", true)).toBe("ended");
  });
  it("events that go to the banner", () => {
    const e = { id: "1", kind: "alarm" as const, priority: "medium" as const, message: "m", at: "2026-01-01T00:00:00Z" };
    expect(eventAlarm(e)?.priority).toBe("medium");
    expect(eventAlarm({ ...e, priority: "info" })).toBeNull();
    expect(eventAlarm({ ...e, kind: "note" })).toBeNull();
  });
});

describe("telemetry series alignment", () => {
  it("interpolates onto one time axis, never extrapolates", () => {
    const a = { t: [0, 1, 2], v: [0, 10, 20] };
    const b = { t: [0.5, 1.5], v: [5, 15] };
    const [x, va, vb] = alignSeries([a, b]);
    expect(x).toEqual([0, 0.5, 1, 1.5, 2]);
    expect(va).toEqual([0, 5, 10, 15, 20]);
    expect(vb).toEqual([null, 5, 10, 15, null]);
    expect(interpAt({ t: [0, 1], v: [0, null] }, 0.5)).toBeNull();
  });
});
