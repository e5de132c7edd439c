import { useI18n } from "../i18n/context";
import { LOCALES, type Locale } from "../i18n";
import { Link, useLocation } from "../lib/router";
import { useAuth } from "../lib/session";

export function LanguageSwitch() {
  const { t, locale, setLocale } = useI18n();
  return (
    <label className="lang">
      <span>{t("lang.label")}</span>
      <select value={locale} onChange={(e) => setLocale(e.target.value as Locale)} data-testid="lang-switch">
        {LOCALES.map((l) => (
          <option key={l} value={l}>
            {l === "en" ? "English" : "Italiano"}
          </option>
        ))}
      </select>
    </label>
  );
}

export function Header() {
  const { t } = useI18n();
  const { me, logout } = useAuth();
  const loc = useLocation();
  const items: Array<{ to: string; label: string; match: (p: string) => boolean }> = [
    { to: "/", label: t("nav.dashboard"), match: (p) => p === "/" },
    { to: "/patients", label: t("nav.patients"), match: (p) => p.startsWith("/patients") },
    { to: "/exercises", label: t("nav.exercises"), match: (p) => p.startsWith("/exercises") || p.startsWith("/designer") },
    { to: "/run", label: t("nav.run"), match: (p) => p.startsWith("/run") || p.startsWith("/sessions") },
  ];
  if (me?.role === "admin") items.push({ to: "/admin", label: t("nav.admin"), match: (p) => p.startsWith("/admin") });
  return (
    <header className="app-header">
      <div className="brand">
        <span className="brand-name">{t("app.title")}</span>
        <span className="brand-clinic">{me?.clinic_name}</span>
      </div>
      <nav aria-label={t("nav.label")}>
        <ul>
          {items.map((i) => (
            <li key={i.to}>
              <Link to={i.to} aria-current={i.match(loc.path) ? "page" : undefined}>
                {i.label}
              </Link>
            </li>
          ))}
        </ul>
      </nav>
      <div className="header-tools">
        <LanguageSwitch />
        <span className="user" title={me?.email ?? ""}>
          {me?.full_name || me?.label}
        </span>
        <button type="button" className="btn btn-quiet" onClick={() => void logout()}>
          {t("nav.logout")}
        </button>
      </div>
    </header>
  );
}
