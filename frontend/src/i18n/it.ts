import type { MessageKey } from "./en";

// Italian messages: the robot's home is Italy. Same keys as en.ts (the compiler checks).
export const it: Record<MessageKey, string> = {
  "app.title": "Console Pneumarm",
  "login.title": "Accedi",
  "login.email": "Email",
  "login.password": "Password",
  "login.submit": "Accedi",
  "login.failed": "Email o password errate.",
  "stop.button": "STOP",
  "stop.hint": "Ferma subito il robot (Spazio o Esc)",
  "units.deg": "°",
  "units.mm": "mm",
  "units.s": "s",
  "lang.label": "Lingua",
};
