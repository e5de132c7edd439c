// The typed API client: paths, parameters, bodies and answers come from schema.d.ts, which
// `npm run gen:api` generates from the server's OpenAPI (never edit it by hand).
//
// Browser sessions: the HttpOnly session cookie travels by itself; unsafe methods echo the
// readable `pneumarm_csrf` cookie in `X-CSRF-Token` (double submit). Errors are ApiError with
// the server's problem details.
import type { paths } from "./schema";
import { ApiError, problemFrom } from "./problem";

export type HttpMethod = "get" | "post" | "put" | "patch" | "delete";
type Op<P extends keyof paths, M extends HttpMethod> = NonNullable<paths[P][M]>;
/** Paths that have an operation for method M. */
export type PathsFor<M extends HttpMethod> = {
  [P in keyof paths]: [Op<P, M>] extends [never] ? never : P;
}[keyof paths];

type ParamsOf<O> = O extends { parameters: infer X } ? X : never;
type PathParams<O> = ParamsOf<O> extends { path: infer PP } ? PP : never;
type QueryParams<O> = ParamsOf<O> extends { query?: infer Q } ? Q : never;
type BodyOf<O> = O extends { requestBody: { content: { "application/json": infer B } } }
  ? B
  : O extends { requestBody?: { content: { "application/json": infer B } } }
    ? B
    : never;
type Answer<O> = O extends { responses: infer R }
  ? R extends { 200: { content: { "application/json": infer J } } }
    ? J
    : R extends { 201: { content: { "application/json": infer J } } }
      ? J
      : R extends { 204: unknown }
        ? null
        : unknown
  : never;

type Opts<O> = ([PathParams<O>] extends [never] ? { path?: undefined } : { path: PathParams<O> }) & {
  query?: QueryParams<O>;
  body?: BodyOf<O>;
  signal?: AbortSignal;
};

export const CSRF_COOKIE = "pneumarm_csrf";
const UNSAFE = new Set(["post", "put", "patch", "delete"]);

let onUnauthorized: (() => void) | null = null;
/** Called when any API answer is 401 (the login ended): the shell shows the login. */
export function setUnauthorizedHandler(fn: (() => void) | null): void {
  onUnauthorized = fn;
}

/** A cookie's value from `document.cookie` (or the given string). */
export function readCookie(name: string, cookies = typeof document === "undefined" ? "" : document.cookie): string | null {
  for (const part of cookies.split(";")) {
    const [k, ...v] = part.trim().split("=");
    if (k === name) return decodeURIComponent(v.join("="));
  }
  return null;
}

/** "/api/v1/patients/{patient_id}" + {patient_id: "x"} -> "/api/v1/patients/x". */
export function fillPath(template: string, params: Record<string, unknown> | undefined): string {
  return template.replace(/\{(\w+)\}/g, (_, name: string) => {
    const v = params?.[name];
    if (v === undefined || v === null) throw new Error(`missing path parameter ${name}`);
    return encodeURIComponent(String(v));
  });
}

/** Query string: arrays repeat the key; null / undefined / "" are left out. */
export function queryString(query: Record<string, unknown> | undefined): string {
  if (!query) return "";
  const sp = new URLSearchParams();
  for (const [k, v] of Object.entries(query)) {
    if (v === undefined || v === null || v === "") continue;
    if (Array.isArray(v)) for (const x of v) sp.append(k, String(x));
    else sp.append(k, String(v));
  }
  const s = sp.toString();
  return s ? `?${s}` : "";
}

export type Fetch = typeof fetch;
let fetchImpl: Fetch = (...args) => fetch(...args);
/** Tests swap the transport. */
export function setFetch(f: Fetch): void {
  fetchImpl = f;
}

export async function request<M extends HttpMethod, P extends PathsFor<M>>(
  method: M,
  path: P,
  opts?: Opts<Op<P, M>>,
): Promise<Answer<Op<P, M>>> {
  const o = (opts ?? {}) as { path?: Record<string, unknown>; query?: Record<string, unknown>; body?: unknown; signal?: AbortSignal };
  const url = fillPath(path, o.path) + queryString(o.query);
  const headers: Record<string, string> = { Accept: "application/json, application/problem+json" };
  if (o.body !== undefined) headers["Content-Type"] = "application/json";
  if (UNSAFE.has(method)) {
    const csrf = readCookie(CSRF_COOKIE);
    if (csrf) headers["X-CSRF-Token"] = csrf;
  }
  let res: Response;
  try {
    const init: RequestInit = { method: method.toUpperCase(), headers, credentials: "same-origin" };
    if (o.body !== undefined) init.body = JSON.stringify(o.body);
    if (o.signal) init.signal = o.signal;
    res = await fetchImpl(url, init);
  } catch (err) {
    if (err instanceof DOMException && err.name === "AbortError") throw err;
    throw new ApiError(0, { title: "network", status: 0, detail: null, errors: [] });
  }
  const type = res.headers.get("content-type") ?? "";
  let body: unknown = null;
  if (res.status !== 204) {
    const text = await res.text();
    if (text && (type.includes("json") || text.startsWith("{") || text.startsWith("["))) {
      try {
        body = JSON.parse(text);
      } catch {
        body = text;
      }
    } else body = text || null;
  }
  if (!res.ok) {
    if (res.status === 401 && onUnauthorized && !path.endsWith("/auth/login")) onUnauthorized();
    throw new ApiError(res.status, problemFrom(res.status, body, res.statusText));
  }
  return body as Answer<Op<P, M>>;
}

/** Shorthands: api.get("/api/v1/patients", { query: { q } }). */
export const api = {
  get: <P extends PathsFor<"get">>(path: P, opts?: Opts<Op<P, "get">>) => request("get", path, opts),
  post: <P extends PathsFor<"post">>(path: P, opts?: Opts<Op<P, "post">>) => request("post", path, opts),
  put: <P extends PathsFor<"put">>(path: P, opts?: Opts<Op<P, "put">>) => request("put", path, opts),
  patch: <P extends PathsFor<"patch">>(path: P, opts?: Opts<Op<P, "patch">>) => request("patch", path, opts),
  del: <P extends PathsFor<"delete">>(path: P, opts?: Opts<Op<P, "delete">>) => request("delete", path, opts),
};
