import { afterEach, beforeEach, describe, expect, it } from "vitest";
import { act, cleanup, fireEvent, render, screen, waitFor } from "@testing-library/react";
import { useEffect } from "react";
import { setFetch } from "../api/client";
import { I18nProvider } from "../i18n/context";
import { ActiveRobotProvider, useActiveRobot } from "../lib/session";
import { StopBar } from "./StopBar";
import { fakeFetch, FakeSocket, installFakeSocket } from "../test/fakes";

function Activate({ sessionId }: { sessionId: string | null }) {
  const { setActive } = useActiveRobot();
  useEffect(() => setActive({ robotId: "r1", robotName: "Demo Pneumarm", sessionId }), [setActive, sessionId]);
  return <input aria-label="notes" />;
}

function setup(route: Parameters<typeof fakeFetch>[0], sessionId: string | null = "s1") {
  const f = fakeFetch(route);
  setFetch(f);
  render(
    <I18nProvider locale="en">
      <ActiveRobotProvider>
        <Activate sessionId={sessionId} />
        <StopBar />
      </ActiveRobotProvider>
    </I18nProvider>,
  );
  return f;
}

beforeEach(() => {
  installFakeSocket();
  window.history.replaceState(null, "", "/run?session=s1");
});
afterEach(cleanup);

describe("STOP bar", () => {
  it("is there without a robot in use, and then stops every robot of the clinic", async () => {
    const f = fakeFetch((url) => {
      if (url.startsWith("/api/v1/robots?")) return { body: { items: [{ id: "r1" }, { id: "r2" }, { id: "r3" }], total: 3, limit: 200, offset: 0 } };
      if (url.endsWith("/robots/r1/estop")) return { body: { robot_id: "r1", status: "acked", delivered: true, steps: [] } };
      if (url.endsWith("/robots/r2/estop")) return { body: { robot_id: "r2", status: "offline", delivered: false, steps: [] } };
      if (url.endsWith("/robots/r3/estop")) return { body: { robot_id: "r3", status: "acked", delivered: true, steps: [] } };
      return undefined;
    });
    setFetch(f);
    render(
      <I18nProvider locale="en">
        <ActiveRobotProvider>
          <StopBar />
        </ActiveRobotProvider>
      </I18nProvider>,
    );
    expect(screen.getByTestId("stop-target").textContent).toMatch(/STOP stops every robot of the clinic/);
    fireEvent.click(screen.getByRole("button", { name: "STOP" }));
    await screen.findByText("Stop sent to all 3 robots of the clinic: 2 confirmed, 1 not connected.");
    const urls = f.mock.calls.map((c) => String(c[0]));
    expect(urls[0]).toMatch(/^\/api\/v1\/robots\?/);
    expect(urls.slice(1).sort()).toEqual(["/api/v1/robots/r1/estop", "/api/v1/robots/r2/estop", "/api/v1/robots/r3/estop"]);
    expect(f.mock.calls.slice(1).every((c) => (c[1] as RequestInit).method === "POST")).toBe(true);
  });
  it("at rest an online robot that does not confirm is flagged; Space is not a STOP key then", async () => {
    const f = fakeFetch((url) => {
      if (url.startsWith("/api/v1/robots?")) return { body: { items: [{ id: "r1" }], total: 1, limit: 200, offset: 0 } };
      if (url.endsWith("/robots/r1/estop")) return { body: { robot_id: "r1", status: "timeout", delivered: false, steps: [] } };
      return undefined;
    });
    setFetch(f);
    render(
      <I18nProvider locale="en">
        <ActiveRobotProvider>
          <input type="checkbox" aria-label="tick" />
          <StopBar />
        </ActiveRobotProvider>
      </I18nProvider>,
    );
    const box = screen.getByLabelText("tick");
    box.focus();
    const space = fireEvent.keyDown(box, { key: " ", code: "Space" });
    expect(space).toBe(true); // not swallowed: Space ticks the box as usual
    expect(f).not.toHaveBeenCalled();
    fireEvent.keyDown(box, { key: "Escape" });
    await screen.findByText(/1 robot\(s\) did NOT confirm the stop/);
    expect(f).toHaveBeenCalledTimes(2);
  });
  it("the button e-stops the robot first, then the session, and shows the confirmation", async () => {
    const f = setup((url) => {
      if (url.endsWith("/robots/r1/estop")) return { body: { robot_id: "r1", status: "acked", delivered: true, round_trip_ms: 4.2, steps: [] } };
      if (url.endsWith("/sessions/s1/estop")) return { status: 409, body: { title: "Conflict", status: 409, detail: "already stopped", errors: [] } };
      return undefined;
    });
    fireEvent.click(await screen.findByRole("button", { name: "STOP" }));
    await screen.findByText("Robot stopped (confirmed in 4 ms).");
    const urls = f.mock.calls.map((c) => String(c[0]));
    expect(urls).toEqual(["/api/v1/robots/r1/estop", "/api/v1/sessions/s1/estop"]);
  });
  it("Escape stops even from a text field; a failure says: use the hardware button", async () => {
    const f = setup(() => ({ status: 503, body: { title: "Service Unavailable", status: 503, detail: "busy", errors: [] } }), null);
    const input = await screen.findByLabelText("notes");
    input.focus();
    fireEvent.keyDown(input, { key: "Escape" });
    await screen.findByText(/Press the red emergency button on the robot NOW/);
    expect(f).toHaveBeenCalledTimes(1);
  });
  it("an unconfirmed stop is flagged until the robot reports it stopped", async () => {
    setup((url) => (url.endsWith("/robots/r1/estop") ? { body: { robot_id: "r1", status: "timeout", delivered: false, steps: [] } } : { body: {} }));
    fireEvent.keyDown(document.body, { key: " ", code: "Space" });
    await screen.findByText(/has NOT confirmed the stop/);
    const sock = FakeSocket.all.find((s) => s.url.endsWith("/api/v1/live/robots/r1"));
    expect(sock).toBeDefined();
    act(() => sock?.emit({ type: "state", state: "estopped", session_id: "s1", t: 1, alarms: ["estop"], q: [0, 0] }));
    await waitFor(() => expect(screen.queryByText(/has NOT confirmed/)).toBeNull());
    expect(screen.getByText("Robot stopped (confirmed).")).toBeTruthy();
  });
  it("away from the runner, once the robot is at rest, it stays and then stops every robot", async () => {
    window.history.replaceState(null, "", "/patients");
    const f = setup((url) => {
      if (url.startsWith("/api/v1/robots?")) return { body: { items: [{ id: "r1" }], total: 1, limit: 200, offset: 0 } };
      if (url.endsWith("/robots/r1/estop")) return { body: { robot_id: "r1", status: "acked", delivered: true, steps: [] } };
      return { body: {} };
    });
    await screen.findByText("Robot: Demo Pneumarm");
    const sock = FakeSocket.all.find((s) => s.url.endsWith("/api/v1/live/robots/r1"));
    act(() => sock?.emit({ type: "state", state: "running", session_id: "s1", t: 1, alarms: [], q: [0, 0] }));
    expect(screen.getByText("Robot: Demo Pneumarm")).toBeTruthy(); // moving: it stays the target
    act(() => sock?.emit({ type: "state", state: "idle", session_id: null, t: 2, alarms: [], q: [0, 0] }));
    await waitFor(() => expect(screen.queryByText("Robot: Demo Pneumarm")).toBeNull());
    expect(screen.getByRole("button", { name: "STOP" })).toBeTruthy();
    fireEvent.keyDown(document.body, { key: " ", code: "Space" });
    expect(f).not.toHaveBeenCalled(); // Space is a STOP key only while a robot is in use
    fireEvent.keyDown(document.body, { key: "Escape" });
    await screen.findByText("Stop sent to the clinic's robot: confirmed.");
    expect(f.mock.calls.map((c) => String(c[0])).some((u) => u.endsWith("/sessions/s1/estop"))).toBe(false);
  });
});
