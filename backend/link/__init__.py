"""The robot link: the controllers' WebSocket endpoint, command dispatch, telemetry ingest and
liveness (issue 5, server side)."""
