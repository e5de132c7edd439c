import { useEffect, useState, type FormEvent } from "react";
import { api } from "../api/client";
import { ApiError } from "../api/problem";
import type { Assessment } from "../api/types";
import { useI18n } from "../i18n/context";
import { EMPTY_PATIENT, FIELD_PATHS, formFromPatient, patientBody, type PatientFormState } from "../lib/patientForm";
import { Link, navigate } from "../lib/router";
import { useLoad } from "../lib/useLoad";
import { formatDate, formatDeg, unitLabel } from "../lib/units";
import { CheckField, NumberField, ProblemAlert, SelectField, TextArea, TextField } from "../components/forms";

type Key = keyof PatientFormState;

export function PatientForm({ id }: { id?: string }) {
  const { t, locale } = useI18n();
  const [form, setForm] = useState<PatientFormState>(EMPTY_PATIENT);
  const [clientErrors, setClientErrors] = useState<Partial<Record<Key, string>>>({});
  const [apiError, setApiError] = useState<unknown>(null);
  const [busy, setBusy] = useState(false);
  const existing = useLoad(
    (signal) => (id ? api.get("/api/v1/patients/{patient_id}", { path: { patient_id: id }, signal }) : Promise.resolve(null)),
    [id],
  );
  const assessments = useLoad(
    (signal) => (id ? api.get("/api/v1/assessments", { query: { patient_id: id, has: "rom", limit: 20, sort: "-assessed_at" }, signal }) : Promise.resolve(null)),
    [id],
  );
  const machine = useLoad((signal) => api.get("/api/v1/designer/workspace", { query: { step_deg: 15 }, signal }), []);
  useEffect(() => {
    if (existing.data) setForm(formFromPatient(existing.data));
  }, [existing.data]);

  const set = <K extends Key>(k: K) => (v: PatientFormState[K]) => setForm((f) => ({ ...f, [k]: v }));
  const err = (k: Key): string | undefined =>
    clientErrors[k] ?? (apiError instanceof ApiError ? apiError.fieldMessage(FIELD_PATHS[k]) : undefined);

  const submit = async (e: FormEvent) => {
    e.preventDefault();
    setApiError(null);
    const { body, errors } = patientBody(form, t);
    setClientErrors(errors);
    if (!body) {
      const first = Object.keys(errors)[0];
      if (first) document.querySelector<HTMLElement>(`[data-field="${first}"] input, [data-field="${first}"] select`)?.focus();
      return;
    }
    setBusy(true);
    try {
      const saved = id
        ? await api.patch("/api/v1/patients/{patient_id}", { path: { patient_id: id }, body })
        : await api.post("/api/v1/patients", { body });
      navigate(`/patients/${saved.id}`);
    } catch (x) {
      setApiError(x);
    } finally {
      setBusy(false);
    }
  };

  const applyRom = async (a: Assessment) => {
    if (!id || !window.confirm(t("patient.apply_rom_confirm"))) return;
    try {
      await api.post("/api/v1/assessments/{assessment_id}/apply-rom", { path: { assessment_id: a.id }, body: { confirm: true } });
      existing.reload();
      assessments.reload();
    } catch (x) {
      setApiError(x);
    }
  };

  const deg = unitLabel(locale, "deg");
  const m = machine.data?.machine.range;
  const romHint = (j: "shoulder" | "elbow") =>
    m ? t("patient.rom_hint", { min: formatDeg(locale, j === "shoulder" ? m.shoulder_min_deg : m.elbow_min_deg), max: formatDeg(locale, j === "shoulder" ? m.shoulder_max_deg : m.elbow_max_deg) }) : undefined;
  const placed = Object.values(FIELD_PATHS);
  const measured = (assessments.data?.items ?? []).filter((a) => a.rom);

  return (
    <main id="main" className="screen" tabIndex={-1}>
      <h1>{id ? t("patient.edit_title") : t("patient.new_title")}</h1>
      <ProblemAlert error={existing.error} />
      <form onSubmit={(e) => void submit(e)} noValidate className="form" aria-describedby="form-help">
        <p id="form-help" className="muted">{t("form.help")}</p>
        <ProblemAlert error={apiError} placed={placed} />
        <fieldset>
          <legend>{t("patient.identity")}</legend>
          <div className="grid-3">
            <div data-field="identifier"><TextField label={t("patient.identifier")} value={form.identifier} onValue={set("identifier")} error={err("identifier")} required /></div>
            <div data-field="given_name"><TextField label={t("patient.given_name")} value={form.given_name} onValue={set("given_name")} error={err("given_name")} required /></div>
            <div data-field="family_name"><TextField label={t("patient.family_name")} value={form.family_name} onValue={set("family_name")} error={err("family_name")} required /></div>
            <div data-field="birth_date"><TextField label={t("patient.birth_date")} type="date" value={form.birth_date} onValue={set("birth_date")} error={err("birth_date")} required /></div>
            <div data-field="sex">
              <SelectField label={t("patient.sex")} value={form.sex} onValue={set("sex")} error={err("sex")}
                options={(["female", "male", "other", "unknown"] as const).map((v) => ({ value: v, label: t(`sex.${v}`) }))} />
            </div>
            <div data-field="affected_side">
              <SelectField label={t("patient.affected_side")} value={form.affected_side} onValue={set("affected_side")} error={err("affected_side")}
                options={(["left", "right", "both"] as const).map((v) => ({ value: v, label: t(`side.${v}`) }))} />
            </div>
          </div>
          <div data-field="diagnosis"><TextField label={t("patient.diagnosis")} value={form.diagnosis} onValue={set("diagnosis")} error={err("diagnosis")} /></div>
        </fieldset>
        <fieldset>
          <legend>{t("patient.anthropometrics")}</legend>
          <div className="grid-3">
            <div data-field="body_mass_kg"><NumberField label={t("patient.body_mass")} unit="kg" hint={t("form.range", { min: 20, max: 250 })} value={form.body_mass_kg} onValue={set("body_mass_kg")} error={err("body_mass_kg")} /></div>
            <div data-field="upper_arm_length_mm"><NumberField label={t("patient.upper_arm")} unit="mm" hint={t("form.range", { min: 150, max: 500 })} value={form.upper_arm_length_mm} onValue={set("upper_arm_length_mm")} error={err("upper_arm_length_mm")} /></div>
            <div data-field="forearm_length_mm"><NumberField label={t("patient.forearm")} unit="mm" hint={t("form.range", { min: 150, max: 500 })} value={form.forearm_length_mm} onValue={set("forearm_length_mm")} error={err("forearm_length_mm")} /></div>
          </div>
        </fieldset>
        <fieldset>
          <legend>{t("patient.rom")}</legend>
          <p className="muted">{t("patient.rom_help")}</p>
          <div className="grid-4">
            <div data-field="shoulder_min_deg"><NumberField label={t("patient.shoulder_min")} unit={deg} hint={romHint("shoulder")} value={form.shoulder_min_deg} onValue={set("shoulder_min_deg")} error={err("shoulder_min_deg")} /></div>
            <div data-field="shoulder_max_deg"><NumberField label={t("patient.shoulder_max")} unit={deg} hint={romHint("shoulder")} value={form.shoulder_max_deg} onValue={set("shoulder_max_deg")} error={err("shoulder_max_deg")} /></div>
            <div data-field="elbow_min_deg"><NumberField label={t("patient.elbow_min")} unit={deg} hint={romHint("elbow")} value={form.elbow_min_deg} onValue={set("elbow_min_deg")} error={err("elbow_min_deg")} /></div>
            <div data-field="elbow_max_deg"><NumberField label={t("patient.elbow_max")} unit={deg} hint={romHint("elbow")} value={form.elbow_max_deg} onValue={set("elbow_max_deg")} error={err("elbow_max_deg")} /></div>
          </div>
          <div className="grid-4"><div data-field="max_ee_speed_mm_s"><NumberField label={t("patient.max_speed")} unit="mm/s" hint={t("patient.max_speed_hint")} value={form.max_ee_speed_mm_s} onValue={set("max_ee_speed_mm_s")} error={err("max_ee_speed_mm_s")} /></div></div>
          {measured.length > 0 && (
            <div className="subpanel">
              <h3>{t("patient.rom_from_assessment")}</h3>
              <ul className="plain">
                {measured.map((a) => (
                  <li key={a.id}>
                    {formatDate(locale, a.assessed_at)}: {t("joint.shoulder")} {formatDeg(locale, a.rom?.shoulder_min_deg ?? 0)} … {formatDeg(locale, a.rom?.shoulder_max_deg ?? 0)},{" "}
                    {t("joint.elbow")} {formatDeg(locale, a.rom?.elbow_min_deg ?? 0)} … {formatDeg(locale, a.rom?.elbow_max_deg ?? 0)}{" "}
                    {a.rom_applied_at ? (
                      <span className="muted">({t("patient.rom_applied")})</span>
                    ) : (
                      <button type="button" className="btn" onClick={() => void applyRom(a)}>
                        {t("patient.apply_rom")}
                      </button>
                    )}
                  </li>
                ))}
              </ul>
            </div>
          )}
        </fieldset>
        <fieldset>
          <legend>{t("patient.consent")}</legend>
          <div data-field="consent_given"><CheckField label={t("patient.consent_given")} checked={form.consent_given} onChecked={set("consent_given")} error={err("consent_given")} /></div>
          <div className="grid-3">
            <div data-field="consent_date"><TextField label={t("patient.consent_date")} type="date" value={form.consent_date} onValue={set("consent_date")} error={err("consent_date")} /></div>
            <div data-field="consent_scope"><TextField label={t("patient.consent_scope")} value={form.consent_scope} onValue={set("consent_scope")} error={err("consent_scope")} /></div>
          </div>
        </fieldset>
        <div data-field="notes"><TextArea label={t("patient.notes")} value={form.notes} onValue={set("notes")} error={err("notes")} /></div>
        <div className="actions">
          <button className="btn btn-primary btn-large" type="submit" disabled={busy}>
            {busy ? t("common.wait") : t("common.save")}
          </button>
          <Link className="btn" to={id ? `/patients/${id}` : "/patients"}>
            {t("common.cancel")}
          </Link>
        </div>
      </form>
    </main>
  );
}
