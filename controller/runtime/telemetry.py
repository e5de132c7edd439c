"""The per-tick telemetry record handed to the optional sink (the link / spool consumes it).

Allocation-light: the runtime owns ONE :class:`TelemetryRecord` and overwrites its fields in
place every tick; the sink gets that object and must copy what it keeps (:meth:`snapshot`
returns an independent copy, :meth:`as_dict` a plain dict for the wire).

Fields (SI): t s (loop time), seq (tick number, monotonic), q_ref / q / qd (2,) rad, rad/s
(q and qd are the ESTIMATE; q_meas is the raw sensor angle), pressure (4,) Pa (NaN without
sensors), duty (8,) as written, u (4,) the controller's couple commands (NaN when no
controller ran), mode (therapy mode or ""), state (state machine), phase (approach / job /
hold / vent / ""), flags (bit per safety rule, see controller.runtime.safety.rule_bit),
breaches (this tick's breaches; empty tuple most ticks), compute_s (this tick's compute time).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.hardware.interface import SensorReading
from controller.runtime.safety import Breach

__all__ = ["TelemetryRecord", "TelemetrySink"]

FloatArray = npt.NDArray[np.float64]


def _nan(n: int) -> Callable[[], FloatArray]:
    return lambda: np.full(n, np.nan)


@dataclass(slots=True)
class TelemetryRecord:
    t: float = 0.0
    seq: int = 0
    q_ref: FloatArray = field(default_factory=_nan(2))
    q: FloatArray = field(default_factory=_nan(2))
    qd: FloatArray = field(default_factory=_nan(2))
    q_meas: FloatArray = field(default_factory=_nan(2))
    pressure: FloatArray = field(default_factory=_nan(4))
    duty: FloatArray = field(default_factory=lambda: np.zeros(8))
    u: FloatArray = field(default_factory=_nan(4))
    mode: str = ""
    state: str = ""
    phase: str = ""
    job_id: str = ""
    flags: int = 0
    breaches: tuple[Breach, ...] = ()
    compute_s: float = 0.0

    def fill(
        self,
        t: float,
        seq: int,
        q_ref: FloatArray | None,
        q: FloatArray,
        qd: FloatArray,
        reading: SensorReading,
        duty: FloatArray,
        u: FloatArray,
        flags: int,
        breaches: tuple[Breach, ...],
    ) -> None:
        """Overwrite the record in place (None -> NaN). ``a[...] = b`` copies like ``a[:] = b``
        at half the cost (no slice object)."""
        self.t = t
        self.seq = seq
        if q_ref is None:
            self.q_ref.fill(np.nan)
        else:
            self.q_ref[...] = q_ref
        self.q[...] = q
        self.qd[...] = qd
        self.q_meas[...] = reading.q
        if reading.pressure is None:
            self.pressure.fill(np.nan)
        else:
            self.pressure[...] = reading.pressure
        self.duty[...] = duty
        self.u[...] = u
        self.flags = flags
        self.breaches = breaches

    def clear(self, t: float, seq: int) -> None:
        """A tick without a sample (Fault): NaN measurements, closed valves."""
        self.t, self.seq = t, seq
        for a in (self.q_ref, self.q, self.qd, self.q_meas, self.pressure, self.u):
            a.fill(np.nan)
        self.duty.fill(0.0)
        self.flags, self.breaches = 0, ()

    def snapshot(self) -> TelemetryRecord:
        """An independent copy (arrays copied)."""
        return TelemetryRecord(
            self.t,
            self.seq,
            self.q_ref.copy(),
            self.q.copy(),
            self.qd.copy(),
            self.q_meas.copy(),
            self.pressure.copy(),
            self.duty.copy(),
            self.u.copy(),
            self.mode,
            self.state,
            self.phase,
            self.job_id,
            self.flags,
            self.breaches,
            self.compute_s,
        )

    def as_dict(self) -> dict[str, Any]:
        """Plain Python values (lists, floats, strings), NaN kept as float('nan')."""
        return {
            "t": self.t,
            "seq": self.seq,
            "q_ref": self.q_ref.tolist(),
            "q": self.q.tolist(),
            "qd": self.qd.tolist(),
            "q_meas": self.q_meas.tolist(),
            "pressure": self.pressure.tolist(),
            "duty": self.duty.tolist(),
            "u": self.u.tolist(),
            "mode": self.mode,
            "state": self.state,
            "phase": self.phase,
            "job_id": self.job_id,
            "flags": self.flags,
            "breaches": [
                {
                    "rule": b.rule,
                    "message": b.message,
                    "value": b.value,
                    "limit": b.limit,
                    "severity": b.severity.value,
                }
                for b in self.breaches
            ],
            "compute_s": self.compute_s,
        }


TelemetrySink = Callable[[TelemetryRecord], None]
