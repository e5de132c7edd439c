import { useState } from "react";
import { api } from "../api/client";
import { useI18n } from "../i18n/context";
import type { MessageKey } from "../i18n";
import { Link } from "../lib/router";
import { useDebounced, useLoad } from "../lib/useLoad";
import { formatDate, formatSpeed } from "../lib/units";
import { ProblemAlert, TextField } from "../components/forms";

export function ExerciseList() {
  const { t, locale } = useI18n();
  const [q, setQ] = useState("");
  const dq = useDebounced(q, 250);
  const list = useLoad((signal) => api.get("/api/v1/exercises", { query: { q: dq || null, limit: 200, sort: "name" }, signal }), [dq]);
  const items = list.data?.items ?? [];
  return (
    <main id="main" className="screen" tabIndex={-1}>
      <div className="title-row">
        <h1>{t("exercises.title")}</h1>
        <Link className="btn btn-primary" to="/designer">{t("exercises.new")}</Link>
      </div>
      <form className="filters" role="search" onSubmit={(e) => e.preventDefault()}>
        <TextField label={t("exercises.search")} type="search" value={q} onValue={setQ} />
      </form>
      <ProblemAlert error={list.error} />
      {items.length === 0 && !list.loading && <p>{t("exercises.none")}</p>}
      {items.length > 0 && (
        <table className="table">
          <thead>
            <tr>
              <th scope="col">{t("exercise.name")}</th>
              <th scope="col">{t("exercise.shape")}</th>
              <th scope="col">{t("exercise.mode")}</th>
              <th scope="col">{t("exercise.speed")}</th>
              <th scope="col">{t("exercise.version")}</th>
              <th scope="col"><span className="sr-only">{t("common.actions")}</span></th>
            </tr>
          </thead>
          <tbody>
            {items.map((e) => (
              <tr key={e.id}>
                <td>{e.name}<br /><span className="muted small">{e.current.description}</span></td>
                <td>{t(`shape.${e.current.spec.path.kind}` as MessageKey)}</td>
                <td>{t(`mode.${e.current.mode}` as MessageKey)}</td>
                <td>{formatSpeed(locale, e.current.spec.timing?.max_ee_speed ?? 0.1)}</td>
                <td>v{e.current_version} · {formatDate(locale, e.updated_at)}</td>
                <td className="actions">
                  <Link className="btn" to={`/designer?exercise=${e.id}`}>{t("common.edit")}</Link>
                  <Link className="btn" to={`/run?exercise=${e.id}`}>{t("dashboard.run")}</Link>
                </td>
              </tr>
            ))}
          </tbody>
        </table>
      )}
    </main>
  );
}
