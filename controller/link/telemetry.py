"""Telemetry from the control thread to the link: a preallocated ring and the batch builder.

:class:`TelemetryRing` is the runtime's telemetry sink. It runs IN THE CONTROL THREAD, once per
tick: no I/O, no locks, no allocation on the per-tick path (a few in-place numpy copies into a
preallocated row). It is a single-producer / single-consumer ring: the control thread writes
row ``head % capacity`` and then advances ``head``; the asyncio side (:meth:`TelemetryRing.drain`)
copies the rows between its ``tail`` and ``head`` (CPython's GIL orders these plain attribute
reads and writes). If the consumer falls more than ``capacity`` rows behind, the oldest rows are
overwritten and counted in :attr:`TelemetryRing.overruns` (at 500 Hz the default capacity is
131 s: the consumer drains every 100 ms and only spools to a local file, so this is a
diagnostic, not an expected path).

Sessions: a job names the console's session. Recording of a session begins on the first tick in
``running`` with that job loaded (:meth:`TelemetryRing.expect`), and ends on the first tick
without it (back in ``idle``: the job is dropped; that tick is recorded too). Holding, EStopped,
Paused, Armed after a re-arm, Fault: all recorded. Each sample gets the next sequence number of
its session (from 0, or from where an earlier recording of the same session stopped), and its
``t`` is seconds since the session's first running tick, kept in float64 from the tick to the
wire (protocol v2; float32 would step by 122 us at 30 min).

Channels are :data:`controller.protocol.TELEMETRY_CHANNELS`. ``q_*`` is the raw measured angle,
``qd_*`` the estimate, ``u_*`` the couple command actually WRITTEN (supply duty minus exhaust
duty: the stop policy's vent shows as negative values), ``state`` the code of
:data:`STATE_CODES`, ``safety`` the rule bit field, ``q_true_*`` the twin's hidden truth when a
truth source is given (NaN otherwise).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.protocol import TELEMETRY_CHANNELS, TelemetryBatch
from controller.runtime.states import State
from controller.runtime.telemetry import TelemetryRecord

__all__ = [
    "STATE_CODES",
    "Segment",
    "TelemetryRing",
    "TruthSource",
    "make_batches",
]

FloatArray = npt.NDArray[np.float64]

#: Runtime state -> the ``state`` channel's code (the order of controller.runtime.states.State).
STATE_CODES: dict[str, int] = {s.value: i for i, s in enumerate(State)}

#: Fills the (2,) array it is given with the true joint angles (rad), or returns False.
TruthSource = Callable[[FloatArray], bool]

N_CHANNELS = len(TELEMETRY_CHANNELS)
_C = {name: i for i, name in enumerate(TELEMETRY_CHANNELS)}
_T, _QREF, _Q, _QD = _C["t"], _C["q_ref_shoulder"], _C["q_shoulder"], _C["qd_shoulder"]
_P, _U, _STATE, _SAFETY = _C["p_sh_flex"], _C["u_sh_flex"], _C["state"], _C["safety"]
_QTRUE = _C["q_true_shoulder"]
assert (_C["q_ref_elbow"], _C["p_el_ext"], _C["u_el_ext"]) == (_QREF + 1, _P + 3, _U + 3)


@dataclass(frozen=True, slots=True)
class Segment:
    """Consecutive samples of one session: ``data`` (n, N_CHANNELS) float32 in the order of
    TELEMETRY_CHANNELS, sequence numbers ``seq_start .. seq_start + n - 1``; ``t`` (n,) the
    exact float64 times (None: the float32 ``t`` column of ``data``)."""

    session_id: str
    seq_start: int
    data: npt.NDArray[np.float32]
    t: FloatArray | None = None

    @property
    def n(self) -> int:
        return int(self.data.shape[0])


class TelemetryRing:
    """The runtime's telemetry sink and the handoff to the link (see the module doc)."""

    def __init__(self, capacity: int = 1 << 16, truth: TruthSource | None = None) -> None:
        if capacity < 16:
            raise ValueError(f"telemetry ring capacity must be >= 16, got {capacity}")
        self.capacity = capacity
        self._data = np.full((capacity, N_CHANNELS), np.nan, dtype=np.float32)
        self._t = np.zeros(capacity, dtype=np.float64)  # exact times (the data column is f32)
        self._seq = np.zeros(capacity, dtype=np.int64)
        self._slot = np.zeros(capacity, dtype=np.int32)
        self._truth = truth
        self._qtrue = np.full(2, np.nan)
        self.head = 0  # rows written (producer: control thread)
        self.tail = 0  # rows consumed (consumer: asyncio side)
        self.overruns = 0
        # session bookkeeping (slot = index into _sessions; only the producer appends)
        self._sessions: list[str] = []
        self._want: tuple[str, str, int] | None = None  # (job id, session id, first seq)
        self._active = -1
        self._active_job = ""
        self._next = 0
        self._t0 = 0.0
        self.next_seq: dict[str, int] = {}  # session -> next seq (written by the producer)
        self._t0_of: dict[str, float] = {}

    # ------------------------------------------------------------------ the link's side

    def expect(self, job_id: str, session_id: str, first_seq: int = 0) -> None:
        """Record ``session_id`` once job ``job_id`` runs (numbering from ``first_seq`` or from
        where an earlier recording of the session stopped, whichever is later)."""
        self._want = (job_id, session_id, first_seq)

    @property
    def recording(self) -> str | None:
        """The session being recorded now, or None."""
        a = self._active
        return self._sessions[a] if a >= 0 else None

    def recorded(self) -> dict[str, int]:
        """Samples recorded so far per session (the next sequence number of each)."""
        out = dict(self.next_seq)
        a = self._active
        if a >= 0:
            out[self._sessions[a]] = self._next
        return out

    def session_time(self, t: float) -> float:
        """Runtime time ``t`` (s) as seconds since the recorded session's start (``t`` itself
        when no session is recorded)."""
        return t - self._t0 if self._active >= 0 else t

    # ------------------------------------------------------------------ the control thread

    def __call__(self, rec: TelemetryRecord) -> None:
        """The sink: called by the runtime after every tick, in the control thread."""
        if self._active < 0:
            want = self._want
            if want is None or rec.state != "running" or rec.job_id != want[0]:
                return
            self._begin(want, rec.t)
        ending = rec.state == "idle" or rec.job_id != self._active_job
        i = self.head % self.capacity
        row = self._data[i]
        t = rec.t - self._t0
        self._t[i] = t
        row[_T] = t
        row[_QREF : _QREF + 2] = rec.q_ref
        row[_Q : _Q + 2] = rec.q_meas
        row[_QD : _QD + 2] = rec.qd
        row[_P : _P + 4] = rec.pressure
        d = rec.duty
        np.subtract(d[0::2], d[1::2], out=row[_U : _U + 4], casting="same_kind")
        row[_STATE] = STATE_CODES.get(rec.state, -1)
        row[_SAFETY] = rec.flags
        truth = self._truth
        if truth is not None and truth(self._qtrue):
            row[_QTRUE : _QTRUE + 2] = self._qtrue
        else:
            row[_QTRUE : _QTRUE + 2] = np.nan
        self._seq[i] = self._next
        self._slot[i] = self._active
        self._next += 1
        self.head += 1
        if ending:
            self._end()

    def _begin(self, want: tuple[str, str, int], t: float) -> None:
        job_id, sid, first = want
        self._sessions.append(sid)
        self._active = len(self._sessions) - 1
        self._active_job = job_id
        self._next = max(first, self.next_seq.get(sid, 0))
        t0 = self._t0_of.get(sid)
        if t0 is None:
            t0 = self._t0_of[sid] = t
        self._t0 = t0

    def _end(self) -> None:
        sid = self._sessions[self._active]
        self.next_seq[sid] = self._next
        if self._want is not None and self._want[0] == self._active_job:
            self._want = None
        self._active = -1
        self._active_job = ""

    # ------------------------------------------------------------------ the consumer

    def drain(self) -> list[Segment]:
        """Every row written since the last drain, as segments of consecutive samples of one
        session (copies; the ring can be overwritten afterwards)."""
        head = self.head
        tail = self.tail
        cap = self.capacity
        if head - tail > cap:
            self.overruns += head - tail - cap
            tail = head - cap
        n = head - tail
        if n <= 0:
            return []
        idx = np.arange(tail, head) % cap
        data = self._data[idx]  # fancy indexing copies
        times = self._t[idx]
        seq = self._seq[idx]
        slot = self._slot[idx]
        if self.head - tail > cap:  # the producer lapped us while we copied
            lost = self.head - tail - cap
            self.overruns += lost
            data, times, seq, slot = data[lost:], times[lost:], seq[lost:], slot[lost:]
        self.tail = head
        if data.shape[0] == 0:
            return []
        # split where the session changes or the numbering is not consecutive
        brk = np.flatnonzero((np.diff(slot) != 0) | (np.diff(seq) != 1)) + 1
        out: list[Segment] = []
        for a, b in zip(np.r_[0, brk], np.r_[brk, data.shape[0]], strict=True):
            sid = self._sessions[int(slot[a])]
            out.append(Segment(sid, int(seq[a]), data[a:b], times[a:b]))
        return out


def make_batches(
    segments: list[Segment], next_id: Callable[[], int], max_samples: int = 1000
) -> list[TelemetryBatch]:
    """TelemetryBatch messages of at most ``max_samples`` samples for ``segments``.

    Infinite values become NaN (the server stores NaN as "not measured" and rejects infinity,
    which would stall the session's acknowledgements). ``t`` goes as float64 (protocol v2)."""
    out: list[TelemetryBatch] = []
    for seg in segments:
        data = seg.data
        bad = np.isinf(data)
        if bad.any():
            data = np.where(bad, np.float32(np.nan), data)
        times = seg.t if seg.t is not None else data[:, _T].astype(np.float64)
        for a in range(0, seg.n, max_samples):
            part = data[a : a + max_samples]
            n = int(part.shape[0])
            cols = np.ascontiguousarray(part.T, dtype="<f4")
            channels = {name: cols[k].tobytes() for k, name in enumerate(TELEMETRY_CHANNELS)}
            channels["t"] = np.ascontiguousarray(times[a : a + max_samples], dtype="<f8").tobytes()
            out.append(
                TelemetryBatch(
                    id=next_id(),
                    session_id=seg.session_id,
                    seq_start=seg.seq_start + a,
                    n=n,
                    channels=channels,
                )
            )
    return out
