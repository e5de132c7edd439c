"""Live 3D view of the arm (issue 6): one Viser server per robot inside the console process,
bound to 127.0.0.1 and reached only through the console's authenticated proxy.

- :mod:`backend.viz.scene`: the arm scene built from the robot config (frames, colours, names);
- :mod:`backend.viz.feed`: live poses from the :class:`backend.live.bus.LiveBus` (paced, coalesced);
- :mod:`backend.viz.playback`, :mod:`backend.viz.preview`, :mod:`backend.viz.replay`: exercise
  preview and session replay on a ghost arm;
- :mod:`backend.viz.server`: the servers' lifecycle (:class:`VizHub`, :func:`get_viz`);
- :mod:`backend.viz.proxy` + :mod:`backend.viz.router`: the page, the WebSocket bridge (share
  messages dropped) and the REST controls.

See docs/viz.md.
"""
