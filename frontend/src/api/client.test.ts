import { afterEach, describe, expect, it, vi } from "vitest";
import { api, fillPath, queryString, readCookie, setFetch, setUnauthorizedHandler } from "./client";
import { ApiError, fieldErrors, stripLocation } from "./problem";

function answer(status: number, body: unknown, type = "application/problem+json") {
  return vi.fn(async () => new Response(body === null ? null : JSON.stringify(body), { status, headers: { "content-type": type } }));
}

afterEach(() => {
  setFetch((...a) => fetch(...a));
  setUnauthorizedHandler(null);
  document.cookie = "pneumarm_csrf=; expires=Thu, 01 Jan 1970 00:00:00 GMT";
});

describe("problem+json mapping", () => {
  const problem = {
    type: "urn:pneumarm:problem:validation", title: "Validation Failed", status: 422, detail: "2 invalid fields",
    instance: "/api/v1/patients", field: "body.rom.shoulder_max_deg", request_id: "r1",
    errors: [
      { loc: "body.rom.shoulder_max_deg", message: "must exceed shoulder_min_deg", type: "value_error" },
      { loc: "body.body_mass_kg", message: "at most 250", type: "less_than_equal" },
      { loc: "body.body_mass_kg", message: "second message ignored", type: "x" },
      { loc: "query.sort", message: "unknown sort field", type: "x" },
    ],
  };
  it("strips the location and keeps the first message per field", () => {
    expect(stripLocation("body.rom.shoulder_max_deg")).toBe("rom.shoulder_max_deg");
    expect(stripLocation("query.sort")).toBe("sort");
    expect(stripLocation("body")).toBe("");
    expect(stripLocation("items.0.exercise_id")).toBe("items.0.exercise_id");
    expect(fieldErrors(problem)).toEqual({ "rom.shoulder_max_deg": "must exceed shoulder_min_deg", body_mass_kg: "Must be at most 250.", sort: "unknown sort field" }); // worded by type
  });
  it("uses `field` with the detail when errors do not name it", () => {
    expect(fieldErrors({ ...problem, errors: [], field: "body.robot_id", detail: "robot of another clinic" })).toEqual({ robot_id: "robot of another clinic" });
  });
  it("lists what a form cannot place", () => {
    const e = new ApiError(422, problem);
    expect(e.fieldMessage("body_mass_kg")).toBe("Must be at most 250.");
    expect(e.unplaced(["body_mass_kg", "rom.shoulder_max_deg"])).toEqual(["sort: unknown sort field"]);
    expect(e.message).toBe("2 invalid fields");
  });
  it("turns a 422 answer into an ApiError with the fields", async () => {
    setFetch(answer(422, problem));
    const err = await api.post("/api/v1/patients", { body: {} as never }).catch((x: unknown) => x);
    expect(err).toBeInstanceOf(ApiError);
    expect((err as ApiError).status).toBe(422);
    expect((err as ApiError).fields["rom.shoulder_max_deg"]).toBe("must exceed shoulder_min_deg");
  });
  it("non-problem errors and the network still give an ApiError", async () => {
    setFetch(answer(502, "<html>bad gateway</html>", "text/html"));
    const e1 = (await api.get("/api/v1/robots").catch((x: unknown) => x)) as ApiError;
    expect(e1.status).toBe(502);
    expect(e1.problem.detail).toContain("bad gateway");
    setFetch(vi.fn(async () => Promise.reject(new TypeError("Failed to fetch"))));
    const e2 = (await api.get("/api/v1/robots").catch((x: unknown) => x)) as ApiError;
    expect(e2.status).toBe(0);
  });
  it("a 401 tells the shell the login ended", async () => {
    const handler = vi.fn();
    setUnauthorizedHandler(handler);
    setFetch(answer(401, { title: "Authentication Required", status: 401, detail: "log in", errors: [] }));
    await api.get("/api/v1/auth/me").catch(() => undefined);
    expect(handler).toHaveBeenCalledOnce();
  });
});

describe("requests", () => {
  it("fills path parameters, encodes queries, echoes the CSRF cookie on unsafe methods", async () => {
    document.cookie = "pneumarm_csrf=tok%2B1";
    const f = answer(200, { ok: true }, "application/json");
    setFetch(f);
    await api.post("/api/v1/sessions/{session_id}/stop", { path: { session_id: "a b" }, body: { message: "x" } });
    const [url, init] = f.mock.calls[0] as unknown as [string, RequestInit];
    expect(url).toBe("/api/v1/sessions/a%20b/stop");
    expect((init.headers as Record<string, string>)["X-CSRF-Token"]).toBe("tok+1");
    expect(init.method).toBe("POST");
    expect(init.body).toBe('{"message":"x"}');
    await api.get("/api/v1/sessions", { query: { status: ["running", "paused"], robot_id: null, limit: 5 } });
    const [url2, init2] = f.mock.calls[1] as unknown as [string, RequestInit];
    expect(url2).toBe("/api/v1/sessions?status=running&status=paused&limit=5");
    expect((init2.headers as Record<string, string>)["X-CSRF-Token"]).toBeUndefined();
  });
  it("helpers", () => {
    expect(fillPath("/a/{x}/b/{y}", { x: 1, y: "z" })).toBe("/a/1/b/z");
    expect(() => fillPath("/a/{x}", {})).toThrow(/x/);
    expect(queryString({ a: "", b: undefined, c: 0 })).toBe("?c=0");
    expect(readCookie("b", "a=1; b=two%20words; c=3")).toBe("two words");
    expect(readCookie("zz", "a=1")).toBeNull();
  });
});

describe("problems in the console's language", () => {
  it("word pydantic field errors by type with their bound, and known problem types", async () => {
    const { ApiError, fieldText, setProblemLocale } = await import("./problem");
    expect(fieldText("it", { type: "greater_than_equal", message: "Input should be greater than or equal to 0.5" })).toBe("Deve essere almeno 0,5.");
    expect(fieldText("it", { type: "string_too_long", message: "String should have at most 200 characters" })).toBe("Troppo lungo: al massimo 200 caratteri.");
    expect(fieldText("it", { type: "missing", message: "Field required" })).toBe("Obbligatorio.");
    expect(fieldText("it", { type: "value_error", message: "Value error, the end must follow the start" })).toBe("Value error, the end must follow the start");
    const e = new ApiError(409, {
      type: "https://pneumarm.example/problems/robot-offline", title: "Robot Offline", status: 409,
      detail: "robot offline: cannot arm (no controller is connected for this robot)", field: "robot_id",
      errors: [{ loc: "body.speed", message: "Input should be less than 100", type: "less_than" }],
    });
    setProblemLocale("it");
    try {
      expect(e.detail).toBe("Il robot non è collegato: nessun controllore è connesso.");
      expect(e.fields).toEqual({ speed: "Deve essere minore di 100.", robot_id: "Il robot non è collegato: nessun controllore è connesso." });
    } finally {
      setProblemLocale("en");
    }
    expect(e.fieldMessage("speed")).toBe("Must be less than 100.");
  });
});
