// The STOP keys of the console (installed by the STOP bar on every screen once logged in).
//
// - Escape ALWAYS stops: in any field, with any modifier, also while an IME composes.
// - Space stops while a robot is in use (the STOP bar names it), EXCEPT while the focus is in
//   a field where Space types a character (text-like <input>s, <textarea>, contenteditable);
//   there it types the space, and Escape is the key.
//   Everywhere else Space stops INSTEAD of doing its usual job: a focused button (say "Start")
//   or checkbox is never activated by Space while STOP is armed, so a key meant as "stop" can
//   never start or resume motion.
// The listener runs in the capture phase on window, before any element's own handler, and
// swallows the keys it acts on. Auto-repeat of a held key is swallowed without a second stop.
// With no robot in use Space keeps its usual job (ticking a checkbox, pressing a button: the
// keyboard user's only way to do that), and Escape with the STOP button stop every robot.
import { useEffect, useRef } from "react";

/** <input> types in which Space types a character. */
const TEXT_INPUT_TYPES = new Set([
  "text", "search", "email", "password", "tel", "url", "number", "date", "datetime-local",
  "time", "month", "week", "",
]);

/** Whether `el` is a field where Space types (so Space must not stop there). */
export function isTextEntry(el: EventTarget | null): boolean {
  if (!el || typeof (el as Element).tagName !== "string") return false;
  const node = el as HTMLElement;
  const tag = node.tagName.toLowerCase();
  if (tag === "textarea") return !(node as HTMLTextAreaElement).readOnly;
  if (tag === "input") {
    const input = node as HTMLInputElement;
    return TEXT_INPUT_TYPES.has((input.getAttribute("type") ?? "").toLowerCase()) && !input.readOnly;
  }
  return node.isContentEditable === true || node.getAttribute?.("contenteditable") === "true";
}

export type StopKeyVerdict = "stop" | "swallow" | "ignore";

export interface KeyLike {
  key: string;
  code?: string;
  repeat?: boolean;
  isComposing?: boolean;
  target: EventTarget | null;
}

/** What a keydown means: "stop" (act), "swallow" (a repeat of a STOP key: eat it, do not act
 * again), "ignore" (not ours: let it through). With `space` false only Escape is a STOP key. */
export function stopKeyVerdict(e: KeyLike, space = true): StopKeyVerdict {
  const isEscape = e.key === "Escape" || e.key === "Esc" || e.code === "Escape";
  const isSpace = e.key === " " || e.key === "Spacebar" || e.code === "Space";
  if (isEscape) return e.repeat ? "swallow" : "stop";
  if (isSpace) {
    if (!space || isTextEntry(e.target) || e.isComposing) return "ignore";
    return e.repeat ? "swallow" : "stop";
  }
  return "ignore";
}

/** Install the STOP keys while `enabled`; `onStop` is called once per key press. `space`:
 * whether Space is a STOP key too (Escape always is). */
export function useStopKeys(onStop: () => void, enabled = true, space = true): void {
  const cb = useRef(onStop);
  cb.current = onStop;
  useEffect(() => {
    if (!enabled) return;
    const handler = (e: KeyboardEvent) => {
      const verdict = stopKeyVerdict(e, space);
      if (verdict === "ignore") return;
      e.preventDefault();
      e.stopPropagation();
      if (verdict === "stop") cb.current();
    };
    // keyup of Space would "click" a focused button in some browsers: swallow it too
    const up = (e: KeyboardEvent) => {
      if (space && (e.key === " " || e.code === "Space") && !isTextEntry(e.target)) {
        e.preventDefault();
        e.stopPropagation();
      }
    };
    window.addEventListener("keydown", handler, { capture: true });
    window.addEventListener("keyup", up, { capture: true });
    return () => {
      window.removeEventListener("keydown", handler, { capture: true });
      window.removeEventListener("keyup", up, { capture: true });
    };
  }, [enabled, space]);
}
