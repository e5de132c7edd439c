// The exercise designer: draw on the sagittal plane, set timing and mode, see the feasibility
// live (debounced preview), look at it in 3D, save a version and put it into a therapy plan.
import { useEffect, useMemo, useRef, useState } from "react";
import { api } from "../api/client";
import { ApiError } from "../api/problem";
import type { ControllerName, ExerciseMode, PreviewResult, Violation, Workspace } from "../api/types";
import { useI18n } from "../i18n/context";
import type { MessageKey } from "../i18n";
import { DesignerCanvas } from "../designer/Canvas";
import { NumInput, ShapeFields } from "../designer/ShapeFields";
import { explainViolation, groupTimes, groupViolations, noteText } from "../lib/feasibility";
import { patientName, useLookups } from "../lib/lookups";
import { navigate, Link } from "../lib/router";
import { DEFAULT_TIMING, rangeCentre, defaultShape, pathToShape, SHAPE_KINDS, timingFromSpec, toSpec, type Shape, type ShapeKind, type TimingForm } from "../lib/shapes";
import { useDebounced, useLoad } from "../lib/useLoad";
import { formatNumber, formatSeconds, formatDuration } from "../lib/units";
import { CheckField, ProblemAlert, SelectField, TextArea, TextField } from "../components/forms";
import { ViewerFrame } from "../components/ViewerFrame";

/** Where a new shape goes: the middle of the patient's range (or the robot's). */
function centreOf(w: Workspace): [number, number] {
  const c = rangeCentre(w.upper_arm_mm, w.forearm_mm, (w.patient ?? w.machine).range);
  return [c[0], c[1]];
}

const MODES: ExerciseMode[] = ["passive", "active-constrained", "active-assistive"];
const CONTROLLERS: ControllerName[] = ["paper-fuzzy", "fuzzy-pd", "pid", "gpc"];

function Feasibility({ preview, error, busy, selected, onSelect }: { preview: PreviewResult | null; error: unknown; busy: boolean; selected: number | null; onSelect: (k: number | null) => void }) {
  const { t, locale } = useI18n();
  const specError = error instanceof ApiError && error.status === 422;
  const groups = preview ? groupViolations(preview.violations) : [];
  return (
    <section className="panel feasibility" aria-labelledby="feas-h" aria-live="polite" data-testid="feasibility">
      <h2 id="feas-h">{t("designer.feasibility")}</h2>
      {busy && <p className="muted" role="status">{t("designer.checking")}</p>}
      {specError && (
        <div className="verdict verdict-bad" role="alert">
          <strong>{t("designer.invalid")}</strong>
          <ul>{Object.values((error as ApiError).fields).concat((error as ApiError).detail ?? []).filter((v, i, a) => a.indexOf(v) === i).map((m, i) => <li key={i}>{m}</li>)}</ul>
        </div>
      )}
      {error !== null && !specError && <ProblemAlert error={error} />}
      {preview && !specError && (
        <>
          {preview.feasible ? (
            <p className="verdict verdict-ok" data-testid="verdict">
              <span aria-hidden="true">✔ </span>
              {t("designer.feasible")}
            </p>
          ) : (
            <p className="verdict verdict-bad" data-testid="verdict">
              <span aria-hidden="true">✖ </span>
              {t("designer.not_feasible", { n: groups.length })}
            </p>
          )}
          <p className="muted">
            {t("designer.duration", { d: formatDuration(preview.duration_s) })} · {t("designer.speed_cap", { v: formatNumber(locale, preview.max_ee_speed_mm_s, 0) })}
            {preview.patient_range ? ` · ${t("designer.checked_patient")}` : ` · ${t("designer.checked_robot")}`}
          </p>
          {groups.length > 0 && (
            <ol className="violations" data-testid="violations">
              {groups.map((g, k) => {
                const v = preview.violations[g.worst] as Violation;
                return (
                  <li key={k} className={selected === k ? "selected" : ""}>
                    <button type="button" className="linklike" onClick={() => onSelect(selected === k ? null : k)} aria-pressed={selected === k}>
                      <span className="vio-num" aria-hidden="true">{k + 1}</span>
                      <span className="vio-kind">{t(`feas.kind.${v.kind}` as MessageKey)}</span>
                    </button>
                    <p className="vio-text">{explainViolation(t, locale, v)}</p>
                    {g.members.length > 1 && (
                      <p className="vio-when">{t("feas.every_time", { n: g.members.length, times: groupTimes(locale, preview.violations, g, (n) => t("feas.and_more", { n })) })}</p>
                    )}
                    <p className="vio-fix muted">{t(`feas.fix.${v.kind}` as MessageKey)}</p>
                  </li>
                );
              })}
            </ol>
          )}
          {preview.notes.length > 0 && <ul className="muted">{preview.notes.map((n, i) => <li key={i}>{noteText(t, locale, n)}</li>)}</ul>}
          <p className="muted small">{t("designer.checked", { n: preview.samples_checked, hz: formatNumber(locale, preview.check_rate_hz, 0), s: formatSeconds(locale, preview.duration_s) })}</p>
        </>
      )}
    </section>
  );
}

export function Designer({ patientId: initialPatient, exerciseId }: { patientId: string | null; exerciseId: string | null }) {
  const { t, locale } = useI18n();
  const look = useLookups();
  const [patientId, setPatientId] = useState<string>(initialPatient ?? "");
  const [shape, setShape] = useState<Shape | null>(null);
  const [timing, setTiming] = useState<TimingForm>(DEFAULT_TIMING);
  const [mode, setMode] = useState<ExerciseMode>("passive");
  const [controller, setController] = useState<ControllerName>("fuzzy-pd");
  const [name, setName] = useState("");
  const [description, setDescription] = useState("");
  const [selected, setSelected] = useState<number | null>(null);
  const [robotId, setRobotId] = useState<string>("");
  const [saveError, setSaveError] = useState<unknown>(null);
  const [saved, setSaved] = useState<string | null>(null);
  const [addToPlan, setAddToPlan] = useState(false);
  const [planId, setPlanId] = useState<string>("new");
  const [perWeek, setPerWeek] = useState(3);
  const [viewerNote, setViewerNote] = useState<string | null>(null);

  const workspace = useLoad<Workspace>((signal) => api.get("/api/v1/designer/workspace", { query: { patient_id: patientId || null }, signal }), [patientId]);
  const existing = useLoad((signal) => (exerciseId ? api.get("/api/v1/exercises/{exercise_id}", { path: { exercise_id: exerciseId }, signal }) : Promise.resolve(null)), [exerciseId]);
  const plans = useLoad((signal) => (patientId ? api.get("/api/v1/plans", { query: { patient_id: patientId, status: "active", limit: 50 }, signal }) : Promise.resolve(null)), [patientId]);

  // a first shape: the stored exercise's, or a circle in the middle of the reachable region
  useEffect(() => {
    if (existing.data) {
      const v = existing.data.current;
      const s = pathToShape(v.spec.path);
      setShape(s ?? defaultShape("circle", [450, -250]));
      setTiming(timingFromSpec(v.spec));
      setMode(v.mode);
      setController(v.controller);
      setName(existing.data.name);
      setDescription(v.description);
    }
  }, [existing.data]);
  useEffect(() => {
    if (shape || exerciseId || !workspace.data) return;
    setShape(defaultShape("circle", centreOf(workspace.data), 60));
  }, [workspace.data, shape, exerciseId]);
  useEffect(() => {
    if (!robotId && look.robotList[0]) setRobotId(look.robotList[0].id);
  }, [look.robotList, robotId]);

  const spec = useMemo(() => (shape ? toSpec(shape, timing, name) : null), [shape, timing, name]);
  const debounced = useDebounced(spec, 350);
  const [preview, setPreview] = useState<PreviewResult | null>(null);
  const [previewError, setPreviewError] = useState<unknown>(null);
  const [busy, setBusy] = useState(false);
  const ctl = useRef<AbortController | null>(null);
  useEffect(() => {
    if (!debounced) return;
    ctl.current?.abort();
    const c = new AbortController();
    ctl.current = c;
    setBusy(true);
    api
      .post("/api/v1/exercises/preview", { body: { spec: debounced, patient_id: patientId || null, max_points: 600 }, signal: c.signal })
      .then((r) => {
        setPreview(r);
        setPreviewError(null);
        setSelected(null);
      })
      .catch((e: unknown) => {
        if (e instanceof DOMException && e.name === "AbortError") return;
        setPreviewError(e);
        setPreview(null);
      })
      .finally(() => {
        if (!c.signal.aborted) setBusy(false);
      });
    return () => c.abort();
  }, [debounced, patientId]);

  const changeKind = (k: ShapeKind) => {
    setShape(defaultShape(k, workspace.data ? centreOf(workspace.data) : [450, -250], k === "circle" ? 60 : 80));
  };

  const show3d = async () => {
    if (!robotId || !spec) return;
    setViewerNote(null);
    try {
      const r = await api.post("/api/v1/robots/{robot_id}/viewer/preview", {
        path: { robot_id: robotId },
        body: { spec, patient_id: patientId || null, max_points: 500, autoplay: true },
      });
      setViewerNote(r.feasible ? t("designer.viewer_loaded") : t("designer.viewer_loaded_bad", { n: r.violations }));
    } catch (e) {
      setViewerNote(e instanceof ApiError ? (e.detail ?? e.message) : t("error.generic"));
    }
  };

  const save = async () => {
    setSaveError(null);
    setSaved(null);
    if (!spec) return;
    if (!name.trim()) {
      setSaveError(new ApiError(422, { title: "", status: 422, detail: null, field: "body.name", errors: [{ loc: "body.name", message: t("form.required"), type: "missing" }] }));
      return;
    }
    try {
      const body = { name: name.trim(), description, spec, mode, controller };
      const ex = exerciseId
        ? await api.patch("/api/v1/exercises/{exercise_id}", { path: { exercise_id: exerciseId }, body })
        : await api.post("/api/v1/exercises", { body });
      if (addToPlan && patientId) {
        if (planId === "new") {
          const start = new Date();
          const end = new Date(start.getTime() + 28 * 86400e3);
          const iso = (d: Date) => d.toISOString().slice(0, 10);
          await api.post("/api/v1/plans", {
            body: { patient_id: patientId, name: t("plan.default_name", { name: ex.name }), start_date: iso(start), end_date: iso(end), items: [{ exercise_id: ex.id, sessions_per_week: perWeek }] },
          });
        } else {
          const plan = (plans.data?.items ?? []).find((p) => p.id === planId);
          if (plan) {
            const items = plan.items.filter((i) => i.exercise_id !== ex.id).map((i) => ({ exercise_id: i.exercise_id, sessions_per_week: i.sessions_per_week, notes: i.notes }));
            items.push({ exercise_id: ex.id, sessions_per_week: perWeek, notes: "" });
            await api.patch("/api/v1/plans/{plan_id}", { path: { plan_id: plan.id }, body: { items } });
          }
        }
      }
      setSaved(t("designer.saved", { name: ex.name, v: ex.current_version }));
      if (!exerciseId) navigate(`/designer?exercise=${ex.id}${patientId ? `&patient=${patientId}` : ""}`, { replace: true });
      else existing.reload();
    } catch (e) {
      setSaveError(e);
    }
  };

  const saveErr = (f: string) => (saveError instanceof ApiError ? saveError.fieldMessage(f) : undefined);
  const patientOptions = [{ value: "", label: t("designer.no_patient") }, ...look.patientList.map((p) => ({ value: p.id, label: patientName(p) }))];
  const rom = workspace.data?.patient?.range;

  return (
    <main id="main" className="screen designer" tabIndex={-1}>
      <div className="title-row">
        <h1>{exerciseId ? t("designer.edit_title", { name: existing.data?.name ?? "" }) : t("designer.title")}</h1>
        <Link className="btn" to="/exercises">{t("exercises.back")}</Link>
      </div>
      <div className="designer-top">
        <SelectField label={t("designer.patient")} hint={t("designer.patient_hint")} value={patientId} onValue={setPatientId} options={patientOptions} data-testid="designer-patient" />
        {rom && (
          <p className="muted rom-line">
            {t("designer.rom_line", {
              s0: formatNumber(locale, rom.shoulder_min_deg), s1: formatNumber(locale, rom.shoulder_max_deg),
              e0: formatNumber(locale, rom.elbow_min_deg), e1: formatNumber(locale, rom.elbow_max_deg),
            })}
          </p>
        )}
      </div>
      <fieldset className="tools">
        <legend>{t("designer.shape")}</legend>
        {SHAPE_KINDS.map((k) => (
          <label key={k} className={`tool${shape?.kind === k ? " active" : ""}`}>
            <input type="radio" name="shape-kind" value={k} checked={shape?.kind === k} onChange={() => changeKind(k)} />
            {t(`shape.${k}` as MessageKey)}
          </label>
        ))}
      </fieldset>
      <div className="designer-grid">
        <section className="panel canvas-panel" aria-labelledby="canvas-h">
          <h2 id="canvas-h" className="sr-only">{t("designer.canvas_label")}</h2>
          <p id="canvas-help" className="muted small">{t(`designer.help.${shape?.kind ?? "circle"}` as MessageKey)}</p>
          <ProblemAlert error={workspace.error} />
          {shape && <DesignerCanvas workspace={workspace.data} shape={shape} onShape={setShape} preview={preview} selected={selected} />}
          <ul className="legend" aria-label={t("designer.legend")}>
            <li><span className="swatch sw-machine" aria-hidden="true" /> {t("designer.legend_machine")}</li>
            <li><span className="swatch sw-rom" aria-hidden="true" /> {t("designer.legend_rom")}</li>
            <li><span className="swatch sw-ok" aria-hidden="true" /> {t("designer.legend_ok")}</li>
            <li><span className="swatch sw-bad" aria-hidden="true" /> {t("designer.legend_bad")}</li>
          </ul>
        </section>
        <div className="side">
          <section className="panel" aria-labelledby="params-h">
            <h2 id="params-h">{t("designer.parameters")}</h2>
            {shape && <ShapeFields shape={shape} onShape={setShape} />}
          </section>
          <Feasibility preview={preview} error={previewError} busy={busy} selected={selected} onSelect={setSelected} />
        </div>
      </div>
      <div className="designer-grid">
        <section className="panel" aria-labelledby="timing-h">
          <h2 id="timing-h">{t("designer.timing")}</h2>
          <div className="grid-3">
            <NumInput label={t("exercise.speed")} unit="mm/s" value={timing.speedMmS} min={1} max={1000} onNumber={(v) => setTiming({ ...timing, speedMmS: v })} testId="speed" />
            <NumInput label={t("exercise.repetitions")} value={timing.repetitions} min={1} max={1000} onNumber={(v) => setTiming({ ...timing, repetitions: Math.round(v) })} testId="repetitions" />
            <NumInput label={t("exercise.rest")} unit="s" value={timing.restS} digits={1} min={0} max={3600} onNumber={(v) => setTiming({ ...timing, restS: v })} />
          </div>
          <CheckField label={t("exercise.return_to_start")} checked={timing.returnToStart} onChecked={(v) => setTiming({ ...timing, returnToStart: v })} />
          <div className="grid-3">
            <SelectField label={t("exercise.mode")} hint={t(`mode.${mode}.hint` as MessageKey)} value={mode} onValue={setMode} options={MODES.map((m) => ({ value: m, label: t(`mode.${m}` as MessageKey) }))} />
            <SelectField label={t("exercise.controller")} value={controller} onValue={setController} options={CONTROLLERS.map((c) => ({ value: c, label: t(`controller.${c}` as MessageKey) }))} />
          </div>
        </section>
        <section className="panel" aria-labelledby="view3d-h">
          <h2 id="view3d-h">{t("designer.view3d")}</h2>
          <div className="row">
            <SelectField label={t("common.robot")} value={robotId} onValue={setRobotId} options={look.robotList.map((r) => ({ value: r.id, label: r.name || r.serial }))} />
            <button type="button" className="btn" onClick={() => void show3d()} disabled={!robotId || !spec}>{t("designer.show3d")}</button>
          </div>
          {viewerNote && <p role="status">{viewerNote}</p>}
          <ViewerFrame robotId={robotId || null} title={t("designer.view3d")} height={300} />
        </section>
      </div>
      <section className="panel" aria-labelledby="save-h">
        <h2 id="save-h">{t("designer.save_title")}</h2>
        <ProblemAlert error={saveError} placed={["name", "description"]} />
        <div className="grid-2">
          <TextField label={t("exercise.name")} value={name} onValue={setName} error={saveErr("name")} required data-testid="exercise-name" />
          <TextArea label={t("exercise.description")} value={description} onValue={setDescription} error={saveErr("description")} />
        </div>
        {patientId && (
          <div className="subpanel">
            <CheckField label={t("designer.add_to_plan")} checked={addToPlan} onChecked={setAddToPlan} />
            {addToPlan && (
              <div className="grid-3">
                <SelectField label={t("designer.plan")} value={planId} onValue={setPlanId}
                  options={[{ value: "new", label: t("designer.new_plan") }, ...(plans.data?.items ?? []).map((p) => ({ value: p.id, label: p.name }))]} />
                <NumInput label={t("plan.sessions_per_week")} value={perWeek} min={1} max={14} onNumber={(v) => setPerWeek(Math.round(v))} />
              </div>
            )}
          </div>
        )}
        {preview && !preview.feasible && <p className="alert alert-warn">{t("designer.save_infeasible")}</p>}
        <div className="actions">
          <button type="button" className="btn btn-primary btn-large" onClick={() => void save()} data-testid="save-exercise">
            {exerciseId ? t("designer.save_version") : t("designer.save_new")}
          </button>
          {exerciseId && (
            <Link className="btn btn-large" to={`/run?exercise=${exerciseId}${patientId ? `&patient=${patientId}` : ""}`} data-testid="run-exercise">
              {t("designer.run_now")}
            </Link>
          )}
        </div>
        {saved && <p className="alert alert-ok" role="status">{saved}</p>}
      </section>
    </main>
  );
}
