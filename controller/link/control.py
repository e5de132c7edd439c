"""The real-time control loop in its own thread (the asyncio side does the I/O).

:class:`ControlThread` runs :meth:`controller.runtime.loop.Runtime.run` on the wall clock at the
runtime's rate until told to stop. The thread does no I/O of its own: the runtime reads and
writes the hardware, its telemetry sink (controller.link.telemetry.TelemetryRing) copies into a
preallocated ring, and its event callback puts small tuples on a ``queue.SimpleQueue``.

If the loop ever raises (a bug: hardware errors are already Faults inside the runtime), the
hardware is deactivated (every valve closed) before the thread ends, and ``crashed`` says why;
``on_exit`` is called in every case, so the process can report and exit.

Python threads share one interpreter lock: a busy asyncio thread delays the control thread by
up to the interpreter's switch interval (5 ms by default, longer than a 2 ms period).
:func:`tighten_switch_interval` lowers it for the whole process (the controller process calls
it; 0.5 ms keeps the loop within its overrun tolerance while the link replays telemetry).
"""

from __future__ import annotations

import logging
import sys
import threading
from collections.abc import Callable

from controller.runtime.loop import Runtime

__all__ = ["ControlThread", "tighten_switch_interval"]

log = logging.getLogger("pneumarm.controller.loop")


def tighten_switch_interval(seconds: float = 0.0005) -> float:
    """Set the interpreter's thread switch interval to at most ``seconds``; returns the old."""
    old = sys.getswitchinterval()
    if seconds < old:
        sys.setswitchinterval(seconds)
    return old


class ControlThread:
    """Runs ``runtime`` at its fixed rate in a daemon thread (see the module docstring)."""

    def __init__(self, runtime: Runtime, on_exit: Callable[[str], None] | None = None) -> None:
        self.runtime = runtime
        self.on_exit = on_exit
        self.crashed = ""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, name="pneumarm-control", daemon=True)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Ask the loop to stop after its current tick and wait for it (valves closed)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _main(self) -> None:
        rt = self.runtime
        why = "stopped"
        try:
            rt.run(until=lambda _r: self._stop.is_set())
        except BaseException as exc:  # a bug in the loop: close the valves, then report
            self.crashed = why = f"control loop crashed: {type(exc).__name__}: {exc}"
            log.critical("%s", why, exc_info=exc)
        finally:
            rt.shutdown()
            if self.on_exit is not None:
                try:
                    self.on_exit(why)
                except Exception:  # the callback must not hide the shutdown
                    log.exception("control thread exit callback failed")
