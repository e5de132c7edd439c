import { describe, expect, it } from "vitest";
import {
  degToRad, formatAngle, formatDate, formatDeg, formatDuration, formatLength, formatNumber, formatPlain,
  formatSpeed, mmToM, mToMm, parseLocaleNumber, radToDeg, unitLabel,
} from "./units";
import { detectLocale, translate } from "../i18n";

describe("units at the edge", () => {
  it("round-trips degrees and radians, metres and millimetres", () => {
    expect(radToDeg(degToRad(37.5))).toBeCloseTo(37.5, 12);
    expect(degToRad(180)).toBeCloseTo(Math.PI, 12);
    expect(mToMm(0.15)).toBeCloseTo(150, 12);
    expect(mmToM(mToMm(0.3217))).toBeCloseTo(0.3217, 12);
  });
  it("formats with the locale's decimal separator and unit labels", () => {
    expect(formatAngle("en", degToRad(12.5))).toBe("12.5 deg");
    expect(formatAngle("it", degToRad(12.5))).toBe("12,5 °");
    expect(formatDeg("en", -90)).toBe("-90 deg");
    expect(formatLength("en", 0.15)).toBe("150 mm");
    expect(formatSpeed("it", 0.0625, 1)).toBe("62,5 mm/s");
    expect(formatNumber("en", 1234.5, 1)).toBe("1,234.5");
    expect(formatNumber("it", 1234.5, 1)).toBe("1234,5");
    expect(unitLabel("it", "deg/s")).toBe("°/s");
  });
  it("gives input boxes numbers without grouping that parse back", () => {
    expect(formatPlain("en", 1200.5, 1)).toBe("1200.5");
    expect(formatPlain("it", 1200.5, 1)).toBe("1200,5");
    expect(parseLocaleNumber(formatPlain("it", -345.25, 2))).toBe(-345.25);
  });
  it("parses numbers typed with either separator and refuses anything else", () => {
    expect(parseLocaleNumber("12,5")).toBe(12.5);
    expect(parseLocaleNumber("12.5")).toBe(12.5);
    expect(parseLocaleNumber(" -90 ")).toBe(-90);
    expect(parseLocaleNumber("1.234,5")).toBe(1234.5);
    expect(parseLocaleNumber("1,234.5")).toBe(1234.5);
    expect(parseLocaleNumber("")).toBeNaN();
    expect(parseLocaleNumber("12 mm")).toBeNaN();
    expect(parseLocaleNumber("1e3")).toBe(1000);
    expect(parseLocaleNumber("abc")).toBeNaN();
  });
  it("formats durations and dates per locale", () => {
    expect(formatDuration(31)).toBe("0:31");
    expect(formatDuration(3725)).toBe("1:02:05");
    expect(formatDate("it", "2026-12-13T10:00:00Z")).toContain("dic");
    expect(formatDate("en", "2026-12-13T10:00:00Z")).toContain("Dec");
  });
});

describe("i18n", () => {
  it("translates, fills placeholders and detects the locale", () => {
    expect(translate("it", "login.submit")).toBe("Accedi");
    expect(translate("en", "login.submit")).toBe("Sign in");
    expect(translate("en", "patients.count", { n: 3 })).toBe("3 patients");
    expect(translate("it", "common.page", { from: 1, to: 25, total: 40 })).toBe("1–25 di 40");
    expect(detectLocale(["it-IT", "en"])).toBe("it");
    expect(detectLocale(["de-DE"])).toBe("en");
  });
});
