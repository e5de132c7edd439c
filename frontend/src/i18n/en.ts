// English messages. Every user-visible string of the console lives in a message file.
export const en = {
  "app.title": "Pneumarm console",
  "login.title": "Sign in",
  "login.email": "Email",
  "login.password": "Password",
  "login.submit": "Sign in",
  "login.failed": "Email or password is wrong.",
  "stop.button": "STOP",
  "stop.hint": "Stops the robot now (Space or Escape)",
  "units.deg": "deg",
  "units.mm": "mm",
  "units.s": "s",
  "lang.label": "Language",
} as const;

export type MessageKey = keyof typeof en;
