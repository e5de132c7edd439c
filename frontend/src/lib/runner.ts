// Pure logic of the session runner (tested): which phase the screen is in, and which controls
// it offers, from the session (server) and the robot's live state.
import type { Session, SessionEvent } from "../api/types";
import type { Alarm } from "./alarms";

export type Phase = "setup" | "checklist" | "armed" | "running" | "paused" | "ended";

export function phaseOf(session: Session | null, robotState: string | null, armedHere: boolean): Phase {
  if (!session) return "setup";
  switch (session.status) {
    case "planned":
      return robotState === "armed" && armedHere ? "armed" : "checklist";
    case "running":
      return robotState === "paused" ? "paused" : "running";
    case "paused":
      return "paused";
    default:
      return "ended";
  }
}

export const CHECKLIST = ["identity", "strapped", "air", "estop_hw", "area_clear"] as const;
export type CheckItem = (typeof CHECKLIST)[number];

export interface Readiness {
  ok: boolean;
  /** Message keys of what is still missing. */
  missing: string[];
}

/** Everything that must hold before the robot may be armed. */
export function armReadiness(opts: {
  checks: Readonly<Record<CheckItem, boolean>>;
  consent: boolean;
  feasible: boolean | null;
  robotOnline: boolean | null;
  robotState: string | null;
  painBefore: number | null;
}): Readiness {
  const missing: string[] = [];
  for (const c of CHECKLIST) if (!opts.checks[c]) missing.push(`check.${c}`);
  if (!opts.consent) missing.push("runner.missing_consent");
  if (opts.feasible === null) missing.push("runner.missing_preview");
  else if (!opts.feasible) missing.push("runner.missing_feasible");
  if (opts.robotOnline !== true) missing.push("runner.missing_online");
  else if (opts.robotState === "fault") missing.push("runner.missing_fault");
  else if (opts.robotState === "running" || opts.robotState === "paused") missing.push("runner.missing_busy");
  if (opts.painBefore === null) missing.push("runner.missing_pain");
  return { ok: missing.length === 0, missing };
}

/** Session events that belong in the alarm banner (past alarms; info notes do not). */
export function eventAlarm(e: Pick<SessionEvent, "id" | "kind" | "priority" | "message" | "at"> & { data?: SessionEvent["data"] }): Alarm | null {
  if (e.priority === "info") return null;
  if (!["alarm", "fault", "limit_hit", "estop", "stop"].includes(e.kind)) return null;
  return { id: e.id, priority: e.priority, code: e.kind, message: e.message, data: e.data ?? null, at: Date.parse(e.at), active: false };
}
