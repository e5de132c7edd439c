// Session events in the therapist's language. The server words its own events in English
// (`message`), but it also sends what they mean in `data` (the safety rule, the state change,
// whether the robot confirmed an e-stop...): from those this module words the event with the
// message files. Events it does not recognise, and words people wrote (notes, the console's
// own messages, which are stored in the language they were written in), keep the server's text.
import type { SessionEvent } from "../api/types";
import { isMessageKey, type MessageKey, type Vars } from "../i18n";

type T = (key: MessageKey, vars?: Vars) => string;
export type EventLike = Pick<SessionEvent, "kind" | "message"> & { data?: SessionEvent["data"] | undefined };

/** The server's default messages of its own e-stop events (dispatch, sessions service). */
const SERVER_ESTOP_MESSAGES = new Set(["emergency stop"]);

function ruleText(t: T, rule: string): string {
  const key = `alarm.rules.${rule}`;
  return isMessageKey(key) ? t(key) : t("alarm.rule", { rule });
}

function statusText(t: T, status: string): string {
  const key = `session.status.${status}`;
  return isMessageKey(key) ? t(key) : status;
}

/** The part of a state change's message after "from -> to: " (the reason given), if any. */
function transitionReason(message: string): string {
  const i = message.indexOf(": ");
  return i >= 0 ? message.slice(i + 2) : "";
}

/** A reason the server words itself ("protective stop"), else the text as it came. */
function reasonText(t: T, reason: string): string {
  if (reason === "protective stop") return t("event.text.protective_stop_short");
  return reason;
}

export function eventText(t: T, e: EventLike): string {
  const d = (e.data ?? {}) as Record<string, unknown>;
  const str = (k: string): string | null => (typeof d[k] === "string" ? (d[k] as string) : null);
  const from = str("from");
  const to = str("to");
  if (e.kind === "state_change" && from && to) {
    const base = t("event.text.transition", { from: statusText(t, from), to: statusText(t, to) });
    const why = transitionReason(e.message);
    return why ? `${base}: ${reasonText(t, why)}` : base;
  }
  const rule = str("rule");
  if (rule && (e.kind === "alarm" || e.kind === "limit_hit" || e.kind === "fault")) return ruleText(t, rule);
  if (e.kind === "stop" && Array.isArray(d.alarms) && str("robot_state")) {
    const rules = (d.alarms as unknown[]).filter((a): a is string => typeof a === "string");
    return t("event.text.protective_stop", { rules: rules.map((r) => ruleText(t, r)).join("; ") || "–" });
  }
  if (e.kind === "estop" && typeof d.delivered === "boolean" && SERVER_ESTOP_MESSAGES.has(e.message)) {
    return t(d.delivered ? "event.text.estop_confirmed" : "event.text.estop_unconfirmed");
  }
  if (e.kind === "alarm" && str("reason") !== null && e.message.startsWith("lost the link")) {
    return t("event.text.link_lost");
  }
  const joint = str("joint");
  const bound = str("bound");
  if (e.kind === "limit_hit" && (joint === "shoulder" || joint === "elbow") && (bound === "min" || bound === "max")) {
    return t(`event.text.rom_limit.${bound}`, { joint: t(joint === "shoulder" ? "joint.shoulder" : "joint.elbow") });
  }
  return e.message;
}
