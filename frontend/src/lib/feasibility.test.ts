import { describe, expect, it } from "vitest";
import type { Violation } from "../api/types";
import { translate, type MessageKey, type Vars } from "../i18n";
import { displayValue, explainViolation, groupTimes, groupViolations, noteText, pathRuns, violationsPerSample, worstSample } from "./feasibility";
import { degToRad } from "./units";

const v = (over: Partial<Violation>): Violation => ({
  kind: "rom_limit", message: "server words", joint: "elbow", sample_index: 0, time: 1, end_index: 0, end_time: 2,
  count: 1, worst_index: 150, value: degToRad(146.2), limit: degToRad(130), unit: "rad", ...over,
});

describe("feasibility highlighting", () => {
  const t = [0, 0.5, 1, 1.5, 2, 2.5, 3];
  it("marks the drawing samples inside each violation's time span", () => {
    const per = violationsPerSample({ t, violations: [v({ time: 1, end_time: 2 }), v({ time: 2.9, end_time: 2.9 })] });
    expect(per.map((x) => x.length > 0)).toEqual([false, false, true, true, true, false, true]);
    expect(per[6]).toEqual([1]);
  });
  it("a violation shorter than a drawing step still marks its nearest sample", () => {
    const per = violationsPerSample({ t: [0, 10, 20], violations: [v({ time: 11, end_time: 11.1 })] });
    expect(per.map((x) => x.length)).toEqual([0, 1, 0]);
  });
  it("cuts the path into OK and violating runs sharing their boundary points", () => {
    const path: [number, number][] = t.map((x) => [x * 100, 0]);
    const per = violationsPerSample({ t, violations: [v({ time: 1, end_time: 2 })] });
    const runs = pathRuns(path, per);
    expect(runs.map((r) => r.bad)).toEqual([false, true, false]);
    expect(runs[1]?.points[0]).toEqual([50, 0]); // starts where the OK run ended
    expect(runs[1]?.points.at(-1)).toEqual([200, 0]);
    expect(runs[1]?.violations).toEqual([0]);
  });
  it("null points split the path", () => {
    const runs = pathRuns([[0, 0], [1, 1], [null, null], [3, 3]], [[], [], [], []]);
    expect(runs).toHaveLength(2);
  });
  it("places the marker at the worst sample", () => {
    expect(worstSample({ t, check_rate_hz: 100 }, v({ worst_index: 150 }))).toBe(3);
    expect(worstSample({ t, check_rate_hz: 100 }, v({ kind: "geometry" }))).toBeNull();
  });
  it("groups the same problem across repetitions and keeps the worst", () => {
    const vs = [v({ time: 1 }), v({ joint: "shoulder", value: -1.66, limit: -1.57, time: 2 }), v({ time: 20, value: degToRad(150) }), v({ time: 40 })];
    const g = groupViolations(vs);
    expect(g).toHaveLength(2);
    expect(g[0]?.members).toEqual([0, 2, 3]);
    expect(g[0]?.worst).toBe(2);
    expect(groupTimes("en", vs, g[0]!, (n) => `and ${n} more`, 2)).toBe("1.0–2.0 s, 20.0–20.0 s and 1 more");
  });
});

describe("violations in words", () => {
  const ten = (k: Parameters<typeof translate>[1], vars?: Record<string, string | number>) => translate("en", k, vars);
  const tit = (k: Parameters<typeof translate>[1], vars?: Record<string, string | number>) => translate("it", k, vars);
  it("says what, where, how much and which limit, in deg and mm", () => {
    const text = explainViolation(ten, "en", v({}));
    expect(text).toBe("The elbow would bend to 146.2 deg (from 1.0 s to 2.0 s), beyond the patient's maximum of 130.0 deg by 16.2 deg.");
    const far = explainViolation(ten, "en", v({ kind: "unreachable", joint: null, value: 0.9, limit: 0.82, unit: "m" }));
    expect(far).toContain("900 mm from the shoulder");
    expect(far).toContain("too far by 80 mm");
  });
  it("in Italian too, with the decimal comma", () => {
    expect(explainViolation(tit, "it", v({}))).toContain("146,2 °");
    expect(explainViolation(tit, "it", v({ joint: "shoulder", value: -1.66, limit: -1.57 }))).toContain("abbassato");
  });
  it("falls back to the server's words for what it cannot word", () => {
    expect(explainViolation(ten, "en", v({ kind: "geometry", value: null, limit: null }))).toBe("server words");
    expect(explainViolation(ten, "en", v({ kind: "something_new" }))).toBe("server words");
  });
  it("shows SI values in therapists' units", () => {
    expect(displayValue("en", 0.05, "m/s")).toBe("50 mm/s");
    expect(displayValue("en", degToRad(30), "rad/s")).toBe("30.0 deg/s");
    expect(displayValue("en", 12.34, "N m")).toBe("12.3 N·m");
  });
});

describe("preview notes", () => {
  const itT = (k: MessageKey, v?: Vars) => translate("it", k, v);
  it("word the planner's known notes from their numbers, and keep unknown ones", () => {
    expect(noteText(itT, "it", "duration lengthened from 3.00 s to 5.25 s to stay within the speed, acceleration and jerk limits")).toBe(
      "La durata è stata allungata da 3,00 s a 5,25 s per restare nei limiti di velocità, accelerazione e jerk.",
    );
    expect(noteText(itT, "it", "checked the first 2 of 40 repetitions (the others repeat them)")).toMatch(/^Controllate le prime 2 di 40/);
    expect(noteText(itT, "it", "The path turns tightly (radius 4.5 mm); the whole movement is slowed so that the acceleration there stays within its limit.")).toMatch(/raggio 4,5 mm/);
    expect(noteText(itT, "it", "a brand new note")).toBe("a brand new note");
  });
});
