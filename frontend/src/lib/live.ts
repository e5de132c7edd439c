// The console's live view of one robot: WS /api/v1/live/robots/{robot_id} (cookie auth),
// reconnecting with backoff; JSON messages (see backend/live/router.py).
import { useEffect, useRef, useState } from "react";

export type LiveMessage =
  | { type: "hello"; robot_id: string; online: boolean; state: string | null; session_id: string | null }
  | { type: "link"; online: boolean; reason?: string }
  | { type: "state"; state: string; session_id: string | null; t: number; alarms: string[]; q: [number, number] | null }
  | { type: "event"; kind: string; priority: "high" | "medium" | "low" | "info"; message: string; session_id: string | null; t: number | null; at: string }
  | { type: "session"; session_id: string; status: string }
  | { type: "telemetry"; session_id: string | null; seq: number[]; t: number[]; channels: Record<string, (number | null)[]> };

export type LinkStatus = "connecting" | "open" | "closed" | "denied";

export function liveUrl(robotId: string, loc: { protocol: string; host: string } = window.location): string {
  const proto = loc.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${loc.host}/api/v1/live/robots/${encodeURIComponent(robotId)}`;
}

/** Parse one frame; null for anything that is not a known message. */
export function parseLive(data: unknown): LiveMessage | null {
  if (typeof data !== "string") return null;
  try {
    const m = JSON.parse(data) as { type?: unknown };
    if (m && typeof m === "object" && typeof m.type === "string") {
      if (["hello", "link", "state", "event", "session", "telemetry"].includes(m.type)) return m as LiveMessage;
    }
  } catch {
    /* not JSON */
  }
  return null;
}

export interface LiveOptions {
  onMessage: (m: LiveMessage) => void;
  onStatus?: (s: LinkStatus) => void;
  /** WebSocket constructor (tests). */
  socket?: (url: string) => WebSocket;
}

/** Open (and keep open) the live stream of a robot; returns a function that closes it. */
export function connectLive(robotId: string, opts: LiveOptions): () => void {
  let ws: WebSocket | null = null;
  let closed = false;
  let delay = 500;
  let timer: ReturnType<typeof setTimeout> | null = null;
  const make = opts.socket ?? ((url: string) => new WebSocket(url));
  const open = () => {
    if (closed) return;
    opts.onStatus?.("connecting");
    const sock = make(liveUrl(robotId));
    ws = sock;
    sock.onopen = () => {
      delay = 500;
      opts.onStatus?.("open");
    };
    sock.onmessage = (ev: MessageEvent) => {
      const m = parseLive(ev.data);
      if (m) opts.onMessage(m);
    };
    sock.onclose = (ev: CloseEvent) => {
      if (closed) return;
      // 4401 / 4404 / 4403: login ended, robot not ours, cross-site: do not hammer the server
      const denied = ev.code >= 4400 && ev.code < 4500;
      opts.onStatus?.(denied ? "denied" : "closed");
      timer = setTimeout(open, denied ? 15000 : delay);
      delay = Math.min(delay * 2, 8000);
    };
  };
  open();
  return () => {
    closed = true;
    if (timer) clearTimeout(timer);
    ws?.close();
  };
}

/** A rolling window of telemetry per channel (the last `seconds` of session time). */
export class TelemetryBuffer {
  readonly seconds: number;
  t: number[] = [];
  channels: Record<string, (number | null)[]> = {};
  session: string | null = null;
  version = 0;

  constructor(seconds = 20) {
    this.seconds = seconds;
  }

  clear(): void {
    this.t = [];
    this.channels = {};
    this.version++;
  }

  /** Append a batch; a new session (or time going backwards) starts over. */
  push(m: Extract<LiveMessage, { type: "telemetry" }>): void {
    if (m.t.length === 0) return;
    const first = m.t[0] as number;
    const last = this.t.length ? (this.t[this.t.length - 1] as number) : -Infinity;
    if (m.session_id !== this.session || first < last - 1) {
      this.session = m.session_id;
      this.clear();
    }
    const n = this.t.length;
    for (const name of Object.keys(m.channels)) {
      if (!this.channels[name]) this.channels[name] = new Array<number | null>(n).fill(null);
    }
    this.t.push(...m.t);
    for (const [name, arr] of Object.entries(this.channels)) {
      const add = m.channels[name];
      if (add) arr.push(...add.slice(0, m.t.length));
      else arr.push(...new Array<number | null>(m.t.length).fill(null));
    }
    const end = this.t[this.t.length - 1] as number;
    let cut = 0;
    while (cut < this.t.length && (this.t[cut] as number) < end - this.seconds) cut++;
    if (cut > 0) {
      this.t.splice(0, cut);
      for (const arr of Object.values(this.channels)) arr.splice(0, cut);
    }
    this.version++;
  }

  get(name: string): (number | null)[] {
    return this.channels[name] ?? new Array<number | null>(this.t.length).fill(null);
  }
}

/** Live state of one robot for a component (null id: nothing). */
export function useLiveRobot(robotId: string | null, onMessage?: (m: LiveMessage) => void) {
  const [status, setStatus] = useState<LinkStatus>("connecting");
  const [online, setOnline] = useState<boolean | null>(null);
  const [state, setState] = useState<string | null>(null);
  const [alarms, setAlarms] = useState<string[]>([]);
  const [sessionId, setSessionId] = useState<string | null>(null);
  const cb = useRef(onMessage);
  cb.current = onMessage;
  useEffect(() => {
    if (!robotId) return;
    setOnline(null);
    setState(null);
    setAlarms([]);
    return connectLive(robotId, {
      onStatus: setStatus,
      onMessage: (m) => {
        if (m.type === "hello") {
          setOnline(m.online);
          setState(m.state);
          setSessionId(m.session_id);
        } else if (m.type === "link") {
          setOnline(m.online);
          if (!m.online) setState(null);
        } else if (m.type === "state") {
          setOnline(true);
          setState(m.state);
          setAlarms(m.alarms ?? []);
          setSessionId(m.session_id);
        }
        cb.current?.(m);
      },
    });
  }, [robotId]);
  return { status, online, state, alarms, sessionId };
}

/** One word for a robot's live status: offline, idle, armed, running, paused, stopped, fault. */
export type LiveStatus = "offline" | "idle" | "armed" | "running" | "paused" | "stopped" | "fault" | "unknown";

export function liveStatus(online: boolean | null, state: string | null, stored?: string): LiveStatus {
  if (online === false) return "offline";
  if (online === null || state === null) {
    if (stored === "offline" || stored === "idle" || stored === "running" || stored === "fault") return stored;
    return "unknown";
  }
  switch (state) {
    case "idle":
    case "armed":
    case "running":
    case "paused":
    case "fault":
      return state;
    case "holding":
    case "estopped":
      return "stopped";
    default:
      return "unknown";
  }
}
