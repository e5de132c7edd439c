// Alarm priorities for the banner: high before medium before low (then info); inside one
// priority the newest first. Acknowledged alarms leave the banner but stay in the event log.
import type { Priority } from "../api/types";

export const PRIORITY_RANK: Record<Priority, number> = { high: 0, medium: 1, low: 2, info: 3 };

export interface Alarm {
  /** Stable id (event id, or "state:<rule>" for a condition the robot reports as active). */
  id: string;
  priority: Priority;
  /** Rule or event kind ("tracking_error", "estop", ...). */
  code: string;
  message: string;
  /** The event's data (what the message means: see lib/eventText), when it came from one. */
  data?: Record<string, unknown> | null;
  /** ms since epoch. */
  at: number;
  /** Still active on the robot (state alarms), as opposed to a past event. */
  active: boolean;
}

/** Priority of a safety rule the robot lists as active in its state reports (its events carry
 * their own priority; this is for the condition itself). Unknown rules are medium. */
export const RULE_PRIORITY: Readonly<Record<string, Priority>> = {
  estop: "high",
  fault: "high",
  stop: "medium",
  sensor_range: "high",
  sensor_jump: "high",
  sensor_stale: "high",
  sensor_nonfinite: "high",
  machine_limit: "high",
  patient_rom: "high",
  pressure_limit: "high",
  tracking_error: "medium",
  heartbeat: "medium",
  supply_pressure: "medium",
  valve_response: "medium",
  reverse_motion: "medium",
  loop_overrun: "medium",
  joint_speed: "low",
  ee_speed: "low",
};

export function rulePriority(rule: string): Priority {
  return RULE_PRIORITY[rule] ?? "medium";
}

/** Sorted for display: priority, then active before past, then newest first, then id. */
export function sortAlarms(alarms: readonly Alarm[]): Alarm[] {
  return [...alarms].sort(
    (a, b) =>
      PRIORITY_RANK[a.priority] - PRIORITY_RANK[b.priority] ||
      Number(b.active) - Number(a.active) ||
      b.at - a.at ||
      a.id.localeCompare(b.id),
  );
}

/** What the banner shows: unacknowledged alarms of priority low or above, sorted. */
export function bannerAlarms(alarms: readonly Alarm[], acknowledged: ReadonlySet<string>): Alarm[] {
  return sortAlarms(alarms.filter((a) => a.priority !== "info" && !acknowledged.has(a.id)));
}

/** Merge the robot's active rules (state report) into the alarm list: new rules appear,
 * rules no longer reported become inactive. */
export function mergeStateAlarms(alarms: readonly Alarm[], rules: readonly string[], now: number): Alarm[] {
  const active = new Set(rules);
  const out: Alarm[] = [];
  const seen = new Set<string>();
  for (const a of alarms) {
    if (a.id.startsWith("state:")) {
      const rule = a.id.slice(6);
      seen.add(rule);
      out.push(active.has(rule) ? { ...a, active: true } : { ...a, active: false });
    } else out.push(a);
  }
  for (const rule of rules) {
    if (!seen.has(rule)) {
      out.push({ id: `state:${rule}`, priority: rulePriority(rule), code: rule, message: "", at: now, active: true });
    }
  }
  return out;
}
