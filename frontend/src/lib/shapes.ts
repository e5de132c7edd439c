// The designer's shapes in the therapist's units (mm, deg), their conversion to the server's
// ExerciseSpec path (SI: m, rad) and back, and a local outline for instant drawing.
import type { ExerciseSpec } from "../api/types";
import { degToRad, mmToM, mToMm, radToDeg } from "./units";

export type Mm = readonly [number, number];

export type Shape =
  | { kind: "line"; start: Mm; end: Mm }
  | { kind: "circle"; centre: Mm; radius: number; startDeg: number; direction: "ccw" | "cw"; turns: number }
  | { kind: "arc"; centre: Mm; radius: number; startDeg: number; endDeg: number }
  | { kind: "polyline"; points: Mm[]; closed: boolean; cornerRadius: number }
  | { kind: "spline"; points: Mm[]; closed: boolean }
  | { kind: "adl"; preset: AdlPreset; romFraction: number };

export type ShapeKind = Shape["kind"];
export const SHAPE_KINDS: readonly ShapeKind[] = ["line", "circle", "arc", "polyline", "spline", "adl"];
export const ADL_PRESETS = [
  "hand_to_mouth",
  "forward_reach",
  "reach_up",
  "shoulder_flexion_sweep",
  "elbow_flexion_sweep",
] as const;
export type AdlPreset = (typeof ADL_PRESETS)[number];

type PathSpec = ExerciseSpec["path"];
const pt = (p: Mm): [number, number] => [mmToM(p[0]), mmToM(p[1])];
const mm = (p: readonly number[]): Mm => [mToMm(p[0] ?? 0), mToMm(p[1] ?? 0)];

/** A sensible default of each kind around `c` (mm) with size `r` (mm). */
export function defaultShape(kind: ShapeKind, c: Mm, r = 100): Shape {
  const [x, y] = c;
  switch (kind) {
    case "line":
      return { kind, start: [x - r, y - r / 2], end: [x + r, y + r / 2] };
    case "circle":
      return { kind, centre: c, radius: r, startDeg: 0, direction: "ccw", turns: 1 };
    case "arc":
      return { kind, centre: c, radius: r, startDeg: -60, endDeg: 60 };
    case "polyline":
      return { kind, points: [[x - r, y - r / 2], [x, y + r / 2], [x + r, y - r / 2]], closed: false, cornerRadius: 0 };
    case "spline":
      return { kind, points: [[x - r, y], [x, y + r / 2], [x + r, y]], closed: false };
    case "adl":
      return { kind, preset: "hand_to_mouth", romFraction: 0.8 };
  }
}

/** The server's path spec (SI) of a shape. */
export function shapeToPath(s: Shape): PathSpec {
  switch (s.kind) {
    case "line":
      return { kind: "line", start: pt(s.start), end: pt(s.end) };
    case "circle":
      return {
        kind: "circle",
        centre: pt(s.centre),
        radius: mmToM(s.radius),
        start_angle: degToRad(s.startDeg),
        direction: s.direction,
        turns: s.turns,
      };
    case "arc":
      return {
        kind: "arc",
        centre: pt(s.centre),
        radius: mmToM(s.radius),
        start_angle: degToRad(s.startDeg),
        end_angle: degToRad(s.endDeg),
      };
    case "polyline":
      return { kind: "polyline", points: s.points.map(pt), closed: s.closed, corner_radius: mmToM(s.cornerRadius) };
    case "spline":
      return { kind: "spline", waypoints: s.points.map(pt), closed: s.closed, method: "catmull_rom" };
    case "adl":
      return { kind: "adl", preset: s.preset, rom_fraction: s.romFraction };
  }
}

/** A shape from a stored path spec, or null for joint-space kinds the canvas cannot draw. */
export function pathToShape(p: PathSpec): Shape | null {
  switch (p.kind) {
    case "line":
      return { kind: "line", start: mm(p.start), end: mm(p.end) };
    case "circle":
      return {
        kind: "circle",
        centre: mm(p.centre),
        radius: mToMm(p.radius),
        startDeg: radToDeg(p.start_angle ?? 0),
        direction: p.direction ?? "ccw",
        turns: p.turns ?? 1,
      };
    case "arc":
      return { kind: "arc", centre: mm(p.centre), radius: mToMm(p.radius), startDeg: radToDeg(p.start_angle), endDeg: radToDeg(p.end_angle) };
    case "polyline":
      return { kind: "polyline", points: p.points.map(mm), closed: p.closed ?? false, cornerRadius: mToMm(p.corner_radius ?? 0) };
    case "spline":
      return { kind: "spline", points: p.waypoints.map(mm), closed: p.closed ?? false };
    case "adl":
      return { kind: "adl", preset: p.preset, romFraction: p.rom_fraction ?? 0.8 };
    default:
      return null;
  }
}

export interface TimingForm {
  speedMmS: number;
  repetitions: number;
  restS: number;
  returnToStart: boolean;
}

export const DEFAULT_TIMING: TimingForm = { speedMmS: 60, repetitions: 5, restS: 2, returnToStart: true };

/** The whole spec (SI) from a shape and the timing form. */
export function toSpec(shape: Shape, timing: TimingForm, name = ""): ExerciseSpec {
  return {
    schema_version: 1,
    name,
    path: shapeToPath(shape),
    timing: {
      max_ee_speed: timing.speedMmS / 1000,
      repetitions: timing.repetitions,
      rest: timing.restS,
      return_to_start: timing.returnToStart,
    },
  };
}

export function timingFromSpec(spec: ExerciseSpec): TimingForm {
  const t = spec.timing;
  return {
    speedMmS: t?.max_ee_speed !== undefined ? t.max_ee_speed * 1000 : DEFAULT_TIMING.speedMmS,
    repetitions: t?.repetitions ?? 1,
    restS: t?.rest ?? 0,
    returnToStart: t?.return_to_start ?? true,
  };
}

/** Points (mm) outlining a shape for instant drawing while the preview is on its way (the
 * preview's own path replaces it); ADL presets have no local outline. */
export function outline(s: Shape, n = 96): Mm[] {
  const arc = (c: Mm, r: number, a0: number, a1: number, k: number): Mm[] =>
    Array.from({ length: k + 1 }, (_, i) => {
      const a = degToRad(a0 + ((a1 - a0) * i) / k);
      return [c[0] + r * Math.cos(a), c[1] + r * Math.sin(a)] as Mm;
    });
  switch (s.kind) {
    case "line":
      return [s.start, s.end];
    case "circle": {
      const sweep = 360 * Math.min(s.turns, 1) * (s.direction === "cw" ? -1 : 1);
      return arc(s.centre, s.radius, s.startDeg, s.startDeg + sweep, n);
    }
    case "arc":
      return arc(s.centre, s.radius, s.startDeg, s.endDeg, n);
    case "polyline":
    case "spline":
      return s.closed && s.points.length > 2 ? [...s.points, s.points[0] as Mm] : [...s.points];
    case "adl":
      return [];
  }
}

/** Angle (deg) of point p seen from centre c. */
export function angleDeg(c: Mm, p: Mm): number {
  return radToDeg(Math.atan2(p[1] - c[1], p[0] - c[0]));
}

export function dist(a: Mm, b: Mm): number {
  return Math.hypot(a[0] - b[0], a[1] - b[1]);
}

/** Move every point of a shape by (dx, dy) mm. */
export function translateShape(s: Shape, dx: number, dy: number): Shape {
  const m = (p: Mm): Mm => [p[0] + dx, p[1] + dy];
  switch (s.kind) {
    case "line":
      return { ...s, start: m(s.start), end: m(s.end) };
    case "circle":
    case "arc":
      return { ...s, centre: m(s.centre) };
    case "polyline":
    case "spline":
      return { ...s, points: s.points.map(m) };
    case "adl":
      return s;
  }
}

/** Centroid of a closed polygon (mm), for placing a default shape inside a region. */
export function centroid(poly: ReadonlyArray<readonly [number, number]>): Mm {
  let a = 0;
  let cx = 0;
  let cy = 0;
  for (let i = 0; i + 1 < poly.length; i++) {
    const [x0, y0] = poly[i] as readonly [number, number];
    const [x1, y1] = poly[i + 1] as readonly [number, number];
    const cr = x0 * y1 - x1 * y0;
    a += cr;
    cx += (x0 + x1) * cr;
    cy += (y0 + y1) * cr;
  }
  if (Math.abs(a) < 1e-9) return poly[0] ? [poly[0][0], poly[0][1]] : [0, 0];
  return [cx / (3 * a), cy / (3 * a)];
}

/** Whether point p lies inside polygon poly (even-odd rule). */
export function insidePolygon(poly: ReadonlyArray<readonly [number, number]>, p: Mm): boolean {
  let inside = false;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const [xi, yi] = poly[i] as readonly [number, number];
    const [xj, yj] = poly[j] as readonly [number, number];
    if (yi > p[1] !== yj > p[1] && p[0] < ((xj - xi) * (p[1] - yi)) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}

interface RangeDegLike {
  shoulder_min_deg: number;
  shoulder_max_deg: number;
  elbow_min_deg: number;
  elbow_max_deg: number;
}

/** The hand position (mm) at the middle of a joint range: always inside that range's region
 * (the FK image of the range's centre), unlike a centroid of a curved region. */
export function rangeCentre(upperArmMm: number, forearmMm: number, r: RangeDegLike): Mm {
  const q1 = degToRad((r.shoulder_min_deg + r.shoulder_max_deg) / 2);
  const q2 = degToRad((r.elbow_min_deg + r.elbow_max_deg) / 2);
  return [
    Math.round(upperArmMm * Math.cos(q1) + forearmMm * Math.cos(q1 + q2)),
    Math.round(upperArmMm * Math.sin(q1) + forearmMm * Math.sin(q1 + q2)),
  ];
}
