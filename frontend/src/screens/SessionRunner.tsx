// The session runner: choose robot and exercise, the pre-session checklist, arm / start /
// pause / resume / stop, live charts and 3D view, alarms, the event log, and after the session
// the pain score and notes. STOP (bottom bar, Space, Escape) is on screen from the moment a
// robot is chosen: see components/StopBar.tsx and lib/stopKeys.ts.
import { useCallback, useEffect, useMemo, useRef, useState } from "react";
import type uPlot from "uplot";
import { api } from "../api/client";
import { ApiError } from "../api/problem";
import type { PreviewResult, Session, SessionEvent } from "../api/types";
import { useI18n } from "../i18n/context";
import type { MessageKey } from "../i18n";
import { mergeStateAlarms, type Alarm } from "../lib/alarms";
import { liveStatus, TelemetryBuffer, useLiveRobot, type LiveMessage } from "../lib/live";
import { patientName, useLookups } from "../lib/lookups";
import { Link, navigate } from "../lib/router";
import { armReadiness, CHECKLIST, eventAlarm, phaseOf, type CheckItem } from "../lib/runner";
import { eventText } from "../lib/eventText";
import { useActiveRobot } from "../lib/session";
import { useLoad } from "../lib/useLoad";
import { formatAngle, formatClock, formatDuration, formatNumber, radToDeg, formatTime } from "../lib/units";
import { AlarmBanner } from "../components/AlarmBanner";
import { LiveChart } from "../components/Chart";
import { CheckField, NumberField, ProblemAlert, SelectField, TextArea } from "../components/forms";
import { SessionBadge, StatusBadge } from "../components/RobotBadge";
import { ViewerFrame } from "../components/ViewerFrame";
import { parseLocaleNumber } from "../lib/units";

const NO_CHECKS: Record<CheckItem, boolean> = { identity: false, strapped: false, air: false, estop_hw: false, area_clear: false };

function Setup({ initial, onCreated }: { initial: { patientId: string | null; exerciseId: string | null; robotId: string | null }; onCreated: (s: Session) => void }) {
  const { t } = useI18n();
  const look = useLookups();
  const [patientId, setPatientId] = useState(initial.patientId ?? "");
  const [exerciseId, setExerciseId] = useState(initial.exerciseId ?? "");
  const [robotId, setRobotId] = useState(initial.robotId ?? "");
  const [error, setError] = useState<unknown>(null);
  const [busy, setBusy] = useState(false);
  useEffect(() => {
    if (!robotId && look.robotList.length === 1 && look.robotList[0]) setRobotId(look.robotList[0].id);
  }, [look.robotList, robotId]);
  const create = async () => {
    setError(null);
    setBusy(true);
    try {
      const s = await api.post("/api/v1/sessions", {
        body: { patient_id: patientId, exercise_id: exerciseId, robot_id: robotId || null, scheduled_at: new Date().toISOString() },
      });
      onCreated(s);
    } catch (e) {
      setError(e);
    } finally {
      setBusy(false);
    }
  };
  const fe = (f: string) => (error instanceof ApiError ? error.fieldMessage(f) : undefined);
  return (
    <section className="panel" aria-labelledby="setup-h">
      <h2 id="setup-h">{t("runner.setup")}</h2>
      <ProblemAlert error={error} placed={["patient_id", "exercise_id", "robot_id"]} />
      <div className="grid-3">
        <SelectField label={t("common.patient")} value={patientId} onValue={setPatientId} error={fe("patient_id")} data-testid="run-patient"
          options={[{ value: "", label: t("common.choose") }, ...look.patientList.map((p) => ({ value: p.id, label: patientName(p) }))]} />
        <SelectField label={t("common.exercise")} value={exerciseId} onValue={setExerciseId} error={fe("exercise_id")} data-testid="run-exercise"
          options={[{ value: "", label: t("common.choose") }, ...look.exerciseList.map((e) => ({ value: e.id, label: `${e.name} (v${e.current_version})` }))]} />
        <SelectField label={t("common.robot")} value={robotId} onValue={setRobotId} error={fe("robot_id")} data-testid="run-robot"
          options={[{ value: "", label: t("common.choose") }, ...look.robotList.map((r) => ({ value: r.id, label: r.name || r.serial }))]} />
      </div>
      <button type="button" className="btn btn-primary btn-large" disabled={!patientId || !exerciseId || !robotId || busy} onClick={() => void create()} data-testid="prepare-session">
        {t("runner.prepare")}
      </button>
    </section>
  );
}

function EventLog({ events }: { events: SessionEvent[] }) {
  const { t, locale } = useI18n();
  return (
    <section className="panel" aria-labelledby="log-h">
      <h2 id="log-h">{t("runner.events")}</h2>
      {events.length === 0 ? <p className="muted">{t("runner.no_events")}</p> : (
        <ol className="event-log" data-testid="event-log" aria-live="polite">
          {[...events].reverse().map((e) => (
            <li key={e.id} className={`prio-${e.priority}`}>
              <span className="ev-time">{formatTime(locale, e.at)}</span>
              <span className="ev-kind">{t(`event.kind.${e.kind}` as MessageKey)}</span>
              {e.priority !== "info" && <span className="ev-prio">{t(`prio.${e.priority}` as MessageKey)}</span>}
              <span className="ev-msg">{eventText(t, e)}</span>
            </li>
          ))}
        </ol>
      )}
    </section>
  );
}

function AfterSession({ session, onSaved }: { session: Session; onSaved: (s: Session) => void }) {
  const { t } = useI18n();
  const [pain, setPain] = useState(session.pain_after !== null ? String(session.pain_after) : "");
  const [notes, setNotes] = useState(session.notes);
  const [error, setError] = useState<unknown>(null);
  const [msg, setMsg] = useState<string | null>(null);
  const [clientErr, setClientErr] = useState<string | undefined>();
  const save = async () => {
    setError(null);
    const v = pain.trim() ? parseLocaleNumber(pain) : null;
    if (v !== null && (!Number.isInteger(v) || v < 0 || v > 10)) {
      setClientErr(t("form.int_range", { min: 0, max: 10 }));
      return;
    }
    setClientErr(undefined);
    try {
      const s = await api.patch("/api/v1/sessions/{session_id}", { path: { session_id: session.id }, body: { pain_after: v, notes } });
      onSaved(s);
      setMsg(t("common.saved"));
    } catch (e) {
      setError(e);
    }
  };
  return (
    <section className="panel" aria-labelledby="after-h">
      <h2 id="after-h">{t("runner.after")}</h2>
      <ProblemAlert error={error} placed={["pain_after", "notes"]} />
      <div className="grid-2">
        <NumberField label={t("assessment.pain_after")} hint={t("pain.scale")} value={pain} onValue={setPain}
          error={clientErr ?? (error instanceof ApiError ? error.fieldMessage("pain_after") : undefined)} data-testid="pain-after" />
        <TextArea label={t("common.notes")} value={notes} onValue={setNotes} />
      </div>
      <div className="actions">
        <button type="button" className="btn btn-primary" onClick={() => void save()} data-testid="save-after">{t("common.save")}</button>
        <Link className="btn" to={`/sessions/${session.id}`} data-testid="open-report">{t("runner.open_detail")}</Link>
        <a className="btn" href={`/api/v1/sessions/${session.id}/report.pdf`} download>{t("reports.pdf")}</a>
      </div>
      {msg && <p role="status" className="ok-text">{msg}</p>}
    </section>
  );
}

export function SessionRunner({ sessionId, patientId, exerciseId, robotId: robotParam }: { sessionId: string | null; patientId: string | null; exerciseId: string | null; robotId?: string | null }) {
  const { t, locale } = useI18n();
  const { setActive } = useActiveRobot();
  const [session, setSession] = useState<Session | null>(null);
  const [events, setEvents] = useState<SessionEvent[]>([]);
  const [alarms, setAlarms] = useState<Alarm[]>([]);
  const [acked, setAcked] = useState<Set<string>>(new Set());
  const [checks, setChecks] = useState<Record<CheckItem, boolean>>(NO_CHECKS);
  const [pain, setPain] = useState("");
  const [actionError, setActionError] = useState<unknown>(null);
  const [busy, setBusy] = useState<string | null>(null);
  const [armedHere, setArmedHere] = useState(false);
  const [samples, setSamples] = useState(0);
  const buffer = useRef(new TelemetryBuffer(20));
  const [latest, setLatest] = useState<{ q: [number, number] | null; t: number | null }>({ q: null, t: null });

  const loaded = useLoad((signal) => (sessionId ? api.get("/api/v1/sessions/{session_id}", { path: { session_id: sessionId }, signal }) : Promise.resolve(null)), [sessionId]);
  useEffect(() => {
    if (loaded.data) {
      setSession(loaded.data);
      if (loaded.data.pain_before !== null) setPain(String(loaded.data.pain_before));
    }
  }, [loaded.data]);
  const sid = session?.id ?? null;
  const robotId = session?.robot_id ?? null;

  const patient = useLoad((signal) => (session ? api.get("/api/v1/patients/{patient_id}", { path: { patient_id: session.patient_id }, signal }) : Promise.resolve(null)), [session?.patient_id]);
  const exercise = useLoad((signal) => (session ? api.get("/api/v1/exercises/{exercise_id}/versions/{version}", { path: { exercise_id: session.exercise_id, version: session.exercise_version }, signal }) : Promise.resolve(null)), [session?.exercise_id, session?.exercise_version]);
  const robot = useLoad((signal) => (robotId ? api.get("/api/v1/robots/{robot_id}", { path: { robot_id: robotId }, signal }) : Promise.resolve(null)), [robotId]);
  const preview = useLoad<PreviewResult | null>(
    (signal) => (session && exercise.data ? api.post("/api/v1/exercises/preview", { body: { spec: exercise.data.spec, patient_id: session.patient_id, max_points: 50 }, signal }) : Promise.resolve(null)),
    [exercise.data, session?.patient_id],
  );

  const refreshSession = useCallback(async () => {
    if (!sid) return;
    try {
      setSession(await api.get("/api/v1/sessions/{session_id}", { path: { session_id: sid } }));
    } catch {
      /* the next poll tries again */
    }
  }, [sid]);
  const refreshEvents = useCallback(async () => {
    if (!sid) return;
    try {
      const r = await api.get("/api/v1/sessions/{session_id}/events", { path: { session_id: sid }, query: { limit: 200, sort: "at" } });
      setEvents(r.items);
      setAlarms((prev) => {
        const keep = prev.filter((a) => a.id.startsWith("state:"));
        const fromEvents = r.items.map(eventAlarm).filter((a): a is Alarm => a !== null);
        return [...keep, ...fromEvents];
      });
    } catch {
      /* ignore */
    }
  }, [sid]);
  useEffect(() => {
    void refreshEvents();
  }, [refreshEvents]);

  const onLive = useCallback(
    (m: LiveMessage) => {
      if (m.type === "telemetry") {
        if (sid && m.session_id && m.session_id !== sid) return;
        buffer.current.push(m);
        setSamples((n) => n + m.t.length);
        const b = buffer.current;
        const qs = b.get("q_shoulder");
        const qe = b.get("q_elbow");
        const i = b.t.length - 1;
        setLatest({ q: i >= 0 && qs[i] != null && qe[i] != null ? [qs[i] as number, qe[i] as number] : null, t: b.t[i] ?? null });
      } else if (m.type === "state") {
        setAlarms((prev) => mergeStateAlarms(prev, m.alarms ?? [], Date.now()));
      } else if (m.type === "event" || m.type === "session") {
        if (!sid || m.session_id === sid || m.session_id === null) {
          void refreshEvents();
          void refreshSession();
        }
      }
    },
    [sid, refreshEvents, refreshSession],
  );
  const live = useLiveRobot(robotId, onLive);

  // poll the session while it is active (the live stream also pushes changes)
  useEffect(() => {
    if (!sid || !session || !["planned", "running", "paused"].includes(session.status)) return;
    const id = setInterval(() => void refreshSession(), 3000);
    return () => clearInterval(id);
  }, [sid, session?.status, refreshSession]); // eslint-disable-line react-hooks/exhaustive-deps

  // STOP stays on screen whenever a robot is chosen, also after leaving this page while the
  // session is still active
  const robotName = robot.data ? robot.data.name || robot.data.serial : "";
  useEffect(() => {
    if (robotId) setActive({ robotId, robotName, sessionId: sid });
  }, [robotId, robotName, sid, setActive]);
  const statusRef = useRef<string | null>(null);
  statusRef.current = session?.status ?? null;
  useEffect(
    () => () => {
      const s = statusRef.current;
      if (s !== "running" && s !== "paused") setActive(null);
    },
    [setActive],
  );

  const phase = phaseOf(session, live.state, armedHere);
  const painValue = pain.trim() === "" ? null : parseLocaleNumber(pain);
  const painOk = painValue !== null && Number.isInteger(painValue) && painValue >= 0 && painValue <= 10;
  const ready = armReadiness({
    checks,
    consent: patient.data?.consent.given ?? false,
    feasible: preview.data ? preview.data.feasible : null,
    robotOnline: live.online,
    robotState: live.state,
    painBefore: painOk ? painValue : null,
  });

  const act = async (name: string, fn: () => Promise<unknown>) => {
    setBusy(name);
    setActionError(null);
    try {
      await fn();
      await refreshSession();
      void refreshEvents();
    } catch (e) {
      setActionError(e);
      await refreshSession();
    } finally {
      setBusy(null);
    }
  };
  const arm = () =>
    act("arm", async () => {
      if (!sid) return;
      if (session?.pain_before !== painValue) await api.patch("/api/v1/sessions/{session_id}", { path: { session_id: sid }, body: { pain_before: painValue } });
      await api.post("/api/v1/sessions/{session_id}/arm", { path: { session_id: sid } });
      setArmedHere(true);
      buffer.current.clear();
      setSamples(0);
    });
  const robotStopped = live.state === "holding" || live.state === "estopped";
  const [rearmOk, setRearmOk] = useState(false);
  const rearm = () =>
    act("arm", async () => {
      if (!sid) return;
      await api.post("/api/v1/sessions/{session_id}/arm", { path: { session_id: sid } });
      setRearmOk(false);
    });
  const transition = (action: "start" | "pause" | "resume" | "stop" | "abort") =>
    act(action, async () => {
      if (!sid) return;
      const path = { session_id: sid };
      const body = { message: t(`runner.msg.${action}` as MessageKey) };
      if (action === "start") await api.post("/api/v1/sessions/{session_id}/start", { path, body });
      else if (action === "pause") await api.post("/api/v1/sessions/{session_id}/pause", { path, body });
      else if (action === "resume") await api.post("/api/v1/sessions/{session_id}/resume", { path, body });
      else if (action === "stop") await api.post("/api/v1/sessions/{session_id}/stop", { path, body });
      else await api.post("/api/v1/sessions/{session_id}/abort", { path, body });
    });

  const chartData = useMemo(() => {
    const b = buffer.current;
    const deg = (arr: (number | null)[]) => arr.map((v) => (v === null ? null : radToDeg(v)));
    return {
      shoulder: (): uPlot.AlignedData => [b.t, deg(b.get("q_ref_shoulder")), deg(b.get("q_shoulder"))],
      elbow: (): uPlot.AlignedData => [b.t, deg(b.get("q_ref_elbow")), deg(b.get("q_elbow"))],
      error: (): uPlot.AlignedData => {
        const e = (r: (number | null)[], q: (number | null)[]) => r.map((v, i) => (v === null || q[i] == null ? null : radToDeg(v - (q[i] as number))));
        return [b.t, e(b.get("q_ref_shoulder"), b.get("q_shoulder")), e(b.get("q_ref_elbow"), b.get("q_elbow"))];
      },
      version: () => b.version,
    };
  }, []);
  const fmt1 = (v: number) => formatNumber(locale, v, 1);
  const deg = locale === "it" ? "°" : "deg";

  const newSession = () => {
    setSession(null);
    setArmedHere(false);
    setChecks(NO_CHECKS);
    setEvents([]);
    setAlarms([]);
    setAcked(new Set());
    navigate(`/run?patient=${session?.patient_id ?? ""}&exercise=${session?.exercise_id ?? ""}&robot=${robotId ?? ""}`);
  };

  if (!sessionId && !session) {
    return (
      <main id="main" className="screen runner" tabIndex={-1}>
        <h1>{t("runner.title")}</h1>
        <Setup initial={{ patientId, exerciseId, robotId: robotParam ?? null }} onCreated={(s) => { setSession(s); navigate(`/run?session=${s.id}`, { replace: true }); }} />
      </main>
    );
  }
  if (loaded.error) {
    return (
      <main id="main" className="screen runner" tabIndex={-1}>
        <h1>{t("runner.title")}</h1>
        <ProblemAlert error={loaded.error} />
      </main>
    );
  }
  if (!session) return <main id="main" className="screen"><p role="status">{t("common.loading")}</p></main>;

  const status = liveStatus(live.online, live.state, robot.data?.status);
  const can = (a: string) => session.allowed_actions.includes(a);
  return (
    <main id="main" className="screen runner" tabIndex={-1} data-phase={phase}>
      <AlarmBanner alarms={alarms} acknowledged={acked} onAck={(id) => setAcked((s) => new Set(s).add(id))} />
      <div className="title-row">
        <h1>
          {t("runner.title")}: {patient.data ? patientName(patient.data) : "…"}
        </h1>
        <div className="run-status">
          <SessionBadge status={session.status} />
          <StatusBadge status={status} />
          <span className="muted" data-testid="robot-state">{t("runner.robot_state", { state: live.state ?? "–" })}</span>
        </div>
      </div>
      <p className="muted">
        {exercise.data ? `${exercise.data.name} (v${exercise.data.version}) · ${t(`mode.${exercise.data.mode}` as MessageKey)}` : "…"} · {robotName}
        {session.started_at && ` · ${t("runner.started", { when: formatClock(locale, session.started_at) })}`}
      </p>
      <ProblemAlert error={actionError} />

      {phase === "checklist" && (
        <section className="panel checklist" aria-labelledby="check-h">
          <h2 id="check-h">{t("runner.checklist")}</h2>
          <div className="grid-2">
            <div>
              {CHECKLIST.map((c) => (
                <CheckField key={c} label={t(`check.${c}` as MessageKey, { name: patient.data ? patientName(patient.data) : "" })} checked={checks[c]} onChecked={(v) => setChecks((x) => ({ ...x, [c]: v }))} />
              ))}
              <NumberField label={t("assessment.pain_before")} hint={t("pain.scale")} value={pain} onValue={setPain}
                error={pain.trim() && !painOk ? t("form.int_range", { min: 0, max: 10 }) : undefined} data-testid="pain-before" />
            </div>
            <div>
              <h3>{t("runner.automatic_checks")}</h3>
              <ul className="plain auto-checks">
                <li className={patient.data?.consent.given ? "ok-text" : "warn-text"}>{patient.data?.consent.given ? "✔ " : "✖ "}{t("runner.consent_check")}</li>
                <li className={preview.data?.feasible ? "ok-text" : "warn-text"} data-testid="preview-check">
                  {preview.data ? (preview.data.feasible ? "✔ " : "✖ ") : "… "}
                  {preview.data ? (preview.data.feasible ? t("runner.preview_ok", { d: formatDuration(preview.data.duration_s) }) : t("runner.preview_bad", { n: preview.data.violations.length })) : t("designer.checking")}
                </li>
                <li className={live.online ? "ok-text" : "warn-text"}>{live.online ? "✔ " : "✖ "}{t("runner.robot_online", { state: live.state ?? "–" })}</li>
              </ul>
              {!ready.ok && (
                <div className="missing" aria-live="polite">
                  <p><strong>{t("runner.before_arming")}</strong></p>
                  <ul>{ready.missing.map((m) => <li key={m}>{t(m as MessageKey, { name: patient.data ? patientName(patient.data) : "" })}</li>)}</ul>
                </div>
              )}
            </div>
          </div>
          <div className="actions">
            <button type="button" className="btn btn-primary btn-large" disabled={!ready.ok || busy !== null} onClick={() => void arm()} data-testid="arm">
              {busy === "arm" ? t("common.wait") : t("runner.arm")}
            </button>
            {can("abort") && <button type="button" className="btn" onClick={() => void transition("abort")}>{t("runner.cancel_session")}</button>}
          </div>
        </section>
      )}

      {robotId && (live.status === "closed" || live.status === "denied" || live.online === false) && (
        <p className="alert alert-error" role="alert" data-testid="live-lost">
          {t(live.online === false && live.status === "open" ? "runner.robot_offline" : "runner.live_lost")}
        </p>
      )}
      {(phase === "running" || phase === "paused") && (live.state === "holding" || live.state === "estopped" || live.state === "fault") && (
        <p className="alert alert-error" role="alert" data-testid="robot-stopped-itself">
          {t(live.state === "fault" ? "runner.robot_fault" : phase === "paused" ? "runner.robot_stopped_paused" : "runner.robot_stopped_itself")}
        </p>
      )}
      {(phase === "armed" || phase === "running" || phase === "paused") && (
        <section className="panel controls" aria-labelledby="ctl-h">
          <h2 id="ctl-h">{t("runner.controls")}</h2>
          <div className="actions">
            {phase === "armed" && (
              <button type="button" className="btn btn-go btn-large" disabled={busy !== null || !can("start")} onClick={() => void transition("start")} data-testid="start">
                {t("runner.start")}
              </button>
            )}
            {phase === "running" && (
              <button type="button" className="btn btn-large" disabled={busy !== null || !can("pause")} onClick={() => void transition("pause")} data-testid="pause">
                {t("runner.pause")}
              </button>
            )}
            {phase === "paused" && robotStopped && (
              <>
                <CheckField label={t("runner.rearm_check")} checked={rearmOk} onChecked={setRearmOk} />
                <button type="button" className="btn btn-large" disabled={busy !== null || !rearmOk} onClick={() => void rearm()} data-testid="rearm">
                  {busy === "arm" ? t("common.wait") : t("runner.rearm")}
                </button>
              </>
            )}
            {phase === "paused" && !robotStopped && (
              <button type="button" className="btn btn-go btn-large" disabled={busy !== null || !can("resume")} onClick={() => void transition("resume")} data-testid="resume">
                {t("runner.resume")}
              </button>
            )}
            {(phase === "running" || phase === "paused") && (
              <button type="button" className="btn btn-large" disabled={busy !== null || !can("stop")} onClick={() => void transition("stop")} data-testid="end-session">
                {t("runner.end")}
              </button>
            )}
            {phase === "armed" && can("abort") && <button type="button" className="btn" onClick={() => void transition("abort")}>{t("runner.cancel_session")}</button>}
          </div>
          <p className="muted small">{t("runner.stop_keys")}</p>
        </section>
      )}

      {phase === "ended" && (
        <>
          <p className={`alert ${session.status === "completed" ? "alert-ok" : "alert-warn"}`} role="status" data-testid="ended">
            {t(`runner.ended.${session.status}` as MessageKey)}
            {session.duration_s !== null && ` ${t("runner.duration", { d: formatDuration(session.duration_s) })}`}
          </p>
          <AfterSession session={session} onSaved={setSession} />
          <button type="button" className="btn" onClick={newSession} data-testid="new-session">{t("runner.again")}</button>
        </>
      )}

      <div className="live-grid">
        <section className="panel" aria-labelledby="livedata-h">
          <h2 id="livedata-h">{t("runner.live")}</h2>
          <p className="live-numbers" data-testid="live-numbers" aria-live="off">
            <span>{t("runner.samples", { n: samples })}</span>
            {latest.q && (
              <>
                <span>{t("joint.shoulder")}: {formatAngle(locale, latest.q[0])}</span>
                <span>{t("joint.elbow")}: {formatAngle(locale, latest.q[1])}</span>
              </>
            )}
            {latest.t !== null && <span>t = {formatNumber(locale, latest.t, 1)} s</span>}
          </p>
          <LiveChart title={t("chart.shoulder")} yLabel={`${t("joint.shoulder")} (${deg})`} xLabel="s" fmt={fmt1} read={chartData.shoulder} version={chartData.version} height={170}
            series={[{ label: t("chart.reference"), color: "#1a1a1a", dash: [6, 4] }, { label: t("chart.actual"), color: "#0b5cad", width: 2.5 }]} />
          <LiveChart title={t("chart.elbow")} yLabel={`${t("joint.elbow")} (${deg})`} xLabel="s" fmt={fmt1} read={chartData.elbow} version={chartData.version} height={170}
            series={[{ label: t("chart.reference"), color: "#1a1a1a", dash: [6, 4] }, { label: t("chart.actual"), color: "#a3262a", width: 2.5 }]} />
          <LiveChart title={t("chart.error")} yLabel={`${t("chart.error_short")} (${deg})`} xLabel="s" fmt={fmt1} read={chartData.error} version={chartData.version} height={150}
            series={[{ label: t("joint.shoulder"), color: "#0b5cad" }, { label: t("joint.elbow"), color: "#a3262a", dash: [6, 4] }]} />
        </section>
        <section className="panel" aria-labelledby="v3d-h">
          <h2 id="v3d-h">{t("runner.view3d")}</h2>
          <ViewerFrame robotId={robotId} title={t("runner.view3d")} height={420} />
        </section>
      </div>
      <EventLog events={events} />
    </main>
  );
}
