// The big STOP: fixed to the bottom of the screen whenever a robot is in use, on every page,
// and on the keyboard (Escape always; Space unless typing in a text field: lib/stopKeys.ts).
import { useCallback, useEffect, useRef, useState } from "react";
import { useLocation } from "../lib/router";
import { useI18n } from "../i18n/context";
import { emergencyStop, useActiveRobot, type StopOutcome } from "../lib/session";
import { useStopKeys } from "../lib/stopKeys";
import { formatNumber } from "../lib/units";
import { useLiveRobot } from "../lib/live";

export function StopBar() {
  const { t, locale } = useI18n();
  const { active, setActive } = useActiveRobot();
  const loc = useLocation();
  const [busy, setBusy] = useState(false);
  const [outcome, setOutcome] = useState<StopOutcome | null>(null);
  const pending = useRef(false);
  const live = useLiveRobot(active?.robotId ?? null);
  const robotState = live.state;

  const stop = useCallback(() => {
    if (!active || pending.current) return;
    pending.current = true;
    setBusy(true);
    setOutcome(null);
    void emergencyStop(active.robotId, active.sessionId, t("stop.event_message")).then((o) => {
      pending.current = false;
      setBusy(false);
      setOutcome(o);
    });
  }, [active, t]);

  useStopKeys(stop, active !== null);
  // away from the runner, the bar (and its keys) stays only while the robot can move
  const atRest = live.online === false || ["idle", "estopped", "holding", "fault"].includes(live.state ?? "");
  useEffect(() => {
    if (active && atRest && !loc.path.startsWith("/run")) setActive(null);
  }, [active, atRest, loc.path, setActive]);
  if (!active) return null;

  const stopped = robotState === "estopped" || robotState === "holding" || robotState === "fault";
  let status: string;
  let tone = "info";
  if (busy) status = t("stop.sending");
  else if (outcome?.error) {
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

  return (
    <div className="stopbar" role="region" aria-label={t("stop.region")}>
      <button type="button" className="stop-button" onClick={stop} aria-describedby="stop-status" data-testid="stop-button">
        {t("stop.button")}
      </button>
      <div className="stop-info">
        <span className="stop-robot">{t("stop.robot", { name: active.robotName })}</span>
        <span id="stop-status" className={`stop-status tone-${tone}`} role="status" aria-live="assertive">
          {status}
        </span>
      </div>
    </div>
  );
}
