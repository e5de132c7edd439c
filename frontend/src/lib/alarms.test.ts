import { describe, expect, it } from "vitest";
import { bannerAlarms, mergeStateAlarms, rulePriority, sortAlarms, type Alarm } from "./alarms";

const a = (id: string, priority: Alarm["priority"], at: number, active = false): Alarm => ({ id, priority, code: id, message: id, at, active });

describe("alarm priorities", () => {
  it("orders high before medium before low before info, then active, then newest", () => {
    const sorted = sortAlarms([a("low-new", "low", 50), a("info", "info", 99), a("med-old", "medium", 1), a("high-old", "high", 2),
      a("med-new", "medium", 40), a("high-new", "high", 30), a("med-active", "medium", 0, true)]);
    expect(sorted.map((x) => x.id)).toEqual(["high-new", "high-old", "med-active", "med-new", "med-old", "low-new", "info"]);
  });
  it("the banner leaves out info and acknowledged alarms", () => {
    const shown = bannerAlarms([a("x", "high", 1), a("y", "info", 2), a("z", "low", 3)], new Set(["x"]));
    expect(shown.map((s) => s.id)).toEqual(["z"]);
  });
  it("rules reported by the robot come and go as active/cleared conditions", () => {
    let list = mergeStateAlarms([], ["tracking_error", "estop"], 100);
    expect(sortAlarms(list).map((x) => [x.id, x.priority, x.active])).toEqual([
      ["state:estop", "high", true],
      ["state:tracking_error", "medium", true],
    ]);
    list = mergeStateAlarms(list, ["estop"], 200);
    const te = list.find((x) => x.id === "state:tracking_error");
    expect(te?.active).toBe(false); // cleared, still shown until acknowledged
    expect(te?.at).toBe(100);
    expect(list).toHaveLength(2);
    expect(rulePriority("some_new_rule")).toBe("medium");
    expect(rulePriority("ee_speed")).toBe("low");
  });
});
