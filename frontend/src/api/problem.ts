// RFC 9457 problem details from the console server, mapped to what the forms show.
//
// The server words its problems in English; what it also sends machine-readably is used to word
// them in the console's language (lib: the message files): the pydantic error `type` of each
// field error (with the bound pydantic puts in its message), and the problem `type` slug. A
// problem or field error it does not recognise keeps the server's text.
import { INTL_TAG, translate, type Locale, type MessageKey } from "../i18n";
import type { components } from "./schema";

export type Problem = components["schemas"]["Problem"];
export type FieldError = components["schemas"]["FieldError"];

let problemLocale: Locale = "en";
/** The language problems are worded in (the I18nProvider sets it). */
export function setProblemLocale(locale: Locale): void {
  problemLocale = locale;
}

const BOUND_TYPES: Record<string, MessageKey> = {
  greater_than: "problem.field.gt",
  greater_than_equal: "problem.field.ge",
  less_than: "problem.field.lt",
  less_than_equal: "problem.field.le",
  string_too_short: "problem.field.too_short",
  string_too_long: "problem.field.too_long",
  too_short: "problem.field.too_few",
  too_long: "problem.field.too_many",
};

/** One field error in `locale`: by its pydantic type, else the server's message. */
export function fieldText(locale: Locale, e: Pick<FieldError, "message" | "type">): string {
  const type = e.type ?? "";
  if (type === "missing") return translate(locale, "form.required");
  if (type === "float_parsing" || type === "int_parsing" || type === "float_type" || type === "int_type") {
    return translate(locale, "problem.field.number");
  }
  const key = BOUND_TYPES[type];
  // pydantic: "Input should be greater than or equal to 20", "String should have at most 200 characters"
  const m = key ? /(-?\d+(?:\.\d+)?(?:e[-+]?\d+)?)(?:\s+(?:characters?|items?))?\s*$/i.exec(e.message) : null;
  if (key && m) {
    const n = new Intl.NumberFormat(INTL_TAG[locale], { maximumFractionDigits: 6 }).format(Number(m[1]));
    return translate(locale, key, { n });
  }
  return e.message;
}

const DETAIL_SLUGS: Record<string, MessageKey> = {
  "robot-offline": "problem.robot-offline",
  csrf: "problem.csrf",
};

/** The problem's detail in `locale` when its type is one the console words, else the server's. */
export function detailText(locale: Locale, problem: Problem): string | null {
  const slug = (problem.type ?? "").split("/").pop() ?? "";
  const key = DETAIL_SLUGS[slug];
  return key ? translate(locale, key) : (problem.detail ?? null);
}

/** An API call that failed: HTTP status (0 = the network), the problem, errors per field. */
export class ApiError extends Error {
  readonly status: number;
  readonly problem: Problem;

  constructor(status: number, problem: Problem) {
    super(problem.detail ?? problem.title);
    this.name = "ApiError";
    this.status = status;
    this.problem = problem;
  }

  /** Field path without the location prefix ("rom.shoulder_max_deg") -> message, in the
   * console's current language where the error is one it words. */
  get fields(): Readonly<Record<string, string>> {
    return fieldErrors(this.problem, problemLocale);
  }

  /** The problem's detail in the console's current language (see detailText). */
  get detail(): string | null {
    return detailText(problemLocale, this.problem);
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
 * problem's `detail` when `errors` does not already cover it), worded in `locale`. */
export function fieldErrors(problem: Problem, locale: Locale = "en"): Record<string, string> {
  const out: Record<string, string> = {};
  for (const e of problem.errors ?? []) {
    const key = stripLocation(e.loc);
    if (!(key in out)) out[key] = fieldText(locale, e);
  }
  if (problem.field) {
    const key = stripLocation(problem.field);
    if (!(key in out)) out[key] = detailText(locale, problem) ?? problem.title;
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
