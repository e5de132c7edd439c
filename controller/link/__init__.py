"""The controller's link to the console server (issue 5): a WebSocket client
(:mod:`controller.link.client`), the agent that glues it to the runtime
(:mod:`controller.link.agent`), the real-time loop thread (:mod:`controller.link.control`),
telemetry handoff and uplink (:mod:`controller.link.telemetry`, :mod:`controller.link.uplink`)
and local job planning (:mod:`controller.link.jobs`).

``controller.link.build`` assembles a whole controller process from options (used by
``pneumarm controller``).
"""
