import { createContext, useCallback, useContext, useMemo, useState, type ReactNode } from "react";
import { detectLocale, translate, type Locale, type MessageKey, type Vars } from "./index";
import { setProblemLocale } from "../api/problem";

const STORAGE_KEY = "pneumarm.locale";

export interface I18n {
  locale: Locale;
  setLocale: (l: Locale) => void;
  t: (key: MessageKey, vars?: Vars) => string;
}

const I18nContext = createContext<I18n | null>(null);

function initialLocale(): Locale {
  try {
    const saved = window.localStorage.getItem(STORAGE_KEY);
    if (saved === "en" || saved === "it") return saved;
  } catch {
    /* storage disabled: use the browser's languages */
  }
  return detectLocale(typeof navigator === "undefined" ? [] : navigator.languages);
}

export function I18nProvider({ children, locale: fixed }: { children: ReactNode; locale?: Locale }) {
  const [locale, setState] = useState<Locale>(() => fixed ?? initialLocale());
  const setLocale = useCallback((l: Locale) => {
    setState(l);
    try {
      window.localStorage.setItem(STORAGE_KEY, l);
    } catch {
      /* not persisted */
    }
    document.documentElement.lang = l;
  }, []);
  const value = useMemo<I18n>(
    () => ({ locale, setLocale, t: (key, vars) => translate(locale, key, vars) }),
    [locale, setLocale],
  );
  if (typeof document !== "undefined") document.documentElement.lang = locale;
  setProblemLocale(locale);
  return <I18nContext.Provider value={value}>{children}</I18nContext.Provider>;
}

export function useI18n(): I18n {
  const ctx = useContext(I18nContext);
  if (!ctx) throw new Error("useI18n outside I18nProvider");
  return ctx;
}
