// uPlot charts: static (trends, session plots) and live (redrawn from a buffer a few times per
// second). Series differ by colour AND dash so they read without colour vision.
import { useEffect, useRef } from "react";
import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";

export interface SeriesDef {
  label: string;
  color: string;
  dash?: number[];
  width?: number;
  /** Points only (e.g. sparse assessments). */
  points?: boolean;
}

export interface ChartProps {
  /** Accessible name of the chart (what it shows). */
  title: string;
  series: SeriesDef[];
  data: uPlot.AlignedData;
  height?: number;
  xLabel?: string;
  yLabel?: string;
  /** x values are epoch seconds (date axis) instead of plain numbers. */
  time?: boolean;
  yRange?: [number, number];
  /** Formats a number for axis ticks and the legend (locale). */
  fmt?: (v: number) => string;
  /** Formats x (with `time`: epoch seconds) for the axis and the legend. */
  fmtX?: (v: number) => string;
}

function options(p: ChartProps, width: number): uPlot.Options {
  const fmt = p.fmt ?? ((v: number) => String(v));
  const opts: uPlot.Options = {
    width,
    height: p.height ?? 220,
    scales: { x: { time: p.time ?? false }, ...(p.yRange ? { y: { range: p.yRange } } : {}) },
    legend: { show: true },
    cursor: { drag: { x: false, y: false } },
    axes: [
      { label: p.xLabel ?? "", stroke: "#1a1a1a", grid: { stroke: "#d0d0d0" }, values: (_u, vals) => vals.map((v) => (p.fmtX ? p.fmtX(v) : fmt(v))) },
      { label: p.yLabel ?? "", stroke: "#1a1a1a", grid: { stroke: "#d0d0d0" }, values: (_u, vals) => vals.map((v) => fmt(v)), size: 60 },
    ],
    series: [
      { label: p.xLabel || " ", value: (_u: uPlot, v: number | null) => (v === null || v === undefined ? "–" : p.fmtX ? p.fmtX(v) : fmt(v)) },
      ...p.series.map((s) => ({
        label: s.label,
        stroke: s.color,
        width: s.width ?? 2,
        ...(s.dash ? { dash: s.dash } : {}),
        ...(s.points ? { points: { show: true, size: 8, fill: s.color } } : { points: { show: false } }),
        spanGaps: !!s.points,
        value: (_u: uPlot, v: number | null) => (v === null || v === undefined ? "–" : fmt(v)),
      })),
    ],
  };
  return opts;
}

/** A chart of fixed data (recreated when the series change, updated when the data change). */
export function Chart(props: ChartProps) {
  const box = useRef<HTMLDivElement>(null);
  const plot = useRef<uPlot | null>(null);
  const seriesKey = props.series.map((s) => s.label).join("|") + (props.fmt ? "f" : "");
  useEffect(() => {
    const el = box.current;
    if (!el) return;
    const width = Math.max(300, el.clientWidth || 600);
    const u = new uPlot(options(props, width), props.data, el);
    plot.current = u;
    const ro = typeof ResizeObserver !== "undefined" ? new ResizeObserver(() => u.setSize({ width: Math.max(300, el.clientWidth), height: props.height ?? 220 })) : null;
    ro?.observe(el);
    return () => {
      ro?.disconnect();
      u.destroy();
      plot.current = null;
    };
    // eslint-disable-next-line react-hooks/exhaustive-deps
  }, [seriesKey, props.height, props.time]);
  useEffect(() => {
    plot.current?.setData(props.data);
  }, [props.data]);
  return <div className="chart" ref={box} role="img" aria-label={props.title} />;
}

/** A chart redrawn from `read()` every `intervalMs` while mounted (live telemetry). */
export function LiveChart(props: Omit<ChartProps, "data"> & { read: () => uPlot.AlignedData; version: () => number; intervalMs?: number }) {
  const box = useRef<HTMLDivElement>(null);
  const { read, version } = props;
  const readRef = useRef(read);
  readRef.current = read;
  const verRef = useRef(version);
  verRef.current = version;
  const seriesKey = props.series.map((s) => s.label).join("|");
  useEffect(() => {
    const el = box.current;
    if (!el) return;
    const width = Math.max(300, el.clientWidth || 600);
    const u = new uPlot(options({ ...props, data: readRef.current() }, width), readRef.current(), el);
    let last = -1;
    const timer = setInterval(() => {
      const v = verRef.current();
      if (v === last) return;
      last = v;
      u.setData(readRef.current());
    }, props.intervalMs ?? 100);
    const ro = typeof ResizeObserver !== "undefined" ? new ResizeObserver(() => u.setSize({ width: Math.max(300, el.clientWidth), height: props.height ?? 220 })) : null;
    ro?.observe(el);
    return () => {
      clearInterval(timer);
      ro?.disconnect();
      u.destroy();
    };
    // eslint-disable-next-line react-hooks/exhaustive-deps
  }, [seriesKey, props.height]);
  return <div className="chart" ref={box} role="img" aria-label={props.title} />;
}
