// Names for ids shown in lists (patients, exercises, robots), fetched once per screen.
import { api } from "../api/client";
import type { Exercise, Patient, Robot } from "../api/types";
import { useLoad } from "./useLoad";

export function patientName(p: Pick<Patient, "given_name" | "family_name" | "identifier">): string {
  return `${p.family_name} ${p.given_name} (${p.identifier})`;
}

export function useLookups() {
  const patients = useLoad((signal) => api.get("/api/v1/patients", { query: { limit: 200, sort: "name" }, signal }), []);
  const exercises = useLoad((signal) => api.get("/api/v1/exercises", { query: { limit: 200, sort: "name" }, signal }), []);
  const robots = useLoad((signal) => api.get("/api/v1/robots", { query: { limit: 200 }, signal }), []);
  const byId = <T extends { id: string }>(items: T[] | undefined) => new Map((items ?? []).map((x) => [x.id, x]));
  return {
    patients: byId<Patient>(patients.data?.items),
    exercises: byId<Exercise>(exercises.data?.items),
    robots: byId<Robot>(robots.data?.items),
    patientList: patients.data?.items ?? [],
    exerciseList: exercises.data?.items ?? [],
    robotList: robots.data?.items ?? [],
    loading: patients.loading || exercises.loading || robots.loading,
    error: patients.error ?? exercises.error ?? robots.error,
    reload: () => {
      patients.reload();
      exercises.reload();
      robots.reload();
    },
  };
}

/** [start of today, start of tomorrow) in local time, as ISO strings (UTC). */
export function todayRange(now = new Date()): [string, string] {
  const a = new Date(now.getFullYear(), now.getMonth(), now.getDate());
  const b = new Date(now.getFullYear(), now.getMonth(), now.getDate() + 1);
  return [a.toISOString(), b.toISOString()];
}
