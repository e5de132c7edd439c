import { useState } from "react";
import { detectLocale, translate, type Locale } from "./i18n";

/** The console shell. Screens arrive with issue 7; this is the build pipeline's first page. */
export function App() {
  const [locale] = useState<Locale>(() => detectLocale(navigator.languages));
  return (
    <main>
      <h1>{translate(locale, "app.title")}</h1>
    </main>
  );
}
