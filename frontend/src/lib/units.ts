// The console's edge: the API speaks SI (rad, m, s); therapists read deg, mm, s.
// All conversions on the frontend happen here and nowhere else.
import type { Locale } from "../i18n";

const DEG_PER_RAD = 180 / Math.PI;

export const radToDeg = (rad: number): number => rad * DEG_PER_RAD;
export const degToRad = (deg: number): number => deg / DEG_PER_RAD;
export const mToMm = (m: number): number => m * 1000;
export const mmToM = (mm: number): number => mm / 1000;

function fmt(locale: Locale, value: number, digits: number): string {
  return new Intl.NumberFormat(locale === "it" ? "it-IT" : "en-GB", {
    minimumFractionDigits: digits,
    maximumFractionDigits: digits,
  }).format(value);
}

/** "12.5 deg" / "12,5 °" from radians. */
export function formatAngle(locale: Locale, rad: number, digits = 1): string {
  return `${fmt(locale, radToDeg(rad), digits)} ${locale === "it" ? "°" : "deg"}`;
}

/** "150 mm" from metres. */
export function formatLength(locale: Locale, m: number, digits = 0): string {
  return `${fmt(locale, mToMm(m), digits)} mm`;
}

/** "2.5 s". */
export function formatSeconds(locale: Locale, s: number, digits = 1): string {
  return `${fmt(locale, s, digits)} s`;
}

/** A date in the therapist's locale. */
export function formatDate(locale: Locale, iso: string): string {
  return new Intl.DateTimeFormat(locale === "it" ? "it-IT" : "en-GB", {
    year: "numeric",
    month: "short",
    day: "numeric",
  }).format(new Date(iso));
}
