import { describe, expect, it } from "vitest";
import { translate, type MessageKey, type Vars } from "../i18n";
import { eventText } from "./eventText";

const en = (k: MessageKey, v?: Vars) => translate("en", k, v);
const itT = (k: MessageKey, v?: Vars) => translate("it", k, v);

describe("event texts", () => {
  it("word a state change from its data, keeping the reason the console gave", () => {
    const e = { kind: "state_change" as const, message: "planned -> running: avviata dalla console", data: { from: "planned", to: "running", action: "start" } };
    expect(eventText(itT, e)).toBe("Pianificata → In corso: avviata dalla console");
    expect(eventText(en, { ...e, message: "running -> paused: protective stop", data: { from: "running", to: "paused" } })).toBe("Running → Paused: protective stop");
    expect(eventText(itT, { ...e, message: "running -> paused: protective stop", data: { from: "running", to: "paused" } })).toMatch(/: arresto protettivo$/);
  });
  it("word robot alarms by their rule, protective stops by their rules, e-stops by the answer", () => {
    expect(eventText(itT, { kind: "alarm", message: "5 consecutive loop overruns", data: { rule: "loop_overrun", state: "running" } })).toBe(translate("it", "alarm.rules.loop_overrun"));
    const stop = eventText(itT, { kind: "stop", message: "protective stop by the controller (heartbeat); arm again to resume", data: { robot_state: "holding", alarms: ["heartbeat"] } });
    expect(stop).toContain(translate("it", "alarm.rules.heartbeat"));
    expect(stop).toMatch(/^Arresto protettivo/);
    expect(eventText(itT, { kind: "estop", message: "emergency stop", data: { delivered: true, robot_answer: "acked" } })).toBe("Arresto di emergenza, confermato dal robot.");
    expect(eventText(en, { kind: "estop", message: "emergency stop", data: { delivered: false } })).toMatch(/did NOT confirm/);
    expect(eventText(itT, { kind: "limit_hit", message: "elbow reached the patient's range-of-motion limit", data: { joint: "elbow", bound: "max" } })).toMatch(/^Gomito: .*massimo/);
    expect(eventText(itT, { kind: "alarm", message: "lost the link to the robot (timeout); session aborted", data: { reason: "timeout" } })).toMatch(/^Collegamento con il robot perso/);
  });
  it("keep the text people wrote, and what it does not recognise", () => {
    expect(eventText(itT, { kind: "estop", message: "STOP premuto nella console", data: { delivered: true } })).toBe("STOP premuto nella console");
    expect(eventText(itT, { kind: "note", message: "Ben tollerato.", data: null })).toBe("Ben tollerato.");
    expect(eventText(itT, { kind: "alarm", message: "something new", data: { other: 1 } })).toBe("something new");
    expect(eventText(itT, { kind: "alarm", message: "x", data: { rule: "brand_new_rule" } })).toBe(translate("it", "alarm.rule", { rule: "brand_new_rule" }));
  });
});
