import { describe, expect, it } from "vitest";
import { en } from "./en";
import { it as itMessages } from "./it";

const placeholders = (s: string) => [...s.matchAll(/\{(\w+)\}/g)].map((m) => m[1]).sort();

describe("message files", () => {
  it("have the same keys, none empty", () => {
    expect(Object.keys(itMessages).sort()).toEqual(Object.keys(en).sort());
    for (const [k, v] of Object.entries(itMessages)) expect(v.trim(), k).not.toBe("");
    for (const [k, v] of Object.entries(en)) expect(v.trim(), k).not.toBe("");
  });
  it("use the same placeholders in both languages", () => {
    for (const k of Object.keys(en) as (keyof typeof en)[]) {
      expect(placeholders(itMessages[k]), k).toEqual(placeholders(en[k]));
    }
  });
  it("are translated (Italian differs from English except for names and units)", () => {
    const same = (Object.keys(en) as (keyof typeof en)[]).filter((k) => en[k] === itMessages[k]);
    // a few strings are the same in both languages (STOP, PDF, PID, ...)
    expect(same.length).toBeLessThan(25);
  });
});
