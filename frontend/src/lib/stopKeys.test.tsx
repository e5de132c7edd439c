import { describe, expect, it, vi } from "vitest";
import { fireEvent, render } from "@testing-library/react";
import { isTextEntry, stopKeyVerdict, useStopKeys } from "./stopKeys";

function el(html: string): HTMLElement {
  const d = document.createElement("div");
  d.innerHTML = html;
  return d.firstElementChild as HTMLElement;
}

describe("stopKeyVerdict", () => {
  it("Escape always stops, also in text fields and while composing", () => {
    for (const target of [document.body, el("<input type=text>"), el("<textarea></textarea>"), el("<select></select>")]) {
      expect(stopKeyVerdict({ key: "Escape", target })).toBe("stop");
    }
    expect(stopKeyVerdict({ key: "Escape", target: el("<input>"), isComposing: true })).toBe("stop");
    expect(stopKeyVerdict({ key: "Esc", target: document.body })).toBe("stop");
  });
  it("Space stops except where it types a character", () => {
    expect(stopKeyVerdict({ key: " ", code: "Space", target: document.body })).toBe("stop");
    expect(stopKeyVerdict({ key: " ", target: el("<button>Start</button>") })).toBe("stop");
    expect(stopKeyVerdict({ key: " ", target: el("<input type=checkbox>") })).toBe("stop");
    expect(stopKeyVerdict({ key: " ", target: el("<select></select>") })).toBe("stop");
    expect(stopKeyVerdict({ key: " ", target: el("<input type=text>") })).toBe("ignore");
    expect(stopKeyVerdict({ key: " ", target: el("<input>") })).toBe("ignore");
    expect(stopKeyVerdict({ key: " ", target: el("<textarea></textarea>") })).toBe("ignore");
    expect(stopKeyVerdict({ key: " ", target: el("<div contenteditable=true></div>") })).toBe("ignore");
    // a read-only text field does not type: Space stops there
    expect(stopKeyVerdict({ key: " ", target: el("<input type=text readonly>") })).toBe("stop");
  });
  it("with Space off (no robot in use) only Escape is a STOP key", () => {
    expect(stopKeyVerdict({ key: " ", code: "Space", target: el("<button>Save</button>") }, false)).toBe("ignore");
    expect(stopKeyVerdict({ key: " ", repeat: true, target: document.body }, false)).toBe("ignore");
    expect(stopKeyVerdict({ key: "Escape", target: el("<input type=checkbox>") }, false)).toBe("stop");
  });
  it("swallows auto-repeat without a second stop and ignores other keys", () => {
    expect(stopKeyVerdict({ key: "Escape", repeat: true, target: document.body })).toBe("swallow");
    expect(stopKeyVerdict({ key: " ", repeat: true, target: document.body })).toBe("swallow");
    expect(stopKeyVerdict({ key: "Enter", target: document.body })).toBe("ignore");
    expect(stopKeyVerdict({ key: "s", target: document.body })).toBe("ignore");
  });
  it("knows text fields", () => {
    expect(isTextEntry(el("<input type=number>"))).toBe(true);
    expect(isTextEntry(el("<input type=range>"))).toBe(false);
    expect(isTextEntry(null)).toBe(false);
  });
});

function Harness({ onStop, onStart, enabled = true }: { onStop: () => void; onStart: () => void; enabled?: boolean }) {
  useStopKeys(onStop, enabled);
  return (
    <div>
      <button type="button" onClick={onStart} onKeyDown={(e) => e.key === " " && onStart()}>Start</button>
      <input aria-label="notes" type="text" />
    </div>
  );
}

describe("useStopKeys", () => {
  it("Space on a focused Start button stops instead of starting", () => {
    const onStop = vi.fn();
    const onStart = vi.fn();
    const { getByText } = render(<Harness onStop={onStop} onStart={onStart} />);
    const start = getByText("Start");
    start.focus();
    const ev = fireEvent.keyDown(start, { key: " ", code: "Space" });
    fireEvent.keyUp(start, { key: " ", code: "Space" });
    expect(onStop).toHaveBeenCalledTimes(1);
    expect(onStart).not.toHaveBeenCalled();
    expect(ev).toBe(false); // default prevented
  });
  it("Escape in a text field stops; Space there types", () => {
    const onStop = vi.fn();
    const { getByLabelText } = render(<Harness onStop={onStop} onStart={() => {}} />);
    const input = getByLabelText("notes");
    expect(fireEvent.keyDown(input, { key: " ", code: "Space" })).toBe(true);
    expect(onStop).not.toHaveBeenCalled();
    fireEvent.keyDown(input, { key: "Escape", code: "Escape" });
    expect(onStop).toHaveBeenCalledTimes(1);
  });
  it("a held key stops once; nothing happens while disabled", () => {
    const onStop = vi.fn();
    const { rerender } = render(<Harness onStop={onStop} onStart={() => {}} />);
    fireEvent.keyDown(document.body, { key: "Escape" });
    fireEvent.keyDown(document.body, { key: "Escape", repeat: true });
    fireEvent.keyDown(document.body, { key: "Escape", repeat: true });
    expect(onStop).toHaveBeenCalledTimes(1);
    rerender(<Harness onStop={onStop} onStart={() => {}} enabled={false} />);
    fireEvent.keyDown(document.body, { key: "Escape" });
    expect(onStop).toHaveBeenCalledTimes(1);
  });
});
