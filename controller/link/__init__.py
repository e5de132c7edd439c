"""The controller's link to the console server (issue 5).

- :mod:`controller.link.client`: the WebSocket client (token, Hello / Welcome, validation of
  every inbound frame, heartbeats, reconnect with backoff and jitter);
- :mod:`controller.link.agent`: the glue between the link and the runtime (jobs planned and
  re-validated locally, commands -> state-machine transitions, the heartbeat watchdog feed);
- :mod:`controller.link.control`: the real-time loop in its own thread;
- :mod:`controller.link.telemetry` / :mod:`controller.link.uplink`: the lock-free handoff from
  the control thread, and spool-before-send telemetry with replay after a reconnect;
- :mod:`controller.link.report`: StateMsg and Event for the console;
- :mod:`controller.link.jobs`: a protocol Job -> a runtime Job (planning, feasibility);
- :mod:`controller.link.build`: a whole controller process from options (``pneumarm
  controller``); :mod:`controller.link.testing`: a fake console for tests and benchmarks.
"""
