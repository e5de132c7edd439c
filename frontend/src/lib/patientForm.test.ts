import { describe, expect, it } from "vitest";
import { translate } from "../i18n";
import { EMPTY_PATIENT, patientBody, type PatientFormState } from "./patientForm";

const t = (k: Parameters<typeof translate>[1], v?: Record<string, string | number>) => translate("en", k, v);
const filled: PatientFormState = {
  ...EMPTY_PATIENT, identifier: " MRN-1 ", given_name: "Maria", family_name: "Rossi", birth_date: "1956-04-02",
  body_mass_kg: "68,5", upper_arm_length_mm: "300", forearm_length_mm: "340",
};

describe("patient form", () => {
  it("builds the API body (numbers with either separator, ROM in deg)", () => {
    const { body, errors } = patientBody(filled, t);
    expect(errors).toEqual({});
    expect(body?.identifier).toBe("MRN-1");
    expect(body?.body_mass_kg).toBe(68.5);
    expect(body?.rom).toEqual({ shoulder_min_deg: -90, shoulder_max_deg: 30, elbow_min_deg: 10, elbow_max_deg: 120 });
    expect(body?.consent).toEqual({ given: false, date: null, scope: null });
    expect(body?.diagnosis).toBeNull();
  });
  it("names every field that needs correcting", () => {
    const { body, errors } = patientBody({ ...filled, given_name: "", body_mass_kg: "300", forearm_length_mm: "abc", shoulder_max_deg: "-100", consent_given: true }, t);
    expect(body).toBeNull();
    expect(errors.given_name).toBe("Required.");
    expect(errors.body_mass_kg).toBe("Between 20 and 250.");
    expect(errors.forearm_length_mm).toBe("Enter a number.");
    expect(errors.shoulder_max_deg).toContain("greater than the minimum");
    expect(errors.consent_date).toContain("date of the consent");
  });
});
