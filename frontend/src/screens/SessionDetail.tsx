// One session after the fact: summary, metrics (the reports' analysis), reference vs actual
// and tracking error plots from the stored telemetry, the 3D replay, downloads (PDF, HTML,
// CSV, FHIR) and the event log.
import { useMemo, useState } from "react";
import type uPlot from "uplot";
import { api } from "../api/client";
import { ApiError } from "../api/problem";
import { useI18n } from "../i18n/context";
import type { MessageKey } from "../i18n";
import { patientName, useLookups } from "../lib/lookups";
import { eventText } from "../lib/eventText";
import { Link } from "../lib/router";
import { alignSeries } from "../lib/series";
import { useLoad } from "../lib/useLoad";
import { formatDateTime, formatDuration, formatNumber, formatTime, radToDeg } from "../lib/units";
import { Chart } from "../components/Chart";
import { ProblemAlert, SelectField } from "../components/forms";
import { SessionBadge } from "../components/RobotBadge";
import { ViewerFrame } from "../components/ViewerFrame";

const CHANNELS = ["q_ref_shoulder", "q_shoulder", "q_ref_elbow", "q_elbow"];

export function SessionDetail({ id }: { id: string }) {
  const { t, locale } = useI18n();
  const look = useLookups();
  const session = useLoad((signal) => api.get("/api/v1/sessions/{session_id}", { path: { session_id: id }, signal }), [id]);
  const s = session.data;
  const events = useLoad((signal) => api.get("/api/v1/sessions/{session_id}/events", { path: { session_id: id }, query: { limit: 200, sort: "at" }, signal }), [id]);
  const report = useLoad((signal) => api.get("/api/v1/sessions/{session_id}/report.json", { path: { session_id: id }, signal }), [id]);
  const telemetry = useLoad(
    (signal) => (s && s.telemetry_samples > 0 ? api.get("/api/v1/sessions/{session_id}/telemetry", { path: { session_id: id }, query: { channels: CHANNELS.join(","), max_points: 1500 }, signal }) : Promise.resolve(null)),
    [id, s?.telemetry_samples],
  );
  const [speed, setSpeed] = useState<"1" | "2" | "4">("1");
  const [replayNote, setReplayNote] = useState<string | null>(null);

  const plots = useMemo(() => {
    const w = telemetry.data;
    if (!w) return null;
    const by = new Map(w.channels.map((c) => [c.name, c]));
    const get = (n: string) => by.get(n) ?? { t: [], v: [] };
    const [x, rs, qs, re, qe] = alignSeries(CHANNELS.map(get));
    const deg = (a: (number | null)[] | undefined) => (a ?? []).map((v) => (v === null ? null : radToDeg(v)));
    const err = (r: (number | null)[] | undefined, q: (number | null)[] | undefined) => (r ?? []).map((v, i) => (v === null || q?.[i] == null ? null : radToDeg(v - (q[i] as number))));
    return {
      shoulder: [x, deg(rs), deg(qs)] as uPlot.AlignedData,
      elbow: [x, deg(re), deg(qe)] as uPlot.AlignedData,
      error: [x, err(rs, qs), err(re, qe)] as uPlot.AlignedData,
    };
  }, [telemetry.data]);

  const replay = async () => {
    if (!s?.robot_id) return;
    setReplayNote(null);
    try {
      await api.post("/api/v1/robots/{robot_id}/viewer/replay", { path: { robot_id: s.robot_id }, body: { session_id: id, speed: Number(speed) as 1 | 2 | 4, autoplay: true } });
      setReplayNote(t("detail.replay_loaded"));
    } catch (e) {
      setReplayNote(e instanceof ApiError ? (e.detail ?? e.message) : t("error.generic"));
    }
  };

  if (session.error) return <main id="main" className="screen" tabIndex={-1}><h1>{t("detail.title")}</h1><ProblemAlert error={session.error} /></main>;
  if (!s) return <main id="main" className="screen"><p role="status">{t("common.loading")}</p></main>;
  const p = look.patients.get(s.patient_id);
  const ex = look.exercises.get(s.exercise_id);
  const fmt1 = (v: number) => formatNumber(locale, v, 1);
  const deg = locale === "it" ? "°" : "deg";
  const metrics = report.data?.metrics ?? [];
  return (
    <main id="main" className="screen" tabIndex={-1}>
      <div className="title-row">
        <h1>{t("detail.title")}</h1>
        <div className="actions">
          {p && <Link className="btn" to={`/patients/${p.id}`}>{t("detail.patient_page")}</Link>}
        </div>
      </div>
      <section className="panel summary">
        <dl className="facts">
          <div><dt>{t("common.patient")}</dt><dd>{p ? patientName(p) : "…"}</dd></div>
          <div><dt>{t("common.exercise")}</dt><dd>{ex?.name ?? "…"} (v{s.exercise_version})</dd></div>
          <div><dt>{t("common.status")}</dt><dd><SessionBadge status={s.status} /> {s.outcome}</dd></div>
          <div><dt>{t("detail.started")}</dt><dd>{s.started_at ? formatDateTime(locale, s.started_at) : "–"}</dd></div>
          <div><dt>{t("session.duration")}</dt><dd>{s.duration_s !== null ? formatDuration(s.duration_s) : "–"}</dd></div>
          <div><dt>{t("session.pain")}</dt><dd>{s.pain_before ?? "–"} → {s.pain_after ?? "–"}</dd></div>
          <div><dt>{t("detail.samples")}</dt><dd>{formatNumber(locale, s.telemetry_samples)}</dd></div>
          <div><dt>{t("common.notes")}</dt><dd>{s.notes || "–"}</dd></div>
        </dl>
        <p className="report-links" data-testid="report-links">
          <strong>{t("reports.session")}:</strong>{" "}
          <a href={`/api/v1/sessions/${s.id}/report.pdf`} download data-testid="report-pdf">{t("reports.pdf")}</a> ·{" "}
          <a href={`/api/v1/sessions/${s.id}/report.html`} target="_blank" rel="noopener" data-testid="report-html">{t("reports.html")}</a> ·{" "}
          <a href={`/api/v1/sessions/${s.id}/report.json`} target="_blank" rel="noopener">JSON</a> ·{" "}
          <a href={`/api/v1/sessions/${s.id}/telemetry.csv`} download>{t("reports.csv")}</a> ·{" "}
          <a href={`/api/v1/patients/${s.patient_id}/fhir`} download="fhir-bundle.json">{t("reports.fhir")}</a>
        </p>
      </section>
      <section className="panel" aria-labelledby="metrics-h">
        <h2 id="metrics-h">{t("detail.metrics")}</h2>
        {report.loading && <p role="status">{t("common.loading")}</p>}
        {report.error !== null && (report.error instanceof ApiError && (report.error.status === 404 || report.error.status === 409) ? <p className="muted">{t("detail.no_report")}</p> : <ProblemAlert error={report.error} />)}
        {metrics.length > 0 && (
          <table className="table" data-testid="metrics">
            <thead><tr><th scope="col">{t("detail.metric")}</th><th scope="col">{t("detail.value")}</th></tr></thead>
            <tbody>
              {metrics.filter((m) => !m.twin_only).map((m) => (
                <tr key={m.key}><td>{m.display}</td><td>{m.value === null ? "–" : `${formatNumber(locale, m.value, Number.isInteger(m.value) || Math.abs(m.value) >= 100 ? 0 : 2)} ${m.unit === "1" ? "" : m.unit === "deg" ? deg : m.unit}`}</td></tr>
              ))}
            </tbody>
          </table>
        )}
        {report.data && report.data.repetitions.length > 0 && <p className="muted">{t("detail.repetitions", { n: report.data.repetitions.length, done: report.data.repetitions.filter((r) => r.complete).length })}</p>}
      </section>
      <section className="panel" aria-labelledby="plots-h">
        <h2 id="plots-h">{t("detail.plots")}</h2>
        {s.telemetry_samples === 0 && <p className="muted">{t("detail.no_telemetry")}</p>}
        <ProblemAlert error={telemetry.error} />
        {plots && (
          <div className="grid-charts">
            <figure><figcaption>{t("chart.shoulder")}</figcaption>
              <Chart title={t("chart.shoulder")} data={plots.shoulder} fmt={fmt1} yLabel={deg} xLabel="s" series={[{ label: t("chart.reference"), color: "#1a1a1a", dash: [6, 4] }, { label: t("chart.actual"), color: "#0b5cad" }]} />
            </figure>
            <figure><figcaption>{t("chart.elbow")}</figcaption>
              <Chart title={t("chart.elbow")} data={plots.elbow} fmt={fmt1} yLabel={deg} xLabel="s" series={[{ label: t("chart.reference"), color: "#1a1a1a", dash: [6, 4] }, { label: t("chart.actual"), color: "#a3262a" }]} />
            </figure>
            <figure><figcaption>{t("chart.error")}</figcaption>
              <Chart title={t("chart.error")} data={plots.error} fmt={fmt1} yLabel={deg} xLabel="s" series={[{ label: t("joint.shoulder"), color: "#0b5cad" }, { label: t("joint.elbow"), color: "#a3262a", dash: [6, 4] }]} />
            </figure>
          </div>
        )}
      </section>
      <section className="panel" aria-labelledby="replay-h">
        <h2 id="replay-h">{t("detail.replay")}</h2>
        {s.robot_id ? (
          <>
            <div className="row">
              <SelectField label={t("detail.speed")} value={speed} onValue={setSpeed} options={[{ value: "1", label: "1×" }, { value: "2", label: "2×" }, { value: "4", label: "4×" }]} />
              <button type="button" className="btn" onClick={() => void replay()} disabled={s.telemetry_samples === 0}>{t("detail.replay_button")}</button>
            </div>
            {replayNote && <p role="status">{replayNote}</p>}
            <ViewerFrame robotId={s.robot_id} title={t("detail.replay")} height={380} />
          </>
        ) : <p className="muted">{t("detail.no_robot")}</p>}
      </section>
      <section className="panel" aria-labelledby="ev-h">
        <h2 id="ev-h">{t("runner.events")}</h2>
        <ol className="event-log">
          {(events.data?.items ?? []).map((e) => (
            <li key={e.id} className={`prio-${e.priority}`}>
              <span className="ev-time">{formatTime(locale, e.at)}</span>
              <span className="ev-kind">{t(`event.kind.${e.kind}` as MessageKey)}</span>
              {e.priority !== "info" && <span className="ev-prio">{t(`prio.${e.priority}` as MessageKey)}</span>}
              <span className="ev-msg">{eventText(t, e)}</span>
            </li>
          ))}
        </ol>
      </section>
    </main>
  );
}
