import { useMemo } from "react";
import { api } from "../api/client";
import type { Robot, Session, SessionEvent } from "../api/types";
import { useI18n } from "../i18n/context";
import { liveStatus, useLiveRobot } from "../lib/live";
import { patientName, todayRange, useLookups } from "../lib/lookups";
import { Link } from "../lib/router";
import { useLoad } from "../lib/useLoad";
import { formatClock, formatTime, formatDateTime } from "../lib/units";
import { ProblemAlert } from "../components/forms";
import { SessionBadge, StatusBadge } from "../components/RobotBadge";
import { alarmText } from "../components/AlarmBanner";
import { rulePriority, sortAlarms, type Alarm } from "../lib/alarms";
import { isMessageKey, type MessageKey } from "../i18n";

function RobotCard({ robot }: { robot: Robot }) {
  const { t, locale } = useI18n();
  const live = useLiveRobot(robot.id);
  const status = liveStatus(live.online, live.state, robot.status);
  return (
    <li className="card robot-card" data-testid={`robot-${robot.serial}`}>
      <h3>{robot.name || robot.serial}</h3>
      <p className="muted">{robot.serial}</p>
      <StatusBadge status={status} />
      {live.alarms.length > 0 && (
        <ul className="alarm-chips" aria-label={t("dashboard.active_alarms")}>
          {live.alarms.map((a) => (
            <li key={a} className={`chip prio-${rulePriority(a)}`}>
              {t(`prio.${rulePriority(a)}` as MessageKey)}: {isMessageKey(`alarm.rules.${a}`) ? t(`alarm.rules.${a}` as MessageKey) : t("alarm.rule", { rule: a })}
            </li>
          ))}
        </ul>
      )}
      <p className="muted small">
        {robot.last_seen_at ? t("dashboard.last_seen", { when: formatDateTime(locale, robot.last_seen_at) }) : t("dashboard.never_seen")}
      </p>
      <Link className="btn" to={`/run?robot=${robot.id}`}>
        {t("dashboard.use_robot")}
      </Link>
    </li>
  );
}

export function Dashboard() {
  const { t, locale } = useI18n();
  const look = useLookups();
  const [from, to] = useMemo(() => todayRange(), []);
  const today = useLoad(
    (signal) => api.get("/api/v1/sessions", { query: { date_from: from, date_to: to, sort: "scheduled_at", limit: 100 }, signal }),
    [from, to],
  );
  const sessions: Session[] = today.data?.items ?? [];
  const withEvents = sessions.filter((s) => s.status !== "planned").map((s) => s.id);
  const alarms = useLoad(async (signal) => {
    const out: Alarm[] = [];
    for (const id of withEvents.slice(0, 20)) {
      const r = await api.get("/api/v1/sessions/{session_id}/events", {
        path: { session_id: id },
        query: { priority: ["high", "medium"], limit: 20, sort: "-at" },
        signal,
      });
      for (const e of r.items as SessionEvent[]) {
        out.push({ id: e.id, priority: e.priority, code: e.kind, message: e.message, data: e.data, at: Date.parse(e.at), active: false });
      }
    }
    return sortAlarms(out);
  }, [withEvents.join(",")]);

  return (
    <main id="main" className="screen" tabIndex={-1}>
      <h1>{t("dashboard.title")}</h1>
      <div className="dash-grid">
        <section aria-labelledby="today-h" className="panel">
          <h2 id="today-h">{t("dashboard.today")}</h2>
          <ProblemAlert error={today.error} />
          {today.loading && <p role="status">{t("common.loading")}</p>}
          {!today.loading && sessions.length === 0 && <p>{t("dashboard.no_sessions")}</p>}
          {sessions.length > 0 && (
            <table className="table">
              <thead>
                <tr>
                  <th scope="col">{t("common.time")}</th>
                  <th scope="col">{t("common.patient")}</th>
                  <th scope="col">{t("common.exercise")}</th>
                  <th scope="col">{t("common.status")}</th>
                  <th scope="col">
                    <span className="sr-only">{t("common.actions")}</span>
                  </th>
                </tr>
              </thead>
              <tbody>
                {sessions.map((s) => {
                  const p = look.patients.get(s.patient_id);
                  const ex = look.exercises.get(s.exercise_id);
                  return (
                    <tr key={s.id}>
                      <td>{formatClock(locale, s.scheduled_at)}</td>
                      <td>{p ? <Link to={`/patients/${p.id}`}>{patientName(p)}</Link> : "…"}</td>
                      <td>{ex ? ex.name : "…"}</td>
                      <td>
                        <SessionBadge status={s.status} />
                      </td>
                      <td>
                        {s.status === "planned" || s.status === "running" || s.status === "paused" ? (
                          <Link className="btn btn-primary" to={`/run?session=${s.id}`}>
                            {t("dashboard.run")}
                          </Link>
                        ) : (
                          <Link className="btn" to={`/sessions/${s.id}`}>
                            {t("dashboard.open")}
                          </Link>
                        )}
                      </td>
                    </tr>
                  );
                })}
              </tbody>
            </table>
          )}
        </section>
        <section aria-labelledby="robots-h" className="panel">
          <h2 id="robots-h">{t("dashboard.robots")}</h2>
          <ProblemAlert error={look.error} />
          <ul className="cards">
            {look.robotList.map((r) => (
              <RobotCard key={r.id} robot={r} />
            ))}
          </ul>
          {!look.loading && look.robotList.length === 0 && <p>{t("dashboard.no_robots")}</p>}
        </section>
        <section aria-labelledby="alarms-h" className="panel">
          <h2 id="alarms-h">{t("dashboard.alarms")}</h2>
          {alarms.data && alarms.data.length === 0 && <p>{t("dashboard.no_alarms")}</p>}
          {alarms.data && alarms.data.length > 0 && (
            <ul className="alarm-list">
              {alarms.data.map((a) => (
                <li key={a.id} className={`alarm-item prio-${a.priority}`}>
                  <strong>{t(`prio.${a.priority}` as MessageKey)}</strong> {formatTime(locale, new Date(a.at).toISOString())} · {alarmText(t, a)}
                </li>
              ))}
            </ul>
          )}
        </section>
      </div>
    </main>
  );
}
