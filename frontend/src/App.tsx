// The console shell: login gate, header (navigation, language, user), the routed screen and
// the STOP bar (on every screen once logged in: components/StopBar.tsx).
import { lazy, Suspense, type ReactNode } from "react";
import { I18nProvider, useI18n } from "./i18n/context";
import { ActiveRobotProvider, AuthProvider, useAuth } from "./lib/session";
import { matchPath, useLocation } from "./lib/router";
import { Header } from "./components/Header";
import { StopBar } from "./components/StopBar";
import { Login } from "./screens/Login";
import { Dashboard } from "./screens/Dashboard";
import { PatientList } from "./screens/PatientList";
import { PatientForm } from "./screens/PatientForm";
import { PatientPage } from "./screens/PatientPage";
import { SessionRunner } from "./screens/SessionRunner";
import { SessionDetail } from "./screens/SessionDetail";
import { ExerciseList } from "./screens/ExerciseList";

// the designer and admin are the biggest screens and not the first thing anybody opens
const Designer = lazy(() => import("./screens/Designer").then((m) => ({ default: m.Designer })));
const Admin = lazy(() => import("./screens/Admin").then((m) => ({ default: m.Admin })));

interface Route {
  pattern: string;
  render: (p: Record<string, string>, q: URLSearchParams) => ReactNode;
  admin?: boolean;
}

const ROUTES: Route[] = [
  { pattern: "/", render: () => <Dashboard /> },
  { pattern: "/patients", render: () => <PatientList /> },
  { pattern: "/patients/new", render: () => <PatientForm /> },
  { pattern: "/patients/:id", render: (p) => <PatientPage id={p.id as string} /> },
  { pattern: "/patients/:id/edit", render: (p) => <PatientForm id={p.id as string} /> },
  { pattern: "/exercises", render: () => <ExerciseList /> },
  { pattern: "/designer", render: (_p, q) => <Designer patientId={q.get("patient")} exerciseId={q.get("exercise")} /> },
  { pattern: "/run", render: (_p, q) => <SessionRunner sessionId={q.get("session")} patientId={q.get("patient")} exerciseId={q.get("exercise")} robotId={q.get("robot")} /> },
  { pattern: "/sessions/:id", render: (p) => <SessionDetail id={p.id as string} /> },
  { pattern: "/admin", render: () => <Admin tab="users" />, admin: true },
  { pattern: "/admin/:tab", render: (p) => <Admin tab={p.tab as string} />, admin: true },
];

function Screen() {
  const { t } = useI18n();
  const { me } = useAuth();
  const loc = useLocation();
  for (const r of ROUTES) {
    const params = matchPath(r.pattern, loc.path);
    if (!params) continue;
    if (r.admin && me?.role !== "admin") {
      return (
        <main id="main" className="screen" tabIndex={-1}>
          <h1>{t("error.http.403")}</h1>
          <p>{t("admin.only")}</p>
        </main>
      );
    }
    return <>{r.render(params, loc.query)}</>;
  }
  return (
    <main id="main" className="screen" tabIndex={-1}>
      <h1>{t("notfound.title")}</h1>
      <p>{t("notfound.body")}</p>
    </main>
  );
}

function Shell() {
  const { me, loading } = useAuth();
  const { t } = useI18n();
  if (loading) {
    return (
      <p className="loading" role="status">
        {t("common.loading")}
      </p>
    );
  }
  if (!me) return <Login />;
  return (
    <>
      <a className="skip-link" href="#main">
        {t("common.skip")}
      </a>
      <Header />
      <Suspense fallback={<p className="loading" role="status">{t("common.loading")}</p>}>
        <Screen />
      </Suspense>
      <div className="stopbar-spacer" aria-hidden="true" />
      <StopBar />
    </>
  );
}

export function App() {
  return (
    <I18nProvider>
      <AuthProvider>
        <ActiveRobotProvider>
          <Shell />
        </ActiveRobotProvider>
      </AuthProvider>
    </I18nProvider>
  );
}
