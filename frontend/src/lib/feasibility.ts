// The designer's feasibility display: which drawn samples of the preview violate something,
// the path cut into OK / violating runs for the canvas, and each violation in plain words.
import type { PreviewResult, Violation } from "../api/types";
import type { Locale, MessageKey, Vars } from "../i18n";
import { formatNumber, radToDeg, mToMm, unitLabel } from "./units";

export type Pt = readonly [number, number];

/** For each drawing sample (preview.t), the indices of the violations covering its time.
 * A violation shorter than one drawing step still marks its nearest sample. */
export function violationsPerSample(preview: Pick<PreviewResult, "t" | "violations">): number[][] {
  const t = preview.t;
  const out: number[][] = t.map(() => []);
  if (t.length === 0) return out;
  const first = t[0] ?? 0;
  const last = t[t.length - 1] ?? first;
  const step = t.length > 1 ? (last - first) / (t.length - 1) : 0;
  preview.violations.forEach((v, k) => {
    if (v.kind === "geometry") return; // the whole exercise: nothing to point at
    let any = false;
    t.forEach((ti, i) => {
      if (ti !== null && ti >= v.time - step / 2 && ti <= v.end_time + step / 2) {
        (out[i] as number[]).push(k);
        any = true;
      }
    });
    if (!any && step > 0) {
      const i = Math.min(t.length - 1, Math.max(0, Math.round((v.time - first) / step)));
      (out[i] as number[]).push(k);
    }
  });
  return out;
}

export interface Run {
  bad: boolean;
  /** Violations covering this run (indices into preview.violations). */
  violations: number[];
  points: Pt[];
}

/** The drawn path (mm) cut into runs of OK and violating samples; null points split runs.
 * Consecutive runs share their boundary point so the line has no gaps. */
export function pathRuns(path: ReadonlyArray<readonly [number | null, number | null]>, perSample: number[][]): Run[] {
  const runs: Run[] = [];
  let cur: Run | null = null;
  path.forEach(([x, y], i) => {
    if (x === null || y === null) {
      cur = null;
      return;
    }
    const vs = perSample[i] ?? [];
    const bad = vs.length > 0;
    const p: Pt = [x, y];
    if (cur && cur.bad === bad) {
      cur.points.push(p);
      for (const v of vs) if (!cur.violations.includes(v)) cur.violations.push(v);
    } else {
      const prev: Run | null = cur;
      cur = { bad, violations: [...vs], points: prev ? [prev.points[prev.points.length - 1] as Pt, p] : [p] };
      runs.push(cur);
    }
  });
  return runs;
}

/** Drawing sample nearest the violation's worst value (for a marker), or null. */
export function worstSample(preview: Pick<PreviewResult, "t" | "check_rate_hz">, v: Violation): number | null {
  const t = preview.t;
  if (t.length === 0 || v.kind === "geometry") return null;
  const tw = preview.check_rate_hz > 0 ? v.worst_index / preview.check_rate_hz : v.time;
  let best = -1;
  let bestD = Infinity;
  t.forEach((ti, i) => {
    if (ti === null) return;
    const d = Math.abs(ti - tw);
    if (d < bestD) {
      bestD = d;
      best = i;
    }
  });
  return best >= 0 ? best : null;
}

type T = (key: MessageKey, vars?: Vars) => string;

/** A value in the unit therapists read, formatted ("124 deg", "312 mm", "85 mm/s"). */
export function displayValue(locale: Locale, value: number, unit: string): string {
  switch (unit) {
    case "rad":
      return `${formatNumber(locale, radToDeg(value), 1)} ${unitLabel(locale, "deg")}`;
    case "rad/s":
      return `${formatNumber(locale, radToDeg(value), 1)} ${unitLabel(locale, "deg/s")}`;
    case "rad/s^2":
      return `${formatNumber(locale, radToDeg(value), 0)} ${unitLabel(locale, "deg")}/s²`;
    case "m":
      return `${formatNumber(locale, mToMm(value), 0)} mm`;
    case "m/s":
      return `${formatNumber(locale, mToMm(value), 0)} mm/s`;
    case "m/s^2":
      return `${formatNumber(locale, mToMm(value), 0)} mm/s²`;
    case "N·m":
    case "N m":
    case "Nm":
      return `${formatNumber(locale, value, 1)} N·m`;
    default:
      return `${formatNumber(locale, value, 2)}${unit && unit !== "1" ? ` ${unit}` : ""}`;
  }
}

/** One violation in plain words, in the therapist's language, with what to do about it.
 * Falls back to the server's (English) message for kinds this console does not word. */
export function explainViolation(t: T, locale: Locale, v: Violation): string {
  const when = t("feas.when", {
    t0: formatNumber(locale, v.time, 1),
    t1: formatNumber(locale, Math.max(v.end_time, v.time), 1),
  });
  const hasNumbers = v.value !== null && v.limit !== null;
  const value = hasNumbers ? displayValue(locale, v.value as number, v.unit) : "";
  const limit = hasNumbers ? displayValue(locale, v.limit as number, v.unit) : "";
  const excess = hasNumbers ? displayValue(locale, Math.abs((v.value as number) - (v.limit as number)), v.unit) : "";
  const joint = v.joint ? t(v.joint === "shoulder" ? "joint.shoulder" : "joint.elbow") : "";
  const vars = { when, value, limit, excess, joint };
  switch (v.kind) {
    case "rom_limit":
    case "machine_limit": {
      if (!hasNumbers || !v.joint) break;
      const upper = (v.value as number) > (v.limit as number);
      const key = `feas.${v.kind}.${v.joint}.${upper ? "upper" : "lower"}` as MessageKey;
      return t(key, vars);
    }
    case "unreachable":
      if (!hasNumbers) break;
      return t((v.value as number) > (v.limit as number) ? "feas.unreachable.far" : "feas.unreachable.near", vars);
    case "speed":
      if (!hasNumbers) break;
      return t(v.joint ? "feas.speed.joint" : "feas.speed.hand", vars);
    case "acceleration":
      if (!hasNumbers) break;
      return t(v.joint ? "feas.acceleration.joint" : "feas.acceleration.hand", vars);
    case "branch_flip":
      return t("feas.branch_flip", vars);
    case "singularity":
      return t("feas.singularity", vars);
    case "torque":
      return hasNumbers ? t("feas.torque", vars) : v.message;
    default:
      break;
  }
  return v.message;
}

export interface ViolationGroup {
  /** Indices into preview.violations, in time order. */
  members: number[];
  /** The member with the largest excess (its numbers are the ones worded). */
  worst: number;
  kind: string;
  joint: string | null;
}

/** Repetitions repeat a violation: one group per (kind, joint, side of the limit), so the
 * therapist reads each problem once, with every time it happens. */
export function groupViolations(violations: readonly Violation[]): ViolationGroup[] {
  const groups = new Map<string, ViolationGroup>();
  const excess = (v: Violation) => (v.value !== null && v.limit !== null ? Math.abs(v.value - v.limit) : 0);
  violations.forEach((v, k) => {
    const side = v.value !== null && v.limit !== null ? (v.value > v.limit ? "upper" : "lower") : "";
    const key = `${v.kind}|${v.joint ?? ""}|${side}`;
    const g = groups.get(key);
    if (!g) groups.set(key, { members: [k], worst: k, kind: v.kind, joint: v.joint });
    else {
      g.members.push(k);
      if (excess(v) > excess(violations[g.worst] as Violation)) g.worst = k;
    }
  });
  return [...groups.values()].sort((a, b) => (a.members[0] ?? 0) - (b.members[0] ?? 0));
}

/** "4.7–10.2 s, 22.9–28.4 s and 2 more" for a group's time spans. */
export function groupTimes(locale: Locale, violations: readonly Violation[], g: ViolationGroup, and: (n: number) => string, max = 3): string {
  const spans = g.members.map((k) => {
    const v = violations[k] as Violation;
    return `${formatNumber(locale, v.time, 1)}–${formatNumber(locale, Math.max(v.end_time, v.time), 1)} s`;
  });
  const shown = spans.slice(0, max).join(", ");
  return spans.length > max ? `${shown} ${and(spans.length - max)}` : shown;
}

/** One of the preview's notes in the therapist's language. The server passes on the planner's
 * English notes as text; the ones it is known to write are worded from their numbers, any
 * other note is shown as it came. */
export function noteText(t: T, locale: Locale, note: string): string {
  const num = (s: string, d: number) => formatNumber(locale, Number(s), d);
  let m = /^checked the first (\d+) of (\d+) repetitions/.exec(note);
  if (m) return t("feas.note.reps_checked", { n: num(m[1] as string, 0), total: num(m[2] as string, 0) });
  m = /^duration lengthened from ([\d.]+) s to ([\d.]+) s/.exec(note);
  if (m) return t("feas.note.lengthened", { from: num(m[1] as string, 2), to: num(m[2] as string, 2) });
  m = /^The path turns tightly \(radius ([\d.]+) (mm|mrad)\)/.exec(note);
  if (m) return t("feas.note.tight_turn", { radius: `${num(m[1] as string, 1)} ${m[2] as string}` });
  return note;
}
