import { en, type MessageKey } from "./en";
import { it } from "./it";

export type Locale = "en" | "it";
export const LOCALES: readonly Locale[] = ["en", "it"];

const catalogs: Record<Locale, Record<MessageKey, string>> = { en, it };

/** Translate a key; falls back to English, then to the key itself. */
export function translate(locale: Locale, key: MessageKey): string {
  return catalogs[locale][key] ?? en[key] ?? key;
}

/** The browser's preferred supported locale. */
export function detectLocale(languages: readonly string[]): Locale {
  for (const lang of languages) {
    const base = lang.toLowerCase().split("-")[0];
    if (base === "it" || base === "en") return base;
  }
  return "en";
}

export type { MessageKey };
