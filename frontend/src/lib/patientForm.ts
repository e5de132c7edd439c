// The patient form: text state <-> the API body, and the checks made before sending (the
// server checks everything again and its 422s land on the same field names).
import type { Patient, PatientCreate } from "../api/types";
import type { MessageKey, Vars } from "../i18n";
import { parseLocaleNumber } from "./units";

export interface PatientFormState {
  identifier: string;
  given_name: string;
  family_name: string;
  birth_date: string;
  sex: PatientCreate["sex"];
  affected_side: PatientCreate["affected_side"];
  diagnosis: string;
  body_mass_kg: string;
  upper_arm_length_mm: string;
  forearm_length_mm: string;
  shoulder_min_deg: string;
  shoulder_max_deg: string;
  elbow_min_deg: string;
  elbow_max_deg: string;
  max_ee_speed_mm_s: string;
  consent_given: boolean;
  consent_date: string;
  consent_scope: string;
  notes: string;
}

export const EMPTY_PATIENT: PatientFormState = {
  identifier: "",
  given_name: "",
  family_name: "",
  birth_date: "",
  sex: "unknown",
  affected_side: "right",
  diagnosis: "",
  body_mass_kg: "",
  upper_arm_length_mm: "",
  forearm_length_mm: "",
  shoulder_min_deg: "-90",
  shoulder_max_deg: "30",
  elbow_min_deg: "10",
  elbow_max_deg: "120",
  max_ee_speed_mm_s: "80",
  consent_given: false,
  consent_date: "",
  consent_scope: "",
  notes: "",
};

/** The form's field -> the API's field path (server errors arrive under these). */
export const FIELD_PATHS: Record<keyof PatientFormState, string> = {
  identifier: "identifier",
  given_name: "given_name",
  family_name: "family_name",
  birth_date: "birth_date",
  sex: "sex",
  affected_side: "affected_side",
  diagnosis: "diagnosis",
  body_mass_kg: "body_mass_kg",
  upper_arm_length_mm: "upper_arm_length_mm",
  forearm_length_mm: "forearm_length_mm",
  shoulder_min_deg: "rom.shoulder_min_deg",
  shoulder_max_deg: "rom.shoulder_max_deg",
  elbow_min_deg: "rom.elbow_min_deg",
  elbow_max_deg: "rom.elbow_max_deg",
  max_ee_speed_mm_s: "max_ee_speed_mm_s",
  consent_given: "consent.given",
  consent_date: "consent.date",
  consent_scope: "consent.scope",
  notes: "notes",
};

const fmt = (n: number) => String(Math.round(n * 100) / 100);

export function formFromPatient(p: Patient): PatientFormState {
  return {
    identifier: p.identifier,
    given_name: p.given_name,
    family_name: p.family_name,
    birth_date: p.birth_date,
    sex: p.sex,
    affected_side: p.affected_side,
    diagnosis: p.diagnosis,
    body_mass_kg: fmt(p.body_mass_kg),
    upper_arm_length_mm: fmt(p.upper_arm_length_mm),
    forearm_length_mm: fmt(p.forearm_length_mm),
    shoulder_min_deg: fmt(p.rom.shoulder_min_deg),
    shoulder_max_deg: fmt(p.rom.shoulder_max_deg),
    elbow_min_deg: fmt(p.rom.elbow_min_deg),
    elbow_max_deg: fmt(p.rom.elbow_max_deg),
    max_ee_speed_mm_s: fmt(p.max_ee_speed_mm_s),
    consent_given: p.consent.given,
    consent_date: p.consent.date ?? "",
    consent_scope: p.consent.scope ?? "",
    notes: p.notes,
  };
}

type T = (key: MessageKey, vars?: Vars) => string;
type Errors = Partial<Record<keyof PatientFormState, string>>;

const RANGES: Partial<Record<keyof PatientFormState, [number, number]>> = {
  body_mass_kg: [20, 250],
  upper_arm_length_mm: [150, 500],
  forearm_length_mm: [150, 500],
  max_ee_speed_mm_s: [1, 1000],
};

/** Check the form; the body to send when there is no error. Numbers accept "," or ".". */
export function patientBody(f: PatientFormState, t: T): { body: PatientCreate | null; errors: Errors } {
  const errors: Errors = {};
  for (const k of ["identifier", "given_name", "family_name", "birth_date"] as const) {
    if (!f[k].trim()) errors[k] = t("form.required");
  }
  if (f.birth_date && !/^\d{4}-\d{2}-\d{2}$/.test(f.birth_date)) errors.birth_date = t("form.date");
  const nums: Partial<Record<keyof PatientFormState, number>> = {};
  const numeric = [
    "body_mass_kg", "upper_arm_length_mm", "forearm_length_mm", "shoulder_min_deg", "shoulder_max_deg",
    "elbow_min_deg", "elbow_max_deg", "max_ee_speed_mm_s",
  ] as const;
  for (const k of numeric) {
    const v = parseLocaleNumber(f[k]);
    if (!f[k].trim()) errors[k] = t("form.required");
    else if (!Number.isFinite(v)) errors[k] = t("form.number");
    else {
      nums[k] = v;
      const r = RANGES[k];
      if (r && (v < r[0] || v > r[1])) errors[k] = t("form.range", { min: r[0], max: r[1] });
    }
  }
  for (const j of ["shoulder", "elbow"] as const) {
    const lo = nums[`${j}_min_deg`];
    const hi = nums[`${j}_max_deg`];
    if (lo !== undefined && hi !== undefined && hi <= lo) errors[`${j}_max_deg`] = t("form.max_gt_min");
  }
  if (f.consent_given && !f.consent_date) errors.consent_date = t("form.consent_date");
  if (Object.keys(errors).length > 0) return { body: null, errors };
  const n = (k: (typeof numeric)[number]) => nums[k] as number;
  const body: PatientCreate = {
    identifier: f.identifier.trim(),
    given_name: f.given_name.trim(),
    family_name: f.family_name.trim(),
    birth_date: f.birth_date,
    sex: f.sex,
    affected_side: f.affected_side,
    diagnosis: f.diagnosis.trim() || null,
    body_mass_kg: n("body_mass_kg"),
    upper_arm_length_mm: n("upper_arm_length_mm"),
    forearm_length_mm: n("forearm_length_mm"),
    rom: {
      shoulder_min_deg: n("shoulder_min_deg"),
      shoulder_max_deg: n("shoulder_max_deg"),
      elbow_min_deg: n("elbow_min_deg"),
      elbow_max_deg: n("elbow_max_deg"),
    },
    max_ee_speed_mm_s: n("max_ee_speed_mm_s"),
    consent: { given: f.consent_given, date: f.consent_date || null, scope: f.consent_scope.trim() || null },
    notes: f.notes,
  };
  return { body, errors };
}
