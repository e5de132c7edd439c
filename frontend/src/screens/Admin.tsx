// Administration: users, robots and their controller tokens, API keys, the audit log.
import { useState, type FormEvent } from "react";
import { api } from "../api/client";
import { ApiError } from "../api/problem";
import type { ApiKey, Robot, User } from "../api/types";
import { useI18n } from "../i18n/context";
import type { MessageKey } from "../i18n";
import { Link } from "../lib/router";
import { useLoad } from "../lib/useLoad";
import { formatDateTime } from "../lib/units";
import { CheckField, ProblemAlert, SelectField, TextField } from "../components/forms";

const SCOPES = [
  "read:patients", "write:patients", "read:exercises", "write:exercises", "read:plans", "write:plans",
  "read:sessions", "write:sessions", "read:assessments", "write:assessments", "read:reports", "read:robots",
] as const;

/** A secret shown once (token, API key), with a copy button. */
function OneTimeSecret({ label, secret, onClose }: { label: string; secret: string; onClose: () => void }) {
  const { t } = useI18n();
  const [copied, setCopied] = useState(false);
  return (
    <div className="alert alert-warn secret" role="alert">
      <p><strong>{label}</strong> {t("admin.shown_once")}</p>
      <code data-testid="one-time-secret">{secret}</code>
      <div className="actions">
        <button type="button" className="btn" onClick={() => void navigator.clipboard?.writeText(secret).then(() => setCopied(true))}>
          {copied ? t("admin.copied") : t("admin.copy")}
        </button>
        <button type="button" className="btn" onClick={onClose}>{t("admin.done")}</button>
      </div>
    </div>
  );
}

function Users() {
  const { t, locale } = useI18n();
  const users = useLoad((signal) => api.get("/api/v1/users", { query: { limit: 200 }, signal }), []);
  const [form, setForm] = useState({ email: "", full_name: "", role: "therapist" as User["role"], password: "" });
  const [error, setError] = useState<unknown>(null);
  const [rowError, setRowError] = useState<unknown>(null);
  const create = async (e: FormEvent) => {
    e.preventDefault();
    setError(null);
    try {
      await api.post("/api/v1/users", { body: form });
      setForm({ email: "", full_name: "", role: "therapist", password: "" });
      users.reload();
    } catch (x) {
      setError(x);
    }
  };
  const patch = async (u: User, body: { role?: User["role"]; is_active?: boolean }) => {
    setRowError(null);
    try {
      await api.patch("/api/v1/users/{user_id}", { path: { user_id: u.id }, body });
      users.reload();
    } catch (x) {
      setRowError(x);
    }
  };
  const fe = (f: string) => (error instanceof ApiError ? error.fieldMessage(f) : undefined);
  return (
    <>
      <ProblemAlert error={users.error ?? rowError} />
      <table className="table">
        <thead><tr><th scope="col">{t("admin.email")}</th><th scope="col">{t("admin.full_name")}</th><th scope="col">{t("admin.role")}</th><th scope="col">{t("admin.active")}</th><th scope="col">{t("admin.created")}</th></tr></thead>
        <tbody>
          {(users.data?.items ?? []).map((u) => (
            <tr key={u.id}>
              <td>{u.email}</td>
              <td>{u.full_name}</td>
              <td>
                <label className="sr-only" htmlFor={`role-${u.id}`}>{t("admin.role")}</label>
                <select id={`role-${u.id}`} value={u.role} onChange={(e) => void patch(u, { role: e.target.value as User["role"] })}>
                  <option value="therapist">{t("role.therapist")}</option>
                  <option value="admin">{t("role.admin")}</option>
                </select>
              </td>
              <td><CheckField label={t("admin.active")} checked={u.is_active} onChecked={(v) => void patch(u, { is_active: v })} /></td>
              <td>{formatDateTime(locale, u.created_at)}</td>
            </tr>
          ))}
        </tbody>
      </table>
      <form className="subpanel form" onSubmit={(e) => void create(e)} noValidate>
        <h3>{t("admin.new_user")}</h3>
        <ProblemAlert error={error} placed={["email", "full_name", "role", "password"]} />
        <div className="grid-4">
          <TextField label={t("admin.email")} type="email" value={form.email} onValue={(v) => setForm({ ...form, email: v })} error={fe("email")} />
          <TextField label={t("admin.full_name")} value={form.full_name} onValue={(v) => setForm({ ...form, full_name: v })} error={fe("full_name")} />
          <SelectField label={t("admin.role")} value={form.role} onValue={(v) => setForm({ ...form, role: v })} error={fe("role")}
            options={[{ value: "therapist", label: t("role.therapist") }, { value: "admin", label: t("role.admin") }]} />
          <TextField label={t("admin.password")} hint={t("admin.password_hint")} type="password" autoComplete="new-password" value={form.password} onValue={(v) => setForm({ ...form, password: v })} error={fe("password")} />
        </div>
        <button className="btn btn-primary" type="submit">{t("admin.create_user")}</button>
      </form>
    </>
  );
}

function Robots() {
  const { t, locale } = useI18n();
  const robots = useLoad((signal) => api.get("/api/v1/robots", { query: { limit: 200 }, signal }), []);
  const [serial, setSerial] = useState("");
  const [name, setName] = useState("");
  const [error, setError] = useState<unknown>(null);
  const [secret, setSecret] = useState<{ label: string; value: string } | null>(null);
  const create = async (e: FormEvent) => {
    e.preventDefault();
    setError(null);
    try {
      const r = await api.post("/api/v1/robots", { body: { serial, name } });
      setSecret({ label: t("admin.robot_token_for", { serial: r.serial }), value: r.token });
      setSerial("");
      setName("");
      robots.reload();
    } catch (x) {
      setError(x);
    }
  };
  const rotate = async (r: Robot) => {
    if (!window.confirm(t("admin.rotate_confirm", { serial: r.serial }))) return;
    setError(null);
    try {
      const out = await api.post("/api/v1/robots/{robot_id}/token", { path: { robot_id: r.id } });
      setSecret({ label: t("admin.robot_token_for", { serial: r.serial }), value: out.token });
      robots.reload();
    } catch (x) {
      setError(x);
    }
  };
  const fe = (f: string) => (error instanceof ApiError ? error.fieldMessage(f) : undefined);
  return (
    <>
      {secret && <OneTimeSecret label={secret.label} secret={secret.value} onClose={() => setSecret(null)} />}
      <ProblemAlert error={robots.error} />
      <table className="table">
        <thead><tr><th scope="col">{t("admin.serial")}</th><th scope="col">{t("admin.name")}</th><th scope="col">{t("common.status")}</th><th scope="col">{t("admin.token")}</th><th scope="col">{t("admin.last_seen")}</th><th scope="col"><span className="sr-only">{t("common.actions")}</span></th></tr></thead>
        <tbody>
          {(robots.data?.items ?? []).map((r) => (
            <tr key={r.id}>
              <td>{r.serial}</td>
              <td>{r.name}</td>
              <td>{t(`robot.status.${r.status}` as MessageKey)}</td>
              <td>{r.has_token && r.token_created_at ? t("admin.token_since", { when: formatDateTime(locale, r.token_created_at) }) : t("admin.no_token")}</td>
              <td>{r.last_seen_at ? formatDateTime(locale, r.last_seen_at) : "–"}</td>
              <td><button type="button" className="btn" onClick={() => void rotate(r)}>{t("admin.new_token")}</button></td>
            </tr>
          ))}
        </tbody>
      </table>
      <form className="subpanel form" onSubmit={(e) => void create(e)} noValidate>
        <h3>{t("admin.new_robot")}</h3>
        <ProblemAlert error={error} placed={["serial", "name"]} />
        <div className="grid-3">
          <TextField label={t("admin.serial")} hint={t("admin.serial_hint")} value={serial} onValue={setSerial} error={fe("serial")} />
          <TextField label={t("admin.name")} value={name} onValue={setName} error={fe("name")} />
        </div>
        <button className="btn btn-primary" type="submit">{t("admin.create_robot")}</button>
      </form>
    </>
  );
}

function Keys() {
  const { t, locale } = useI18n();
  const keys = useLoad((signal) => api.get("/api/v1/api-keys", { query: { limit: 200 }, signal }), []);
  const [name, setName] = useState("");
  const [scopes, setScopes] = useState<string[]>(["read:patients", "read:sessions", "read:reports"]);
  const [error, setError] = useState<unknown>(null);
  const [secret, setSecret] = useState<string | null>(null);
  const create = async (e: FormEvent) => {
    e.preventDefault();
    setError(null);
    try {
      const k = await api.post("/api/v1/api-keys", { body: { name, scopes } });
      setSecret(k.key);
      setName("");
      keys.reload();
    } catch (x) {
      setError(x);
    }
  };
  const revoke = async (k: ApiKey) => {
    if (!window.confirm(t("admin.revoke_confirm", { name: k.name }))) return;
    try {
      await api.del("/api/v1/api-keys/{key_id}", { path: { key_id: k.id } });
      keys.reload();
    } catch (x) {
      setError(x);
    }
  };
  const fe = (f: string) => (error instanceof ApiError ? error.fieldMessage(f) : undefined);
  return (
    <>
      {secret && <OneTimeSecret label={t("admin.api_key")} secret={secret} onClose={() => setSecret(null)} />}
      <ProblemAlert error={keys.error} />
      {keys.data && keys.data.items.length === 0 && <p className="muted">{t("admin.no_keys")}</p>}
      {(keys.data?.items.length ?? 0) > 0 && <table className="table">
        <thead><tr><th scope="col">{t("admin.name")}</th><th scope="col">{t("admin.key_id")}</th><th scope="col">{t("admin.scopes")}</th><th scope="col">{t("admin.last_used")}</th><th scope="col">{t("common.status")}</th><th scope="col"><span className="sr-only">{t("common.actions")}</span></th></tr></thead>
        <tbody>
          {(keys.data?.items ?? []).map((k) => (
            <tr key={k.id}>
              <td>{k.name}</td>
              <td><code>{k.key_id}</code></td>
              <td>{k.scopes.join(", ")}</td>
              <td>{k.last_used_at ? formatDateTime(locale, k.last_used_at) : "–"}</td>
              <td>{k.revoked_at ? t("admin.revoked", { when: formatDateTime(locale, k.revoked_at) }) : t("admin.active")}</td>
              <td>{!k.revoked_at && <button type="button" className="btn btn-danger-outline" onClick={() => void revoke(k)}>{t("admin.revoke")}</button>}</td>
            </tr>
          ))}
        </tbody>
      </table>}
      <form className="subpanel form" onSubmit={(e) => void create(e)} noValidate>
        <h3>{t("admin.new_key")}</h3>
        <ProblemAlert error={error} placed={["name", "scopes"]} />
        <TextField label={t("admin.name")} value={name} onValue={setName} error={fe("name")} />
        <fieldset>
          <legend>{t("admin.scopes")}</legend>
          {fe("scopes") && <p className="field-error" role="alert">{fe("scopes")}</p>}
          <div className="grid-4">
            {SCOPES.map((s) => (
              <CheckField key={s} label={s} checked={scopes.includes(s)} onChecked={(v) => setScopes(v ? [...scopes, s] : scopes.filter((x) => x !== s))} />
            ))}
          </div>
        </fieldset>
        <button className="btn btn-primary" type="submit">{t("admin.create_key")}</button>
      </form>
    </>
  );
}

function Audit() {
  const { t, locale } = useI18n();
  const [action, setAction] = useState("");
  const [entity, setEntity] = useState("");
  const [offset, setOffset] = useState(0);
  const log = useLoad((signal) => api.get("/api/v1/audit", { query: { action: action || null, entity_type: entity || null, limit: 50, offset, sort: "-at" }, signal }), [action, entity, offset]);
  const total = log.data?.total ?? 0;
  return (
    <>
      <form className="filters" onSubmit={(e) => e.preventDefault()}>
        <TextField label={t("admin.action")} hint={t("admin.action_hint")} value={action} onValue={(v) => { setAction(v); setOffset(0); }} />
        <TextField label={t("admin.entity_type")} value={entity} onValue={(v) => { setEntity(v); setOffset(0); }} />
      </form>
      <ProblemAlert error={log.error} />
      <table className="table small" data-testid="audit-table">
        <thead><tr><th scope="col">{t("common.time")}</th><th scope="col">{t("admin.actor")}</th><th scope="col">{t("admin.action")}</th><th scope="col">{t("admin.entity")}</th><th scope="col">{t("admin.detail")}</th></tr></thead>
        <tbody>
          {(log.data?.items ?? []).map((e) => (
            <tr key={e.id}>
              <td>{formatDateTime(locale, e.at)}</td>
              <td>{e.actor_label || e.actor_type}</td>
              <td><code>{e.action}</code></td>
              <td>{e.entity_type} {e.entity_id ? <code className="muted">{e.entity_id.slice(0, 8)}</code> : null}</td>
              <td><code className="small">{e.detail ? JSON.stringify(e.detail) : ""}</code></td>
            </tr>
          ))}
        </tbody>
      </table>
      <div className="pager">
        <button type="button" className="btn" disabled={offset === 0} onClick={() => setOffset(Math.max(0, offset - 50))}>{t("common.previous")}</button>
        <span>{t("common.page", { from: total ? offset + 1 : 0, to: Math.min(total, offset + 50), total })}</span>
        <button type="button" className="btn" disabled={offset + 50 >= total} onClick={() => setOffset(offset + 50)}>{t("common.next")}</button>
      </div>
    </>
  );
}

const TABS = ["users", "robots", "keys", "audit"] as const;

export function Admin({ tab }: { tab: string }) {
  const { t } = useI18n();
  const current = (TABS as readonly string[]).includes(tab) ? tab : "users";
  return (
    <main id="main" className="screen" tabIndex={-1}>
      <h1>{t("admin.title")}</h1>
      <nav aria-label={t("admin.sections")} className="tabs">
        <ul>
          {TABS.map((k) => (
            <li key={k}>
              <Link to={`/admin/${k}`} aria-current={current === k ? "page" : undefined}>{t(`admin.tab.${k}` as MessageKey)}</Link>
            </li>
          ))}
        </ul>
      </nav>
      <section className="panel">
        {current === "users" && <Users />}
        {current === "robots" && <Robots />}
        {current === "keys" && <Keys />}
        {current === "audit" && <Audit />}
      </section>
    </main>
  );
}
