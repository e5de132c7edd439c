// The designer's 2D sagittal-plane canvas (SVG, mm, x forward, y up; the shoulder at the
// origin): the robot's workspace, the part inside the patient's ROM, the drawn shape with
// draggable handles (also by keyboard: arrows move 5 mm, Shift+arrows 20 mm), the planned path
// with its violating runs in red (dashed, numbered markers: never colour alone).
import { useEffect, useMemo, useRef, useState, type KeyboardEvent, type PointerEvent } from "react";
import type { PreviewResult, Violation, Workspace } from "../api/types";
import { useI18n } from "../i18n/context";
import { groupViolations, pathRuns, violationsPerSample, worstSample, type Run } from "../lib/feasibility";
import { angleDeg, dist, outline, type Mm, type Shape } from "../lib/shapes";
import { formatNumber } from "../lib/units";

interface Props {
  workspace: Workspace | null;
  shape: Shape;
  onShape: (s: Shape) => void;
  preview: PreviewResult | null;
  /** Index of the violation the list points at (highlighted marker). */
  selected: number | null;
}

type Handle = { id: string; p: Mm; label: string };

function handlesOf(s: Shape, t: (k: "designer.handle_start" | "designer.handle_end" | "designer.handle_centre" | "designer.handle_radius" | "designer.handle_point", v?: Record<string, string | number>) => string): Handle[] {
  switch (s.kind) {
    case "line":
      return [
        { id: "start", p: s.start, label: t("designer.handle_start") },
        { id: "end", p: s.end, label: t("designer.handle_end") },
      ];
    case "circle":
    case "arc": {
      const a = (s.startDeg * Math.PI) / 180;
      return [
        { id: "centre", p: s.centre, label: t("designer.handle_centre") },
        { id: "radius", p: [s.centre[0] + s.radius * Math.cos(a), s.centre[1] + s.radius * Math.sin(a)], label: t("designer.handle_radius") },
      ];
    }
    case "polyline":
    case "spline":
      return s.points.map((p, i) => ({ id: `p${i}`, p, label: t("designer.handle_point", { n: i + 1 }) }));
    case "adl":
      return [];
  }
}

/** The shape with handle `id` moved to `p`. */
export function moveHandle(s: Shape, id: string, p: Mm): Shape {
  switch (s.kind) {
    case "line":
      return id === "start" ? { ...s, start: p } : { ...s, end: p };
    case "circle":
    case "arc":
      if (id === "centre") return { ...s, centre: p };
      return { ...s, radius: Math.max(5, dist(s.centre, p)), startDeg: angleDeg(s.centre, p) };
    case "polyline":
    case "spline": {
      const i = Number(id.slice(1));
      return { ...s, points: s.points.map((q, k) => (k === i ? p : q)) };
    }
    case "adl":
      return s;
  }
}

const pts = (ps: ReadonlyArray<readonly [number, number]>) => ps.map(([x, y]) => `${x.toFixed(1)},${(-y).toFixed(1)}`).join(" ");

export function DesignerCanvas({ workspace, shape, onShape, preview, selected }: Props) {
  const { t, locale } = useI18n();
  const svg = useRef<SVGSVGElement>(null);
  const [drag, setDrag] = useState<{ kind: "handle"; id: string } | { kind: "new"; from: Mm } | null>(null);
  const [px, setPx] = useState<{ w: number; h: number }>({ w: 760, h: 640 });
  useEffect(() => {
    const el = svg.current;
    if (!el || typeof ResizeObserver === "undefined") return;
    const ro = new ResizeObserver(() => setPx({ w: el.clientWidth || 760, h: el.clientHeight || 640 }));
    ro.observe(el);
    return () => ro.disconnect();
  }, []);

  const machine = workspace?.machine.boundary_mm ?? [];
  const region = workspace?.patient?.boundary_mm ?? null;
  const local = useMemo(() => outline(shape), [shape]);
  const perSample = useMemo(() => (preview ? violationsPerSample(preview) : []), [preview]);
  const runs: Run[] = useMemo(() => (preview ? pathRuns(preview.path_mm, perSample) : []), [preview, perSample]);

  // view: the patient's region (or the machine's) plus the shape and the shoulder, padded
  const view = useMemo(() => {
    const all: Array<readonly [number, number]> = [[0, 0], ...(region ?? machine), ...local];
    for (const p of preview?.path_mm ?? []) if (p[0] !== null && p[1] !== null) all.push([p[0], p[1]]);
    if (all.length < 2) return { x: -400, y: -800, w: 1200, h: 1600 };
    const xs = all.map((p) => p[0]);
    const ys = all.map((p) => p[1]);
    const pad = 60;
    const x0 = Math.min(...xs) - pad;
    const x1 = Math.max(...xs) + pad;
    const y0 = Math.min(...ys) - pad;
    const y1 = Math.max(...ys) + pad;
    return { x: x0, y: -y1, w: x1 - x0, h: y1 - y0 };
  }, [machine, region, local, preview]);

  const toMm = (e: { clientX: number; clientY: number }): Mm | null => {
    const el = svg.current;
    const m = el?.getScreenCTM?.();
    if (!el || !m) return null;
    const pt = el.createSVGPoint();
    pt.x = e.clientX;
    pt.y = e.clientY;
    const q = pt.matrixTransform(m.inverse());
    return [Math.round(q.x), Math.round(-q.y)];
  };

  const onBackgroundDown = (e: PointerEvent<SVGSVGElement>) => {
    const p = toMm(e);
    if (!p || shape.kind === "adl") return;
    if (shape.kind === "polyline" || shape.kind === "spline") {
      onShape({ ...shape, points: [...shape.points, p] });
      return;
    }
    (e.currentTarget as Element).setPointerCapture?.(e.pointerId);
    setDrag({ kind: "new", from: p });
    if (shape.kind === "line") onShape({ ...shape, start: p, end: [p[0] + 1, p[1]] });
    else onShape({ ...shape, centre: p, radius: Math.max(shape.radius, 5) });
  };
  const onMove = (e: PointerEvent<SVGSVGElement>) => {
    if (!drag) return;
    const p = toMm(e);
    if (!p) return;
    if (drag.kind === "handle") onShape(moveHandle(shape, drag.id, p));
    else if (shape.kind === "line") onShape({ ...shape, start: drag.from, end: p });
    else if (shape.kind === "circle" || shape.kind === "arc") {
      const r = dist(drag.from, p);
      if (r >= 5) onShape({ ...shape, centre: drag.from, radius: Math.round(r), startDeg: Math.round(angleDeg(drag.from, p)) });
    }
  };
  const onUp = () => setDrag(null);

  const onHandleKey = (e: KeyboardEvent<SVGCircleElement>, h: Handle) => {
    const step = e.shiftKey ? 20 : 5;
    const d: Record<string, Mm> = { ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] };
    const m = d[e.key];
    if (!m) return;
    e.preventDefault();
    onShape(moveHandle(shape, h.id, [h.p[0] + m[0], h.p[1] + m[1]]));
  };

  const handles = handlesOf(shape, t);
  // mm per screen pixel (the viewBox is fitted inside the element): strokes, markers and labels
  // keep their size on screen whatever the zoom
  const scale = Math.max(view.w / Math.max(px.w, 1), view.h / Math.max(px.h, 1));
  const grid: number[] = [];
  for (let g = Math.ceil(view.x / 100) * 100; g <= view.x + view.w; g += 100) grid.push(g);
  const gridY: number[] = [];
  for (let g = Math.ceil(-(view.y + view.h) / 100) * 100; g <= -view.y; g += 100) gridY.push(g);

  const markers = groupViolations(preview?.violations ?? [])
    .map((g, k) => ({ k, i: worstSample(preview as PreviewResult, preview?.violations[g.worst] as Violation) }))
    .filter((m): m is { k: number; i: number } => m.i !== null)
    .map(({ k, i }) => ({ k, p: preview?.path_mm[i] }))
    .filter((m) => m.p && m.p[0] !== null && m.p[1] !== null) as Array<{ k: number; p: [number, number] }>;

  return (
    <svg
      ref={svg}
      className="designer-canvas"
      viewBox={`${view.x} ${view.y} ${view.w} ${view.h}`}
      role="application"
      aria-label={t("designer.canvas_label")}
      aria-describedby="canvas-help"
      onPointerDown={onBackgroundDown}
      onPointerMove={onMove}
      onPointerUp={onUp}
      onPointerCancel={onUp}
      data-testid="designer-canvas"
    >
      <defs>
        <pattern id="rom-hatch" width={12 * scale} height={12 * scale} patternUnits="userSpaceOnUse" patternTransform="rotate(45)">
          <rect width={12 * scale} height={12 * scale} fill="#dcefdc" />
          <line x1="0" y1="0" x2="0" y2={12 * scale} stroke="#9cc89c" strokeWidth={3 * scale} />
        </pattern>
      </defs>
      <rect x={view.x} y={view.y} width={view.w} height={view.h} fill="#ffffff" />
      <polygon points={pts(machine)} fill="#e8e8e8" stroke="#6b6b6b" strokeWidth={1.5 * scale} data-testid="machine-region">
        <title>{t("designer.legend_machine")}</title>
      </polygon>
      {region && (
        <polygon points={pts(region)} fill="url(#rom-hatch)" stroke="#1e6b1e" strokeWidth={2 * scale} data-testid="rom-region">
          <title>{t("designer.legend_rom")}</title>
        </polygon>
      )}
      {grid.map((g) => (
        <g key={`x${g}`}>
          <line x1={g} x2={g} y1={view.y} y2={view.y + view.h} stroke="#000" strokeOpacity={0.08} strokeWidth={scale} />
          <text x={g + 3 * scale} y={view.y + view.h - 6 * scale} fontSize={11 * scale} fill="#444">{formatNumber(locale, g + 0)}</text>
        </g>
      ))}
      {gridY.map((g) => (
        <g key={`y${g}`}>
          <line y1={-g} y2={-g} x1={view.x} x2={view.x + view.w} stroke="#000" strokeOpacity={0.08} strokeWidth={scale} />
          <text x={view.x + 4 * scale} y={-g - 3 * scale} fontSize={11 * scale} fill="#444">{formatNumber(locale, g + 0)}</text>
        </g>
      ))}
      <g role="img" aria-label={t("designer.shoulder")}>
        <circle cx={0} cy={0} r={8 * scale} fill="#1a1a1a" />
        <text x={12 * scale} y={-10 * scale} fontSize={13 * scale} fill="#1a1a1a">{t("designer.shoulder")}</text>
      </g>
      {/* the drawn shape, before the preview has planned it */}
      {local.length > 1 && (
        <polyline points={pts(local)} fill="none" stroke="#0b5cad" strokeOpacity={preview ? 0.35 : 0.9} strokeWidth={2 * scale} strokeDasharray={`${6 * scale} ${4 * scale}`} />
      )}
      {runs.map((r, i) => (
        <polyline
          key={i}
          points={pts(r.points)}
          fill="none"
          stroke={r.bad ? "#c8102e" : "#0b5cad"}
          strokeWidth={(r.bad ? 6 : 3) * scale}
          strokeDasharray={r.bad ? `${10 * scale} ${5 * scale}` : undefined}
          strokeLinecap="round"
          data-testid={r.bad ? "path-bad" : "path-ok"}
        >
          {r.bad && <title>{t("designer.violating_part")}</title>}
        </polyline>
      ))}
      {markers.map(({ k, p }) => (
        <g key={`m${k}`} transform={`translate(${p[0]},${-p[1]})`} data-testid="violation-marker">
          <circle r={(selected === k ? 16 : 12) * scale} fill="#c8102e" stroke="#fff" strokeWidth={2 * scale} />
          <text textAnchor="middle" dy={4.5 * scale} fontSize={13 * scale} fontWeight="bold" fill="#fff">{k + 1}</text>
        </g>
      ))}
      {handles.map((h) => (
        <circle
          key={h.id}
          cx={h.p[0]}
          cy={-h.p[1]}
          r={9 * scale}
          className="handle"
          fill="#ffffff"
          stroke="#0b5cad"
          strokeWidth={3 * scale}
          tabIndex={0}
          role="button"
          aria-label={`${h.label}: x ${formatNumber(locale, h.p[0])} mm, y ${formatNumber(locale, h.p[1])} mm`}
          onPointerDown={(e) => {
            e.stopPropagation();
            (svg.current as Element | null)?.setPointerCapture?.(e.pointerId);
            setDrag({ kind: "handle", id: h.id });
          }}
          onKeyDown={(e) => onHandleKey(e, h)}
        />
      ))}
    </svg>
  );
}
