import { useMemo, useState, type FormEvent } from "react";
import { api } from "../api/client";
import { ApiError } from "../api/problem";
import type { Assessment, Patient, Session } from "../api/types";
import { useI18n } from "../i18n/context";
import type { MessageKey } from "../i18n";
import { Link } from "../lib/router";
import { useLoad } from "../lib/useLoad";
import { formatDate, formatDateTime, formatDeg, formatKg, formatMm, formatNumber, formatDuration } from "../lib/units";
import { useLookups } from "../lib/lookups";
import { Chart } from "../components/Chart";
import { NumberField, ProblemAlert, SelectField, TextArea } from "../components/forms";
import { SessionBadge } from "../components/RobotBadge";
import { parseLocaleNumber } from "../lib/units";

const ASHWORTH = ["", "0", "1", "1+", "2", "3", "4"] as const;
type Grade = (typeof ASHWORTH)[number];
/** Modified Ashworth grades on a numeric axis (1+ between 1 and 2). */
export function ashworthValue(g: string | null | undefined): number | null {
  if (!g) return null;
  if (g === "1+") return 1.5;
  const n = Number(g);
  return Number.isFinite(n) ? n : null;
}

function age(birth: string, now = new Date()): number {
  const b = new Date(birth);
  let a = now.getFullYear() - b.getFullYear();
  if (now.getMonth() < b.getMonth() || (now.getMonth() === b.getMonth() && now.getDate() < b.getDate())) a--;
  return a;
}

function AssessmentForm({ patient, onSaved }: { patient: Patient; onSaved: () => void }) {
  const { t } = useI18n();
  const [fma, setFma] = useState("");
  const [ash, setAsh] = useState<{ shoulder: Grade; elbow: Grade; wrist: Grade }>({ shoulder: "", elbow: "", wrist: "" });
  const [painBefore, setPainBefore] = useState("");
  const [painAfter, setPainAfter] = useState("");
  const [notes, setNotes] = useState("");
  const [errors, setErrors] = useState<Record<string, string>>({});
  const [apiError, setApiError] = useState<unknown>(null);
  const [busy, setBusy] = useState(false);
  const int = (s: string, lo: number, hi: number, key: string, out: Record<string, string>): number | null => {
    if (!s.trim()) return null;
    const v = parseLocaleNumber(s);
    if (!Number.isInteger(v) || v < lo || v > hi) {
      out[key] = t("form.int_range", { min: lo, max: hi });
      return null;
    }
    return v;
  };
  const submit = async (e: FormEvent) => {
    e.preventDefault();
    const errs: Record<string, string> = {};
    const total = int(fma, 0, 66, "fma_ue.total", errs);
    const before = int(painBefore, 0, 10, "pain.before", errs);
    const after = int(painAfter, 0, 10, "pain.after", errs);
    setErrors(errs);
    if (Object.keys(errs).length) return;
    const hasAsh = ash.shoulder || ash.elbow || ash.wrist;
    if (total === null && !hasAsh && before === null && after === null && !notes.trim()) {
      setErrors({ "": t("assessment.empty") });
      return;
    }
    setBusy(true);
    setApiError(null);
    try {
      await api.post("/api/v1/assessments", {
        body: {
          patient_id: patient.id,
          fma_ue: total === null ? null : { total },
          ashworth: hasAsh ? { shoulder: ash.shoulder || null, elbow: ash.elbow || null, wrist: ash.wrist || null } : null,
          pain: before === null && after === null ? null : { before, after },
          notes,
        },
      });
      setFma("");
      setAsh({ shoulder: "", elbow: "", wrist: "" });
      setPainBefore("");
      setPainAfter("");
      setNotes("");
      onSaved();
    } catch (x) {
      setApiError(x);
    } finally {
      setBusy(false);
    }
  };
  const err = (k: string) => errors[k] ?? (apiError instanceof ApiError ? apiError.fieldMessage(k) : undefined);
  const grade = (j: "shoulder" | "elbow" | "wrist") => (
    <SelectField
      label={t(`assessment.ashworth_${j}` as MessageKey)}
      value={ash[j]}
      onValue={(v) => setAsh((a) => ({ ...a, [j]: v }))}
      error={err(`ashworth.${j}`)}
      options={ASHWORTH.map((g) => ({ value: g, label: g === "" ? t("common.not_assessed") : g }))}
    />
  );
  return (
    <form className="subpanel form" onSubmit={(e) => void submit(e)} noValidate>
      <h3>{t("assessment.new")}</h3>
      {errors[""] && <p className="alert alert-error" role="alert">{errors[""]}</p>}
      <ProblemAlert error={apiError} placed={["fma_ue.total", "pain.before", "pain.after", "ashworth.shoulder", "ashworth.elbow", "ashworth.wrist"]} />
      <div className="grid-4">
        <NumberField label={t("assessment.fma")} hint={t("form.int_range", { min: 0, max: 66 })} value={fma} onValue={setFma} error={err("fma_ue.total")} />
        <NumberField label={t("assessment.pain_before")} hint={t("pain.scale")} value={painBefore} onValue={setPainBefore} error={err("pain.before")} />
        <NumberField label={t("assessment.pain_after")} hint={t("pain.scale")} value={painAfter} onValue={setPainAfter} error={err("pain.after")} />
      </div>
      <div className="grid-3">
        {grade("shoulder")}
        {grade("elbow")}
        {grade("wrist")}
      </div>
      <TextArea label={t("common.notes")} value={notes} onValue={setNotes} />
      <button className="btn btn-primary" type="submit" disabled={busy}>
        {t("assessment.save")}
      </button>
    </form>
  );
}

function Trends({ assessments, sessions }: { assessments: Assessment[]; sessions: Session[] }) {
  const { t, locale } = useI18n();
  const fmt = (v: number) => formatNumber(locale, v, Number.isInteger(v) ? 0 : 1);
  const fmtX = (v: number) => formatDate(locale, new Date(v * 1000).toISOString());
  const a = [...assessments].sort((x, y) => Date.parse(x.assessed_at) - Date.parse(y.assessed_at));
  const ax = a.map((x) => Date.parse(x.assessed_at) / 1000);
  const fma = useMemo(() => [ax, a.map((x) => x.fma_ue?.total ?? null)] as [number[], (number | null)[]], [assessments]); // eslint-disable-line react-hooks/exhaustive-deps
  const ashworth = useMemo(
    () => [ax, a.map((x) => ashworthValue(x.ashworth?.shoulder)), a.map((x) => ashworthValue(x.ashworth?.elbow))] as [number[], (number | null)[], (number | null)[]],
    [assessments], // eslint-disable-line react-hooks/exhaustive-deps
  );
  const pain = useMemo(() => {
    const rows: Array<[number, number | null, number | null]> = [];
    for (const x of a) if (x.pain) rows.push([Date.parse(x.assessed_at) / 1000, x.pain.before ?? null, x.pain.after ?? null]);
    for (const s of sessions) if (s.pain_before !== null || s.pain_after !== null) rows.push([Date.parse(s.started_at ?? s.scheduled_at) / 1000, s.pain_before, s.pain_after]);
    rows.sort((p, q) => p[0] - q[0]);
    return [rows.map((r) => r[0]), rows.map((r) => r[1]), rows.map((r) => r[2])] as [number[], (number | null)[], (number | null)[]];
  }, [assessments, sessions]); // eslint-disable-line react-hooks/exhaustive-deps
  if (a.length === 0 && pain[0].length === 0) return <p>{t("patient.no_trends")}</p>;
  return (
    <div className="grid-charts">
      <figure>
        <figcaption>{t("trend.fma")}</figcaption>
        <Chart title={t("trend.fma")} time fmt={fmt} fmtX={fmtX} xLabel={t("common.date")} yRange={[0, 66]} series={[{ label: t("assessment.fma"), color: "#0b5cad", points: true }]} data={fma} height={180} />
      </figure>
      <figure>
        <figcaption>{t("trend.pain")}</figcaption>
        <Chart title={t("trend.pain")} time fmt={fmt} fmtX={fmtX} xLabel={t("common.date")} yRange={[0, 10]} height={180} data={pain}
          series={[{ label: t("assessment.pain_before"), color: "#8a4b00", points: true }, { label: t("assessment.pain_after"), color: "#5b2a86", dash: [6, 4], points: true }]} />
      </figure>
      <figure>
        <figcaption>{t("trend.ashworth")}</figcaption>
        <Chart title={t("trend.ashworth")} time fmt={fmt} fmtX={fmtX} xLabel={t("common.date")} yRange={[0, 4]} height={180} data={ashworth}
          series={[{ label: t("joint.shoulder"), color: "#0b5cad", points: true }, { label: t("joint.elbow"), color: "#a3262a", dash: [6, 4], points: true }]} />
      </figure>
    </div>
  );
}

function Notes({ patient, onSaved }: { patient: Patient; onSaved: (p: Patient) => void }) {
  const { t } = useI18n();
  const [notes, setNotes] = useState(patient.notes);
  const [saved, setSaved] = useState(false);
  const [error, setError] = useState<unknown>(null);
  const save = async (e: FormEvent) => {
    e.preventDefault();
    setError(null);
    try {
      onSaved(await api.patch("/api/v1/patients/{patient_id}", { path: { patient_id: patient.id }, body: { notes } }));
      setSaved(true);
    } catch (x) {
      setError(x);
    }
  };
  return (
    <form onSubmit={(e) => void save(e)} className="form">
      <ProblemAlert error={error} />
      <TextArea label={t("patient.notes")} value={notes} onValue={(v) => { setNotes(v); setSaved(false); }} rows={4} />
      <button className="btn" type="submit">{t("common.save")}</button>
      {saved && <span role="status" className="ok-text"> {t("common.saved")}</span>}
    </form>
  );
}

export function PatientPage({ id }: { id: string }) {
  const { t, locale } = useI18n();
  const look = useLookups();
  const patient = useLoad((signal) => api.get("/api/v1/patients/{patient_id}", { path: { patient_id: id }, signal }), [id]);
  const sessions = useLoad((signal) => api.get("/api/v1/sessions", { query: { patient_id: id, sort: "-scheduled_at", limit: 100 }, signal }), [id]);
  const assessments = useLoad((signal) => api.get("/api/v1/assessments", { query: { patient_id: id, sort: "-assessed_at", limit: 200 }, signal }), [id]);
  const plans = useLoad((signal) => api.get("/api/v1/plans", { query: { patient_id: id, limit: 50 }, signal }), [id]);
  const p = patient.data;
  if (patient.error) {
    return (
      <main id="main" className="screen" tabIndex={-1}>
        <h1>{t("patient.title")}</h1>
        <ProblemAlert error={patient.error} />
        <Link to="/patients">{t("patients.back")}</Link>
      </main>
    );
  }
  if (!p) return <main id="main" className="screen"><p role="status">{t("common.loading")}</p></main>;
  const sess = sessions.data?.items ?? [];
  const ass = assessments.data?.items ?? [];
  return (
    <main id="main" className="screen" tabIndex={-1}>
      <div className="title-row">
        <h1>
          {p.family_name} {p.given_name} <span className="muted">({p.identifier})</span>
        </h1>
        <div className="actions">
          <Link className="btn btn-primary" to={`/run?patient=${p.id}`}>{t("patient.start_session")}</Link>
          <Link className="btn" to={`/designer?patient=${p.id}`}>{t("patient.design")}</Link>
          <Link className="btn" to={`/patients/${p.id}/edit`}>{t("common.edit")}</Link>
        </div>
      </div>
      {!p.consent.given && <p className="alert alert-warn" role="alert">{t("patient.no_consent_warning")}</p>}
      {p.archived_at && <p className="alert alert-warn">{t("patient.archived_on", { when: formatDate(locale, p.archived_at) })}</p>}
      <section className="panel summary" aria-label={t("patient.summary")}>
        <dl className="facts">
          <div><dt>{t("patient.age")}</dt><dd>{t("patient.years", { n: age(p.birth_date) })} ({formatDate(locale, p.birth_date)})</dd></div>
          <div><dt>{t("patient.affected_side")}</dt><dd>{t(`side.${p.affected_side}` as MessageKey)}</dd></div>
          <div><dt>{t("patient.diagnosis")}</dt><dd>{p.diagnosis || "–"}</dd></div>
          <div><dt>{t("patient.body_mass")}</dt><dd>{formatKg(locale, p.body_mass_kg)}</dd></div>
          <div><dt>{t("patient.arm")}</dt><dd>{formatMm(locale, p.upper_arm_length_mm)} / {formatMm(locale, p.forearm_length_mm)}</dd></div>
          <div><dt>{t("patient.rom_shoulder")}</dt><dd data-testid="rom-shoulder">{formatDeg(locale, p.rom.shoulder_min_deg)} … {formatDeg(locale, p.rom.shoulder_max_deg)}</dd></div>
          <div><dt>{t("patient.rom_elbow")}</dt><dd>{formatDeg(locale, p.rom.elbow_min_deg)} … {formatDeg(locale, p.rom.elbow_max_deg)}</dd></div>
          <div><dt>{t("patient.max_speed")}</dt><dd>{formatNumber(locale, p.max_ee_speed_mm_s, 0)} mm/s</dd></div>
          <div><dt>{t("patient.consent")}</dt><dd>{p.consent.given ? t("patient.consent_yes", { date: p.consent.date ? formatDate(locale, p.consent.date) : "–" }) : t("common.no")}</dd></div>
        </dl>
        <p className="report-links">
          <strong>{t("reports.progress")}:</strong>{" "}
          <a href={`/api/v1/patients/${p.id}/report.pdf`} download>{t("reports.pdf")}</a> ·{" "}
          <a href={`/api/v1/patients/${p.id}/report.html`} target="_blank" rel="noopener">{t("reports.html")}</a> ·{" "}
          <a href={`/api/v1/patients/${p.id}/fhir`} download={`patient-${p.identifier}-fhir.json`}>{t("reports.fhir")}</a>
        </p>
      </section>
      <section className="panel" aria-labelledby="sess-h">
        <h2 id="sess-h">{t("patient.sessions")}</h2>
        <ProblemAlert error={sessions.error} />
        {sess.length === 0 ? <p>{t("patient.no_sessions")}</p> : (
          <table className="table">
            <thead><tr>
              <th scope="col">{t("common.date")}</th><th scope="col">{t("common.exercise")}</th><th scope="col">{t("common.status")}</th>
              <th scope="col">{t("session.duration")}</th><th scope="col">{t("session.pain")}</th><th scope="col"><span className="sr-only">{t("common.actions")}</span></th>
            </tr></thead>
            <tbody>
              {sess.map((s) => (
                <tr key={s.id}>
                  <td>{formatDateTime(locale, s.started_at ?? s.scheduled_at)}</td>
                  <td>{look.exercises.get(s.exercise_id)?.name ?? "…"} <span className="muted">v{s.exercise_version}</span></td>
                  <td><SessionBadge status={s.status} /></td>
                  <td>{s.duration_s !== null ? formatDuration(s.duration_s) : "–"}</td>
                  <td>{s.pain_before ?? "–"} → {s.pain_after ?? "–"}</td>
                  <td>{s.status === "planned" ? <Link className="btn" to={`/run?session=${s.id}`}>{t("dashboard.run")}</Link> : <Link className="btn" to={`/sessions/${s.id}`}>{t("dashboard.open")}</Link>}</td>
                </tr>
              ))}
            </tbody>
          </table>
        )}
      </section>
      <section className="panel" aria-labelledby="trend-h">
        <h2 id="trend-h">{t("patient.trends")}</h2>
        <Trends assessments={ass} sessions={sess} />
      </section>
      <section className="panel" aria-labelledby="ass-h">
        <h2 id="ass-h">{t("patient.assessments")}</h2>
        <ProblemAlert error={assessments.error} />
        {ass.length > 0 && (
          <table className="table">
            <thead><tr>
              <th scope="col">{t("common.date")}</th><th scope="col">{t("assessment.fma")}</th><th scope="col">{t("assessment.ashworth")}</th>
              <th scope="col">{t("assessment.pain")}</th><th scope="col">{t("assessment.rom")}</th><th scope="col">{t("common.notes")}</th>
            </tr></thead>
            <tbody>
              {ass.map((a) => (
                <tr key={a.id}>
                  <td>{formatDate(locale, a.assessed_at)}</td>
                  <td>{a.fma_ue?.total ?? "–"}</td>
                  <td>{a.ashworth ? `${t("joint.shoulder")} ${a.ashworth.shoulder ?? "–"}, ${t("joint.elbow")} ${a.ashworth.elbow ?? "–"}, ${t("joint.wrist")} ${a.ashworth.wrist ?? "–"}` : "–"}</td>
                  <td>{a.pain ? `${a.pain.before ?? "–"} → ${a.pain.after ?? "–"}` : "–"}</td>
                  <td>{a.rom ? `${formatDeg(locale, a.rom.shoulder_min_deg)}…${formatDeg(locale, a.rom.shoulder_max_deg)} / ${formatDeg(locale, a.rom.elbow_min_deg)}…${formatDeg(locale, a.rom.elbow_max_deg)}` : "–"}</td>
                  <td>{a.notes}</td>
                </tr>
              ))}
            </tbody>
          </table>
        )}
        <AssessmentForm patient={p} onSaved={assessments.reload} />
      </section>
      <section className="panel" aria-labelledby="plan-h">
        <h2 id="plan-h">{t("patient.plans")}</h2>
        {(plans.data?.items ?? []).length === 0 ? <p>{t("patient.no_plans")}</p> : (
          <ul className="plain">
            {(plans.data?.items ?? []).map((pl) => (
              <li key={pl.id}>
                <strong>{pl.name}</strong> ({t(`plan.status.${pl.status}` as MessageKey)}), {formatDate(locale, pl.start_date)} – {formatDate(locale, pl.end_date)}
                <ul>
                  {pl.items.map((it) => (
                    <li key={it.id}>{look.exercises.get(it.exercise_id)?.name ?? "…"}: {t("plan.per_week", { n: it.sessions_per_week })}</li>
                  ))}
                </ul>
              </li>
            ))}
          </ul>
        )}
      </section>
      <section className="panel" aria-labelledby="notes-h">
        <h2 id="notes-h">{t("patient.notes")}</h2>
        <Notes patient={p} onSaved={patient.set} />
      </section>
    </main>
  );
}
