import { useState } from "react";
import { api } from "../api/client";
import { useI18n } from "../i18n/context";
import { Link } from "../lib/router";
import { useDebounced, useLoad } from "../lib/useLoad";
import { formatDate } from "../lib/units";
import { CheckField, ProblemAlert, SelectField, TextField } from "../components/forms";
import type { MessageKey } from "../i18n";

const PAGE = 25;

export function PatientList() {
  const { t, locale } = useI18n();
  const [q, setQ] = useState("");
  const [side, setSide] = useState<"" | "left" | "right" | "both">("");
  const [archived, setArchived] = useState(false);
  const [offset, setOffset] = useState(0);
  const dq = useDebounced(q, 250);
  const list = useLoad(
    (signal) =>
      api.get("/api/v1/patients", {
        query: { q: dq || null, affected_side: side || null, include_archived: archived, limit: PAGE, offset, sort: "name" },
        signal,
      }),
    [dq, side, archived, offset],
  );
  const items = list.data?.items ?? [];
  const total = list.data?.total ?? 0;
  return (
    <main id="main" className="screen" tabIndex={-1}>
      <div className="title-row">
        <h1>{t("patients.title")}</h1>
        <Link className="btn btn-primary" to="/patients/new">
          {t("patients.new")}
        </Link>
      </div>
      <form className="filters" role="search" onSubmit={(e) => e.preventDefault()}>
        <TextField label={t("patients.search")} hint={t("patients.search_hint")} type="search" value={q} onValue={(v) => { setQ(v); setOffset(0); }} />
        <SelectField
          label={t("patient.affected_side")}
          value={side}
          onValue={(v) => { setSide(v); setOffset(0); }}
          options={[
            { value: "", label: t("common.any") },
            { value: "left", label: t("side.left") },
            { value: "right", label: t("side.right") },
            { value: "both", label: t("side.both") },
          ]}
        />
        <CheckField label={t("patients.include_archived")} checked={archived} onChecked={(v) => { setArchived(v); setOffset(0); }} />
      </form>
      <ProblemAlert error={list.error} />
      <p role="status" className="muted">
        {list.loading ? t("common.loading") : t("patients.count", { n: total })}
      </p>
      {items.length > 0 && (
        <table className="table" data-testid="patient-table">
          <thead>
            <tr>
              <th scope="col">{t("patient.name")}</th>
              <th scope="col">{t("patient.identifier")}</th>
              <th scope="col">{t("patient.birth_date")}</th>
              <th scope="col">{t("patient.affected_side")}</th>
              <th scope="col">{t("patient.consent")}</th>
            </tr>
          </thead>
          <tbody>
            {items.map((p) => (
              <tr key={p.id} className={p.archived_at ? "archived" : ""}>
                <td>
                  <Link to={`/patients/${p.id}`}>
                    {p.family_name} {p.given_name}
                  </Link>
                  {p.archived_at && <span className="badge"> {t("patients.archived")}</span>}
                </td>
                <td>{p.identifier}</td>
                <td>{formatDate(locale, p.birth_date)}</td>
                <td>{t(`side.${p.affected_side}` as MessageKey)}</td>
                <td>{p.consent.given ? t("common.yes") : <strong className="warn-text">{t("patients.no_consent")}</strong>}</td>
              </tr>
            ))}
          </tbody>
        </table>
      )}
      {total > PAGE && (
        <div className="pager">
          <button type="button" className="btn" disabled={offset === 0} onClick={() => setOffset(Math.max(0, offset - PAGE))}>
            {t("common.previous")}
          </button>
          <span>{t("common.page", { from: offset + 1, to: Math.min(total, offset + PAGE), total })}</span>
          <button type="button" className="btn" disabled={offset + PAGE >= total} onClick={() => setOffset(offset + PAGE)}>
            {t("common.next")}
          </button>
        </div>
      )}
    </main>
  );
}
