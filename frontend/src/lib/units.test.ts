import { describe, expect, it } from "vitest";
import { degToRad, formatAngle, formatDate, formatLength, radToDeg } from "./units";
import { detectLocale, translate } from "../i18n";

describe("units at the edge", () => {
  it("round-trips degrees and radians", () => {
    expect(radToDeg(degToRad(37.5))).toBeCloseTo(37.5, 12);
    expect(degToRad(180)).toBeCloseTo(Math.PI, 12);
  });
  it("formats with the locale's decimal separator", () => {
    expect(formatAngle("en", degToRad(12.5))).toBe("12.5 deg");
    expect(formatAngle("it", degToRad(12.5))).toBe("12,5 °");
    expect(formatLength("en", 0.15)).toBe("150 mm");
  });
  it("formats dates per locale", () => {
    expect(formatDate("it", "2026-12-13T10:00:00Z")).toContain("dic");
    expect(formatDate("en", "2026-12-13T10:00:00Z")).toContain("Dec");
  });
});

describe("i18n", () => {
  it("translates and detects the locale", () => {
    expect(translate("it", "login.submit")).toBe("Accedi");
    expect(translate("en", "login.submit")).toBe("Sign in");
    expect(detectLocale(["it-IT", "en"])).toBe("it");
    expect(detectLocale(["de-DE"])).toBe("en");
  });
});
