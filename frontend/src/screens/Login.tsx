import { useState, type FormEvent } from "react";
import { useI18n } from "../i18n/context";
import { useAuth } from "../lib/session";
import { ApiError } from "../api/problem";
import { ProblemAlert, TextField } from "../components/forms";
import { LanguageSwitch } from "../components/Header";

export function Login() {
  const { t } = useI18n();
  const { login } = useAuth();
  const [email, setEmail] = useState("");
  const [password, setPassword] = useState("");
  const [error, setError] = useState<unknown>(null);
  const [busy, setBusy] = useState(false);

  const submit = async (e: FormEvent) => {
    e.preventDefault();
    setBusy(true);
    setError(null);
    try {
      await login(email.trim(), password);
    } catch (err) {
      setError(err);
    } finally {
      setBusy(false);
    }
  };
  const wrong = error instanceof ApiError && (error.status === 401 || error.status === 422);
  const locked = error instanceof ApiError && (error.status === 429 || error.status === 423);
  return (
    <main id="main" className="login-screen">
      <div className="login-box">
        <div className="login-top">
          <h1>{t("app.title")}</h1>
          <LanguageSwitch />
        </div>
        <h2>{t("login.title")}</h2>
        <form onSubmit={(e) => void submit(e)} noValidate>
          <TextField label={t("login.email")} type="email" autoComplete="username" value={email} onValue={setEmail} required autoFocus />
          <TextField label={t("login.password")} type="password" autoComplete="current-password" value={password} onValue={setPassword} required />
          {wrong && (
            <p className="alert alert-error" role="alert">
              {t("login.failed")}
            </p>
          )}
          {locked && (
            <p className="alert alert-error" role="alert">
              {t("login.locked")}
            </p>
          )}
          {error !== null && !wrong && !locked && <ProblemAlert error={error} />}
          <button className="btn btn-primary btn-large" type="submit" disabled={busy}>
            {busy ? t("common.wait") : t("login.submit")}
          </button>
        </form>
      </div>
    </main>
  );
}
