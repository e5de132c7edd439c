// The console's edge: the API speaks SI (rad, m, s) for specs and telemetry, and deg / mm at the
// fields whose names say so (`_deg`, `_mm`). Therapists read deg, mm, s.
// All conversions and unit formatting on the frontend happen here and nowhere else.
import { INTL_TAG, type Locale } from "../i18n";

const DEG_PER_RAD = 180 / Math.PI;

export const radToDeg = (rad: number): number => rad * DEG_PER_RAD;
export const degToRad = (deg: number): number => deg / DEG_PER_RAD;
export const mToMm = (m: number): number => m * 1000;
export const mmToM = (mm: number): number => mm / 1000;
/** m/s -> mm/s and back. */
export const mpsToMmps = (v: number): number => v * 1000;
export const mmpsToMps = (v: number): number => v / 1000;

/** Unit labels as shown (Italian uses the degree sign). */
export function unitLabel(locale: Locale, unit: "deg" | "mm" | "s" | "mm/s" | "deg/s" | "kg"): string {
  if (unit === "deg") return locale === "it" ? "°" : "deg";
  if (unit === "deg/s") return locale === "it" ? "°/s" : "deg/s";
  return unit;
}

const nf = new Map<string, Intl.NumberFormat>();
/** A number in the locale's notation with exactly `digits` decimals. */
export function formatNumber(locale: Locale, value: number, digits = 0): string {
  const key = `${locale}:${digits}`;
  let f = nf.get(key);
  if (!f) {
    f = new Intl.NumberFormat(INTL_TAG[locale], {
      minimumFractionDigits: digits,
      maximumFractionDigits: digits,
    });
    nf.set(key, f);
  }
  return f.format(value);
}

/** A number for an input box: the locale's decimal separator, no grouping ("1200,5"). */
export function formatPlain(locale: Locale, value: number, digits = 0): string {
  return new Intl.NumberFormat(INTL_TAG[locale], {
    minimumFractionDigits: 0,
    maximumFractionDigits: digits,
    useGrouping: false,
  }).format(value);
}

/** "12.5 deg" / "12,5 °" from radians. */
export function formatAngle(locale: Locale, rad: number, digits = 1): string {
  return `${formatNumber(locale, radToDeg(rad), digits)} ${unitLabel(locale, "deg")}`;
}

/** "12.5 deg" from a value already in degrees (API fields named `_deg`). */
export function formatDeg(locale: Locale, deg: number, digits = 0): string {
  return `${formatNumber(locale, deg, digits)} ${unitLabel(locale, "deg")}`;
}

/** "150 mm" from metres. */
export function formatLength(locale: Locale, m: number, digits = 0): string {
  return `${formatNumber(locale, mToMm(m), digits)} mm`;
}

/** "150 mm" from a value already in mm (API fields named `_mm`). */
export function formatMm(locale: Locale, mm: number, digits = 0): string {
  return `${formatNumber(locale, mm, digits)} mm`;
}

/** "60 mm/s" from m/s. */
export function formatSpeed(locale: Locale, mps: number, digits = 0): string {
  return `${formatNumber(locale, mpsToMmps(mps), digits)} mm/s`;
}

/** "2.5 s". */
export function formatSeconds(locale: Locale, s: number, digits = 1): string {
  return `${formatNumber(locale, s, digits)} s`;
}

/** "68.5 kg". */
export function formatKg(locale: Locale, kg: number, digits = 1): string {
  return `${formatNumber(locale, kg, digits)} kg`;
}

/** "12:05" for durations: minutes and seconds (hours when long). */
export function formatDuration(s: number): string {
  const total = Math.max(0, Math.round(s));
  const h = Math.floor(total / 3600);
  const m = Math.floor((total % 3600) / 60);
  const sec = total % 60;
  const mm = String(m).padStart(h > 0 ? 2 : 1, "0");
  const ss = String(sec).padStart(2, "0");
  return h > 0 ? `${h}:${mm}:${ss}` : `${mm}:${ss}`;
}

/** A date in the therapist's locale. */
export function formatDate(locale: Locale, iso: string): string {
  return new Intl.DateTimeFormat(INTL_TAG[locale], {
    year: "numeric",
    month: "short",
    day: "numeric",
  }).format(new Date(iso));
}

/** Date and time (local time zone) in the therapist's locale. */
export function formatDateTime(locale: Locale, iso: string): string {
  return new Intl.DateTimeFormat(INTL_TAG[locale], {
    year: "numeric",
    month: "short",
    day: "numeric",
    hour: "2-digit",
    minute: "2-digit",
  }).format(new Date(iso));
}

/** Time of day (local) in the therapist's locale. */
export function formatTime(locale: Locale, iso: string): string {
  return new Intl.DateTimeFormat(INTL_TAG[locale], {
    hour: "2-digit",
    minute: "2-digit",
    second: "2-digit",
  }).format(new Date(iso));
}

/** Hours and minutes (local) in the therapist's locale. */
export function formatClock(locale: Locale, iso: string): string {
  return new Intl.DateTimeFormat(INTL_TAG[locale], { hour: "2-digit", minute: "2-digit" }).format(new Date(iso));
}

/** Parse a number typed in either notation ("12,5" or "12.5"); NaN when it is not one. */
export function parseLocaleNumber(text: string): number {
  const s = text.trim().replace(/\s/g, "");
  if (s === "") return Number.NaN;
  // "1.234,5" (it) or "1,234.5" (en): the last separator is the decimal one
  const lastComma = s.lastIndexOf(",");
  const lastDot = s.lastIndexOf(".");
  let normal = s;
  if (lastComma > lastDot) normal = s.replace(/\./g, "").replace(",", ".");
  else if (lastDot > lastComma && lastComma >= 0) normal = s.replace(/,/g, "");
  if (!/^[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$/i.test(normal)) return Number.NaN;
  return Number(normal);
}
