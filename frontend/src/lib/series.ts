// Telemetry windows come per channel (each down-sampled on its own time grid): put them on one
// time axis for a chart by linear interpolation (never extrapolated; gaps stay gaps).
export interface SeriesLike {
  t: ReadonlyArray<number | null>;
  v: ReadonlyArray<number | null>;
}

/** Value of `s` at time `x` by linear interpolation, null outside its span or across a null. */
export function interpAt(s: SeriesLike, x: number, hint = { i: 0 }): number | null {
  const t = s.t;
  const n = t.length;
  if (n === 0) return null;
  let i = Math.min(hint.i, n - 1);
  while (i > 0 && ((t[i] as number | null) ?? Infinity) > x) i--;
  while (i + 1 < n && ((t[i + 1] as number | null) ?? -Infinity) <= x) i++;
  hint.i = i;
  const t0 = t[i];
  const v0 = s.v[i];
  if (t0 === null || t0 === undefined || v0 === null || v0 === undefined) return null;
  if (t0 === x) return v0;
  if (t0 > x || i + 1 >= n) return null;
  const t1 = t[i + 1];
  const v1 = s.v[i + 1];
  if (t1 === null || t1 === undefined || v1 === null || v1 === undefined || t1 === t0) return null;
  return v0 + ((v1 - v0) * (x - t0)) / (t1 - t0);
}

/** [x, ...values] on the sorted union of every series' times (at most `max` points). */
export function alignSeries(series: readonly SeriesLike[], max = 4000): [number[], ...(number | null)[][]] {
  const all = new Set<number>();
  for (const s of series) for (const x of s.t) if (x !== null && Number.isFinite(x)) all.add(x);
  let xs = [...all].sort((a, b) => a - b);
  if (xs.length > max) {
    const step = xs.length / max;
    xs = Array.from({ length: max }, (_, k) => xs[Math.floor(k * step)] as number);
  }
  const cols = series.map((s) => {
    const hint = { i: 0 };
    return xs.map((x) => interpAt(s, x, hint));
  });
  return [xs, ...cols];
}
