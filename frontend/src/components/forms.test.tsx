import { afterEach, describe, expect, it, vi } from "vitest";
import { cleanup, fireEvent, render, screen } from "@testing-library/react";
import { ApiError } from "../api/problem";
import { I18nProvider } from "../i18n/context";
import { AlarmBanner } from "./AlarmBanner";
import { NumberField, ProblemAlert, TextField } from "./forms";

afterEach(cleanup);

describe("form controls", () => {
  it("label the input and tie the error to it", () => {
    const onValue = vi.fn();
    render(<I18nProvider locale="en"><NumberField label="Body mass" unit="kg" hint="20 to 250" value="300" onValue={onValue} error="at most 250" /></I18nProvider>);
    const input = screen.getByLabelText("Body mass");
    expect(input.getAttribute("aria-invalid")).toBe("true");
    const described = (input.getAttribute("aria-describedby") ?? "").split(" ");
    expect(described.map((id) => document.getElementById(id)?.textContent)).toEqual(["20 to 250", "at most 250"]);
    fireEvent.change(input, { target: { value: "70" } });
    expect(onValue).toHaveBeenCalledWith("70");
  });
  it("no error: not invalid", () => {
    render(<TextField label="Name" value="" onValue={() => {}} />);
    expect(screen.getByLabelText("Name").getAttribute("aria-invalid")).toBeNull();
  });
  it("a problem shows its detail and the messages no field shows", () => {
    const e = new ApiError(422, {
      type: "x", title: "Validation Failed", status: 422, detail: "invalid", instance: null, field: null, request_id: null,
      errors: [{ loc: "body.name", message: "required", type: "missing" }, { loc: "body.items.0.exercise_id", message: "not yours", type: "x" }],
    });
    render(<I18nProvider locale="it"><ProblemAlert error={e} placed={["name"]} /></I18nProvider>);
    const alert = screen.getByRole("alert");
    expect(alert.textContent).toContain("Alcuni valori vanno corretti.");
    expect(alert.textContent).toContain("items.0.exercise_id: not yours");
    expect(alert.textContent).not.toContain("required");
  });
});

describe("alarm banner", () => {
  it("shows the highest priority first, announced as an alert, and acknowledges", () => {
    const onAck = vi.fn();
    const alarms = [
      { id: "a", priority: "low" as const, code: "ee_speed", message: "", at: 3, active: true },
      { id: "b", priority: "high" as const, code: "fault", message: "valve driver failed", at: 1, active: false },
      { id: "c", priority: "medium" as const, code: "tracking_error", message: "", at: 2, active: true },
    ];
    render(<I18nProvider locale="en"><AlarmBanner alarms={alarms} acknowledged={new Set()} onAck={onAck} /></I18nProvider>);
    const top = screen.getByRole("alert");
    expect(top.textContent).toContain("High priority");
    expect(top.textContent).toContain("valve driver failed");
    const rest = screen.getAllByRole("listitem").map((li) => li.textContent);
    expect(rest[0]).toContain("Medium priority");
    expect(rest[0]).toContain("does not follow the planned movement");
    expect(rest[1]).toContain("Low priority");
    fireEvent.click(screen.getAllByRole("button", { name: "Acknowledge" })[0]!);
    expect(onAck).toHaveBeenCalledWith("b");
  });
  it("is gone when everything is acknowledged", () => {
    const { container } = render(<I18nProvider locale="en"><AlarmBanner alarms={[{ id: "x", priority: "high", code: "estop", message: "", at: 0, active: true }]} acknowledged={new Set(["x"])} onAck={() => {}} /></I18nProvider>);
    expect(container.textContent).toBe("");
  });
});
