// Who is logged in, and the robot in use (so the shell keeps STOP on screen everywhere).
import { createContext, useCallback, useContext, useEffect, useMemo, useState, type ReactNode } from "react";
import { api, setUnauthorizedHandler } from "../api/client";
import { ApiError } from "../api/problem";
import type { Me } from "../api/types";

interface AuthState {
  me: Me | null;
  /** True until the first /auth/me answer. */
  loading: boolean;
  login: (email: string, password: string) => Promise<void>;
  logout: () => Promise<void>;
}

const AuthContext = createContext<AuthState | null>(null);

export function AuthProvider({ children }: { children: ReactNode }) {
  const [me, setMe] = useState<Me | null>(null);
  const [loading, setLoading] = useState(true);
  useEffect(() => {
    setUnauthorizedHandler(() => setMe(null));
    let live = true;
    api
      .get("/api/v1/auth/me")
      .then((m) => live && setMe(m))
      .catch(() => live && setMe(null))
      .finally(() => live && setLoading(false));
    return () => {
      live = false;
      setUnauthorizedHandler(null);
    };
  }, []);
  const login = useCallback(async (email: string, password: string) => {
    const r = await api.post("/api/v1/auth/login", { body: { email, password } });
    setMe(r.me);
  }, []);
  const logout = useCallback(async () => {
    try {
      await api.post("/api/v1/auth/logout");
    } catch (e) {
      if (!(e instanceof ApiError)) throw e;
    }
    setMe(null);
  }, []);
  const value = useMemo(() => ({ me, loading, login, logout }), [me, loading, login, logout]);
  return <AuthContext.Provider value={value}>{children}</AuthContext.Provider>;
}

export function useAuth(): AuthState {
  const ctx = useContext(AuthContext);
  if (!ctx) throw new Error("useAuth outside AuthProvider");
  return ctx;
}

export interface ActiveRobot {
  robotId: string;
  robotName: string;
  sessionId: string | null;
}

interface ActiveState {
  active: ActiveRobot | null;
  setActive: (a: ActiveRobot | null) => void;
}

const ActiveContext = createContext<ActiveState | null>(null);

export function ActiveRobotProvider({ children }: { children: ReactNode }) {
  const [active, setActive] = useState<ActiveRobot | null>(null);
  const value = useMemo(() => ({ active, setActive }), [active]);
  return <ActiveContext.Provider value={value}>{children}</ActiveContext.Provider>;
}

export function useActiveRobot(): ActiveState {
  const ctx = useContext(ActiveContext);
  if (!ctx) throw new Error("useActiveRobot outside ActiveRobotProvider");
  return ctx;
}

export interface StopOutcome {
  /** The robot confirmed the e-stop. */
  delivered: boolean;
  /** Round trip of the robot-level command, ms (when answered). */
  roundTripMs: number | null;
  /** Something failed on the way (network, server): the therapist must use the hardware stop. */
  error: unknown;
}

/** STOP: the robot-level e-stop first (fastest path, never refused), then the session's own
 * e-stop transition when a session is named (409 = already stopped by the first: fine). */
export async function emergencyStop(robotId: string, sessionId: string | null, message: string): Promise<StopOutcome> {
  let delivered = false;
  let roundTripMs: number | null = null;
  let error: unknown = null;
  try {
    const r = await api.post("/api/v1/robots/{robot_id}/estop", { path: { robot_id: robotId } });
    delivered = r.delivered;
    roundTripMs = r.round_trip_ms ?? null;
  } catch (e) {
    error = e;
  }
  if (sessionId) {
    try {
      await api.post("/api/v1/sessions/{session_id}/estop", { path: { session_id: sessionId }, body: { message } });
      if (error) error = null; // the session path reached the robot
    } catch (e) {
      if (!(e instanceof ApiError && e.status === 409)) error = error ?? e;
    }
  }
  return { delivered, roundTripMs, error };
}

export interface StopAllOutcome {
  /** Robots of the clinic the e-stop was sent to. */
  robots: number;
  /** Robots that confirmed it. */
  confirmed: number;
  /** Robots with no controller connected (nothing to stop there). */
  offline: number;
  /** Online robots that did not confirm (or whose request failed). */
  unconfirmed: number;
  /** The robot list could not be read, or an e-stop request failed on the way. */
  error: unknown;
}

/** STOP with no robot in use here (the bar at rest, or after a page reload during a session):
 * the robot-level e-stop to EVERY robot of the clinic, in parallel (never refused; a robot
 * with no controller connected answers "offline"). */
export async function emergencyStopAll(): Promise<StopAllOutcome> {
  const out: StopAllOutcome = { robots: 0, confirmed: 0, offline: 0, unconfirmed: 0, error: null };
  let ids: string[];
  try {
    ids = (await api.get("/api/v1/robots", { query: { limit: 200 } })).items.map((r) => r.id);
  } catch (e) {
    out.error = e;
    return out;
  }
  out.robots = ids.length;
  const answers = await Promise.allSettled(ids.map((id) => api.post("/api/v1/robots/{robot_id}/estop", { path: { robot_id: id } })));
  for (const a of answers) {
    if (a.status === "rejected") {
      out.unconfirmed += 1;
      out.error = out.error ?? a.reason;
    } else if (a.value.delivered) out.confirmed += 1;
    else if (a.value.status === "offline") out.offline += 1;
    else out.unconfirmed += 1;
  }
  return out;
}
