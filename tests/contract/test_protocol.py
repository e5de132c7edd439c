"""Wire protocol: every message round-trips, the schema is pinned by a snapshot, and bad input
is rejected with a ProtocolError naming what was wrong (never another exception)."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import TypeAdapter

from controller.protocol import (
    PROTOCOL_VERSION,
    TELEMETRY_CHANNELS,
    TELEMETRY_DTYPES,
    Ack,
    Capabilities,
    Command,
    Envelope,
    ErrorMsg,
    Event,
    Heartbeat,
    Hello,
    Job,
    Message,
    PatientInfo,
    ProtocolError,
    SpoolStatus,
    StateMsg,
    TelemetryBatch,
    Welcome,
    check_compatible,
    decode,
    encode,
    pack_channels,
    unpack_channels,
    upgrade_spooled,
)

SNAPSHOT = Path(__file__).with_name("protocol_schema.json")

CAPS = Capabilities(
    hardware="sim",
    has_pressure_sensors=True,
    control_rate_hz=500.0,
    controllers=("paper-fuzzy", "pid"),
    modes=("passive",),
)
ENV = Envelope(shoulder_min=-1.0, shoulder_max=1.0, elbow_min=0.1, elbow_max=2.0, max_ee_speed=0.1)


def _batch(n: int = 3, seq: int = 10) -> TelemetryBatch:
    cols = {name: [float(i) + 0.5 for i in range(n)] for name in TELEMETRY_CHANNELS}
    return TelemetryBatch(id=7, session_id="s1", seq_start=seq, n=n, channels=pack_channels(cols))


EXAMPLES: list[Message] = [
    Hello(
        id=1,
        protocol_version=PROTOCOL_VERSION,
        software_version="0.1.0",
        robot_id="r1",
        robot_config_version="2022.1",
        capabilities=CAPS,
        spool=(SpoolStatus(session_id="s1", first_unacked_seq=5, last_seq=9),),
    ),
    Welcome(
        id=1,
        protocol_version=1,
        server_version="0.1.0",
        heartbeat_interval_s=0.05,
        heartbeat_timeout_s=0.2,
    ),
    Job(
        id=2,
        job_id="j1",
        session_id="s1",
        trajectory={"kind": "circle", "radius": 0.15},
        timing={"max_speed": 0.1},
        mode="passive",
        controller="fuzzy-pd",
        envelope=ENV,
        patient=PatientInfo(body_mass=80, upper_arm_length=0.3, forearm_length=0.28),
        issued_at=1.0e9,
        expires_at=1.0e9 + 60,
    ),
    *[
        Command(id=3 + i, type=t, command_id=f"c{i}", issued_at=5.0)
        for i, t in enumerate(("arm", "start", "pause", "resume", "stop", "estop", "rearm"))
    ],
    Heartbeat(id=20, seq=4, t_sent=12.5),
    StateMsg(id=21, state="Running", session_id="s1", job_id="j1", t=3.0, q=(0.1, 0.2)),
    _batch(),
    Event(id=22, kind="limit_hit", priority="high", message="elbow ROM", t=2.0, data={"v": 1.0}),
    Ack(id=23, ref_id=7, session_id="s1", through_seq=12),
    ErrorMsg(id=24, code="malformed", message="bad", ref_id=3),
]


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: m.type)
def test_every_message_round_trips(msg: Message) -> None:
    assert decode(encode(msg)) == msg


def test_telemetry_channels_round_trip_time_float64_others_float32() -> None:
    batch = _batch(n=5)
    cols = unpack_channels(decode(encode(batch)))  # type: ignore[arg-type]
    assert cols["t"] == (0.5, 1.5, 2.5, 3.5, 4.5)
    assert set(cols) == set(TELEMETRY_CHANNELS)
    assert TELEMETRY_DTYPES["t"] == "<f8" and len(batch.channels["t"]) == 8 * 5
    assert {TELEMETRY_DTYPES[c] for c in TELEMETRY_CHANNELS if c != "t"} == {"<f4"}
    assert all(len(v) == 4 * 5 for k, v in batch.channels.items() if k != "t")


def test_telemetry_time_is_exact_at_30_minutes() -> None:
    """2 ms ticks near 1800 s stay distinct and exact to the microsecond (float32 steps by
    122 us there: v1 sent that)."""
    n = 100
    t = [1800.0 + 0.002 * i + 1e-6 for i in range(n)]
    cols: dict[str, list[float]] = {name: [0.0] * n for name in TELEMETRY_CHANNELS}
    cols["t"] = t
    b = TelemetryBatch(id=1, session_id="s", seq_start=0, n=n, channels=pack_channels(cols))
    back = unpack_channels(decode(encode(b)))["t"]  # type: ignore[arg-type]
    assert list(back) == t
    f32 = [struct.unpack("<f", struct.pack("<f", x))[0] for x in t]
    assert max(abs(a - b) for a, b in zip(f32, t, strict=True)) > 1e-5  # what v1 lost


def test_v1_telemetry_is_refused_and_a_v1_spool_is_upgraded() -> None:
    """A v1 frame (t as float32) is malformed for v2, naming the channel; a v1 frame left in
    a controller's spool is widened by upgrade_spooled before it is replayed."""
    good = _batch(n=4)
    v1 = good.model_dump()
    v1["channels"]["t"] = struct.pack("<4f", 0.5, 1.5, 2.5, 3.5)
    raw = msgpack.packb(v1, use_bin_type=True)
    with pytest.raises(ProtocolError, match="channel t: 16 bytes, expected 32") as exc:
        decode(raw)
    assert exc.value.code == "malformed"
    fixed = decode(upgrade_spooled(raw))
    assert isinstance(fixed, TelemetryBatch) and fixed == good
    current = encode(good)
    assert upgrade_spooled(current) == current  # v2 frames unchanged
    assert upgrade_spooled(b"\xc1junk") == b"\xc1junk"  # not judged here


@settings(max_examples=60, deadline=None)
@given(
    seq=st.integers(0, 2**40),
    values=st.lists(st.floats(width=32, allow_nan=False), min_size=1, max_size=50),
)
def test_telemetry_round_trip_property(seq: int, values: list[float]) -> None:
    cols = {name: values for name in TELEMETRY_CHANNELS}
    b = TelemetryBatch(
        id=1, session_id="s", seq_start=seq, n=len(values), channels=pack_channels(cols)
    )
    out = decode(encode(b))
    assert isinstance(out, TelemetryBatch) and out.seq_start == seq
    assert list(unpack_channels(out)["q_elbow"]) == values


def test_schema_snapshot() -> None:
    """The wire schema is part of the contract with deployed robots: any change must be a
    deliberate update of tests/contract/protocol_schema.json (and of PROTOCOL_VERSION when it
    is not backwards compatible). Regenerate with PNEUMARM_UPDATE_SNAPSHOT=1."""
    import os

    schema = TypeAdapter(Message).json_schema()
    schema["x-protocol-version"] = PROTOCOL_VERSION
    text = json.dumps(schema, indent=1, sort_keys=True) + "\n"
    if os.environ.get("PNEUMARM_UPDATE_SNAPSHOT") == "1" or not SNAPSHOT.exists():
        SNAPSHOT.write_text(text)
    assert SNAPSHOT.read_text() == text


@pytest.mark.parametrize(
    ("raw", "code", "needle"),
    [
        (b"\xc1", "malformed", "msgpack"),
        (msgpack.packb([1, 2]), "malformed", "map"),
        (msgpack.packb({"type": "nope", "id": 1}), "malformed", "type"),
        (
            msgpack.packb({"type": "heartbeat", "id": 1, "seq": -1, "t_sent": 0.0}),
            "malformed",
            "seq",
        ),
        (msgpack.packb({"type": "heartbeat", "id": 1, "seq": 1}), "malformed", "t_sent"),
        (
            msgpack.packb({"type": "heartbeat", "id": 1, "seq": 1, "t_sent": 0.0, "x": 1}),
            "malformed",
            "x",
        ),
        (b"\x00" * (4 * 1024 * 1024 + 1), "oversized", "exceeds"),
    ],
)
def test_bad_input_is_a_protocol_error(raw: bytes, code: str, needle: str) -> None:
    with pytest.raises(ProtocolError) as exc:
        decode(raw)
    assert exc.value.code == code
    assert needle in str(exc.value)
    # and the error can be sent back to the peer
    err = exc.value.to_message(msg_id=9)
    assert decode(encode(err)) == err


def test_telemetry_with_wrong_channel_length_is_rejected() -> None:
    good = _batch(n=3).model_dump()
    good["channels"]["q_elbow"] = struct.pack("<2f", 1.0, 2.0)
    with pytest.raises(ProtocolError, match="q_elbow"):
        decode(msgpack.packb(good, use_bin_type=True))


def test_telemetry_with_missing_channel_is_rejected() -> None:
    good = _batch(n=3).model_dump()
    del good["channels"]["t"]
    with pytest.raises(ProtocolError, match="missing"):
        decode(msgpack.packb(good, use_bin_type=True))


def test_envelope_rejects_non_finite_and_inverted() -> None:
    with pytest.raises(ValueError, match="finite"):
        Envelope(shoulder_min=-math.inf, shoulder_max=1, elbow_min=0, elbow_max=1, max_ee_speed=0.1)
    with pytest.raises(ValueError, match="exceed"):
        Envelope(shoulder_min=1, shoulder_max=0, elbow_min=0, elbow_max=1, max_ee_speed=0.1)


def test_handshake_refuses_other_major_versions_with_a_reason() -> None:
    hello = EXAMPLES[0]
    assert isinstance(hello, Hello)
    check_compatible(hello)
    old = hello.model_copy(update={"protocol_version": PROTOCOL_VERSION + 1})
    with pytest.raises(ProtocolError) as exc:
        check_compatible(old)
    assert exc.value.code == "incompatible"
    assert f"v{PROTOCOL_VERSION + 1}" in str(exc.value)


def test_a_v1_peer_is_refused_with_both_versions_named() -> None:
    """v2 changed the telemetry time to float64: a v1 controller (or server) is refused at the
    handshake, loudly, instead of having its telemetry rejected batch by batch."""
    assert PROTOCOL_VERSION == 2
    hello = EXAMPLES[0]
    assert isinstance(hello, Hello)
    with pytest.raises(ProtocolError) as exc:
        check_compatible(hello.model_copy(update={"protocol_version": 1}))
    assert exc.value.code == "incompatible"
    assert "v1" in str(exc.value) and "v2" in str(exc.value) and "upgrade" in str(exc.value)


def test_decode_rejects_text_frames() -> None:
    with pytest.raises(ProtocolError, match="binary"):
        decode("hello")  # type: ignore[arg-type]
