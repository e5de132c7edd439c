import { en, type MessageKey } from "./en";
import { it } from "./it";

export type Locale = "en" | "it";
export const LOCALES: readonly Locale[] = ["en", "it"];
/** BCP 47 tags for Intl (dates and numbers). */
export const INTL_TAG: Record<Locale, string> = { en: "en-GB", it: "it-IT" };

const catalogs: Record<Locale, Record<MessageKey, string>> = { en, it };

export type Vars = Readonly<Record<string, string | number>>;

/** Translate a key; falls back to English, then to the key itself. `{name}` placeholders are
 * replaced by `vars[name]` (numbers should be formatted by the caller, see lib/units). */
export function translate(locale: Locale, key: MessageKey, vars?: Vars): string {
  const text = catalogs[locale][key] ?? en[key] ?? key;
  if (!vars) return text;
  return text.replace(/\{(\w+)\}/g, (whole, name: string) =>
    name in vars ? String(vars[name]) : whole,
  );
}

/** The browser's preferred supported locale. */
export function detectLocale(languages: readonly string[]): Locale {
  for (const lang of languages) {
    const base = lang.toLowerCase().split("-")[0];
    if (base === "it" || base === "en") return base;
  }
  return "en";
}

/** Whether a string is a message key (for keys built at run time, e.g. from a status). */
export function isMessageKey(key: string): key is MessageKey {
  return Object.prototype.hasOwnProperty.call(en, key);
}

export type { MessageKey };
