// The big STOP: fixed to the bottom of every screen once logged in, always working.
// - A robot in use (chosen in the runner, or still moving after leaving it): STOP e-stops that
//   robot and its session; Escape always, Space unless typing in a text field (lib/stopKeys.ts).
// - No robot in use here (at rest, or the page was reloaded during a session): STOP, and
//   Escape, e-stop EVERY robot of the clinic (a robot-level e-stop is never refused and harmless
//   at rest). Space keeps its usual job then, so keyboard users can still tick and press things.
import { useCallback, useEffect, useRef, useState } from "react";
import { useLocation } from "../lib/router";
import { useI18n } from "../i18n/context";
import { emergencyStop, emergencyStopAll, useActiveRobot, type StopAllOutcome, type StopOutcome } from "../lib/session";
import { useStopKeys } from "../lib/stopKeys";
import { formatNumber } from "../lib/units";
import { useLiveRobot } from "../lib/live";

export function StopBar() {
  const { t, locale } = useI18n();
  const { active, setActive } = useActiveRobot();
  const loc = useLocation();
  const [busy, setBusy] = useState(false);
  const [outcome, setOutcome] = useState<StopOutcome | null>(null);
  const [allOutcome, setAllOutcome] = useState<StopAllOutcome | null>(null);
  const pending = useRef(false);
  const live = useLiveRobot(active?.robotId ?? null);
  const robotState = live.state;
  const activeId = active?.robotId ?? null;

  // a different target: the previous answer is not about it
  useEffect(() => {
    setOutcome(null);
    setAllOutcome(null);
  }, [activeId]);

  const stop = useCallback(() => {
    if (pending.current) return;
    pending.current = true;
    setBusy(true);
    setOutcome(null);
    setAllOutcome(null);
    const done = () => {
      pending.current = false;
      setBusy(false);
    };
    if (active) {
      void emergencyStop(active.robotId, active.sessionId, t("stop.event_message")).then((o) => {
        done();
        setOutcome(o);
      });
    } else {
      void emergencyStopAll().then((o) => {
        done();
        setAllOutcome(o);
      });
    }
  }, [active, t]);

  useStopKeys(stop, true, active !== null);
  // away from the runner the robot stops being "in use" once it is at rest (the bar then
  // stops every robot of the clinic)
  const atRest = live.online === false || ["idle", "estopped", "holding", "fault"].includes(live.state ?? "");
  useEffect(() => {
    if (active && atRest && !loc.path.startsWith("/run")) setActive(null);
  }, [active, atRest, loc.path, setActive]);

  const stopped = robotState === "estopped" || robotState === "holding" || robotState === "fault";
  let status: string;
  let tone = "info";
  if (busy) status = t("stop.sending");
  else if (active) {
    if (outcome?.error) {
      status = t("stop.failed");
      tone = "error";
    } else if (outcome && !outcome.delivered && !stopped) {
      status = t("stop.unconfirmed");
      tone = "error";
    } else if (outcome) {
      status =
        outcome.roundTripMs !== null
          ? t("stop.confirmed_ms", { ms: formatNumber(locale, outcome.roundTripMs, 0) })
          : t("stop.confirmed");
      tone = "ok";
    } else status = t("stop.hint");
  } else if (allOutcome) {
    if (allOutcome.error && allOutcome.confirmed === 0) {
      status = t("stop.failed");
      tone = "error";
    } else if (allOutcome.unconfirmed > 0) {
      status = t("stop.all_unconfirmed", { n: formatNumber(locale, allOutcome.unconfirmed, 0) });
      tone = "error";
    } else if (allOutcome.robots === 0) status = t("stop.all_none");
    else if (allOutcome.robots === 1) {
      status = t(allOutcome.confirmed === 1 ? "stop.one_confirmed" : "stop.one_offline");
      tone = "ok";
    } else {
      status = t("stop.all_confirmed", {
        robots: formatNumber(locale, allOutcome.robots, 0),
        confirmed: formatNumber(locale, allOutcome.confirmed, 0),
        offline: formatNumber(locale, allOutcome.offline, 0),
      });
      tone = "ok";
    }
  } else status = t("stop.all_hint");

  return (
    <div className={`stopbar ${active ? "in-use" : "at-rest"}`} role="region" aria-label={t("stop.region")} data-testid="stopbar">
      <button type="button" className="stop-button" onClick={stop} aria-describedby="stop-target stop-status" data-testid="stop-button">
        {t("stop.button")}
      </button>
      <div className="stop-info">
        <span id="stop-target" className="stop-robot" data-testid="stop-target">
          {active ? t("stop.robot", { name: active.robotName }) : t("stop.all_robots")}
        </span>
        <span id="stop-status" className={`stop-status tone-${tone}`} role="status" aria-live="assertive">
          {status}
        </span>
      </div>
    </div>
  );
}
