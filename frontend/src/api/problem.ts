// RFC 9457 problem details from the console server, mapped to what the forms show.
import type { components } from "./schema";

export type Problem = components["schemas"]["Problem"];

/** An API call that failed: HTTP status (0 = the network), the problem, errors per field. */
export class ApiError extends Error {
  readonly status: number;
  readonly problem: Problem;
  /** Field path without the location prefix ("rom.shoulder_max_deg") -> message. */
  readonly fields: Readonly<Record<string, string>>;

  constructor(status: number, problem: Problem) {
    super(problem.detail ?? problem.title);
    this.name = "ApiError";
    this.status = status;
    this.problem = problem;
    this.fields = fieldErrors(problem);
  }

  /** The message for a field (or a parent of it), if the server named it. */
  fieldMessage(field: string): string | undefined {
    return this.fields[field];
  }

  /** Messages the form cannot show next to one of its fields (`known`). */
  unplaced(known: readonly string[]): string[] {
    const set = new Set(known);
    return Object.entries(this.fields)
      .filter(([f]) => !set.has(f))
      .map(([f, m]) => (f ? `${f}: ${m}` : m));
  }
}

const LOCATIONS = ["body", "query", "path", "header", "cookie"];

/** "body.rom.shoulder_max_deg" -> "rom.shoulder_max_deg"; "query.sort" -> "sort";
 * "body" alone -> "" (the whole body). List indices stay ("items.0.exercise_id"). */
export function stripLocation(loc: string): string {
  const parts = loc.split(".");
  if (parts.length > 0 && LOCATIONS.includes(parts[0] ?? "")) parts.shift();
  return parts.join(".");
}

/** Every error a problem names, by field (the first message per field wins; `field` with the
 * problem's `detail` when `errors` does not already cover it). */
export function fieldErrors(problem: Problem): Record<string, string> {
  const out: Record<string, string> = {};
  for (const e of problem.errors ?? []) {
    const key = stripLocation(e.loc);
    if (!(key in out)) out[key] = e.message;
  }
  if (problem.field) {
    const key = stripLocation(problem.field);
    if (!(key in out)) out[key] = problem.detail ?? problem.title;
  }
  return out;
}

/** A problem from any response body (problem+json, plain JSON, or text). */
export function problemFrom(status: number, body: unknown, statusText = ""): Problem {
  if (body && typeof body === "object" && "title" in body && "status" in body) {
    return body as Problem;
  }
  if (body && typeof body === "object" && "detail" in body) {
    const detail = (body as { detail: unknown }).detail;
    return { title: statusText || `HTTP ${status}`, status, detail: String(detail), errors: [] };
  }
  return {
    title: statusText || `HTTP ${status}`,
    status,
    detail: typeof body === "string" && body ? body.slice(0, 300) : null,
    errors: [],
  };
}
