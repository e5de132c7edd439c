import { describe, expect, it } from "vitest";
import { centroid, defaultShape, insidePolygon, outline, pathToShape, rangeCentre, SHAPE_KINDS, shapeToPath, toSpec, translateShape } from "./shapes";

describe("designer shapes", () => {
  it("send SI to the server (m, rad, m/s)", () => {
    const spec = toSpec({ kind: "circle", centre: [500, -100], radius: 150, startDeg: 90, direction: "cw", turns: 2 }, { speedMmS: 60, repetitions: 3, restS: 1.5, returnToStart: true });
    expect(spec.path).toEqual({ kind: "circle", centre: [0.5, -0.1], radius: 0.15, start_angle: Math.PI / 2, direction: "cw", turns: 2 });
    expect(spec.timing).toEqual({ max_ee_speed: 0.06, repetitions: 3, rest: 1.5, return_to_start: true });
  });
  it("round-trip every kind through the path spec", () => {
    for (const k of SHAPE_KINDS) {
      const s = defaultShape(k, [450, -250], 80);
      const back = pathToShape(shapeToPath(s));
      expect(back?.kind).toBe(k);
      expect(JSON.stringify(shapeToPath(back!))).toBe(JSON.stringify(shapeToPath(s)));
    }
    expect(pathToShape({ kind: "joint_step", start: [0, 0], target: [0.1, 0.1] } as never)).toBeNull();
  });
  it("outline a circle and an arc locally", () => {
    const pts = outline({ kind: "circle", centre: [0, 0], radius: 100, startDeg: 0, direction: "ccw", turns: 1 }, 4);
    expect(pts[0]![0]).toBeCloseTo(100);
    expect(pts[1]![1]).toBeCloseTo(100); // ccw: up first
    const arc = outline({ kind: "arc", centre: [0, 0], radius: 10, startDeg: 0, endDeg: 90 }, 2);
    expect(arc).toHaveLength(3);
    expect(arc[2]![0]).toBeCloseTo(0);
  });
  it("geometry helpers", () => {
    const square: [number, number][] = [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]];
    expect(centroid(square)).toEqual([5, 5]);
    expect(insidePolygon(square, [5, 5])).toBe(true);
    expect(insidePolygon(square, [15, 5])).toBe(false);
    const moved = translateShape({ kind: "line", start: [0, 0], end: [1, 1] }, 10, -5);
    expect(moved).toEqual({ kind: "line", start: [10, -5], end: [11, -4] });
    // straight arm forward: both links along x
    expect(rangeCentre(435, 385, { shoulder_min_deg: -10, shoulder_max_deg: 10, elbow_min_deg: 0, elbow_max_deg: 0 })).toEqual([820, 0]);
  });
});
