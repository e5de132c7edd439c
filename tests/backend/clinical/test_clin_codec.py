"""Telemetry chunk codec: round trip (hypothesis), NaN masks, errors, and the bytes per sample
on realistic synthetic data (a size, not a time)."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from backend.telemetry import codec
from backend.telemetry.channels import CHANNEL_BY_NAME, CHANNELS, DATA_CHANNELS
from backend.telemetry.codec import CodecError, SampleBlock, decode_chunk, encode_chunk
from backend.telemetry.synthetic import synthetic_session

BYTES_PER_SAMPLE_BUDGET = 24.0


def _close(a: SampleBlock, b: SampleBlock) -> None:
    np.testing.assert_array_equal(a.seq, b.seq)
    np.testing.assert_allclose(a.t, b.t, atol=0.5e-6 + 1e-12, rtol=0)
    assert set(a.values) == set(b.values)
    for k, v in a.values.items():
        q = CHANNEL_BY_NAME[k].quantum
        w = b.values[k]
        np.testing.assert_array_equal(np.isnan(v), np.isnan(w), err_msg=k)
        ok = ~np.isnan(v)
        assert np.all(np.abs(v[ok] - w[ok]) <= 0.5 * q * (1 + 1e-9) + 1e-12), k


@st.composite
def blocks(draw: st.DrawFn) -> SampleBlock:
    n = draw(st.integers(1, 300))
    start = draw(st.integers(0, 2**40))
    steps = draw(hnp.arrays(np.int64, n, elements=st.integers(1, 5)))
    seq = start + np.cumsum(steps) - steps[0]
    t = draw(hnp.arrays(np.float64, n, elements=st.floats(0.0, 1e5, allow_nan=False)))
    names = draw(st.lists(st.sampled_from(DATA_CHANNELS), unique=True, max_size=6))
    values = {}
    for name in names:
        scale = {"Pa": 1e6, "rad": 3.0, "rad/s": 10.0}.get(CHANNEL_BY_NAME[name].unit, 1.0)
        arr = draw(
            hnp.arrays(
                np.float64,
                n,
                elements=st.one_of(
                    st.floats(-scale, scale, allow_nan=False, allow_infinity=False),
                    st.just(float("nan")),
                ),
            )
        )
        values[name] = arr
    return SampleBlock(seq, t, values)


@settings(max_examples=150, deadline=None)
@given(blocks(), st.booleans())
def test_round_trip_within_half_a_quantum(block: SampleBlock, one_frame: bool) -> None:
    out = decode_chunk(encode_chunk(block, one_frame=one_frame))
    # channels that are NaN throughout are not stored
    expected = {k: v for k, v in block.values.items() if not np.all(np.isnan(v))}
    _close(SampleBlock(block.seq, block.t, expected), out)


@settings(max_examples=50, deadline=None)
@given(blocks(), st.lists(st.sampled_from(DATA_CHANNELS), unique=True, max_size=3), st.booleans())
def test_partial_decode(block: SampleBlock, wanted: list[str], one_frame: bool) -> None:
    out = decode_chunk(encode_chunk(block, one_frame=one_frame), wanted)
    stored = {k for k, v in block.values.items() if not np.all(np.isnan(v))}
    assert set(out.values) == stored & set(wanted)
    np.testing.assert_array_equal(out.seq, block.seq)


def test_smooth_signals_are_exact_after_quantisation() -> None:
    n = 2000
    t = np.arange(n) / 500.0
    q = np.sin(t)
    b = SampleBlock(np.arange(n), t, {"q_ref_shoulder": q})
    out = decode_chunk(encode_chunk(b))
    assert np.max(np.abs(out.values["q_ref_shoulder"] - q)) <= 0.5e-5 + 1e-12


def test_errors_name_the_channel() -> None:
    n = 4
    good = {"seq": np.arange(n), "t": np.arange(n) / 10.0}
    with pytest.raises(CodecError) as e:
        encode_chunk(SampleBlock(**good, values={"q_elbow": np.array([0, np.inf, 0, 0])}))
    assert e.value.field == "q_elbow"
    with pytest.raises(CodecError) as e:
        encode_chunk(SampleBlock(**good, values={"nonsense": np.zeros(n)}))
    assert e.value.field == "nonsense"
    with pytest.raises(CodecError) as e:
        encode_chunk(SampleBlock(np.array([0, 2, 1, 3]), good["t"]))
    assert e.value.field == "seq"
    with pytest.raises(CodecError) as e:
        encode_chunk(SampleBlock(good["seq"], good["t"], {"q_elbow": np.zeros(3)}))
    assert e.value.field == "q_elbow"
    with pytest.raises(CodecError) as e:
        encode_chunk(SampleBlock(good["seq"], good["t"], {"p_sh_flex": np.full(n, 1e300)}))
    assert e.value.field == "p_sh_flex"
    with pytest.raises(CodecError):
        decode_chunk(b"not a chunk at all")
    blob = encode_chunk(SampleBlock(**good, values={"q_elbow": np.zeros(n)}))
    with pytest.raises(CodecError):
        decode_chunk(blob[: len(blob) // 2])


def test_registry_ids_are_unique_and_stable() -> None:
    ids = [c.id for c in CHANNELS]
    assert ids == list(range(len(ids)))
    assert CHANNEL_BY_NAME["q_shoulder"].id == 6  # stored format: never renumber
    assert CHANNEL_BY_NAME["duty_7"].id == 27


def _bytes_per_sample(block: SampleBlock, chunk: int = 2048) -> float:
    total = 0
    for s in range(0, block.n, chunk):
        m = np.zeros(block.n, dtype=bool)
        m[s : s + chunk] = True
        total += len(encode_chunk(block.select(m)))
    return total / block.n


def test_bytes_per_sample_on_realistic_data() -> None:
    """Every channel (22 data channels incl. 8 valve duties and the twin's true angles):
    within budget. The budget is a stored size, so this is deterministic."""
    full = synthetic_session(60.0, seed=3)
    assert len(full.values) == 26
    bps = _bytes_per_sample(full)
    assert bps <= BYTES_PER_SAMPLE_BUDGET, bps
    # the real robot's set (no truth, no duties) is smaller still
    wire = synthetic_session(60.0, seed=3, with_truth=False, with_duties=False)
    assert _bytes_per_sample(wire) < bps
    # and the codec beats the raw float32 wire format by a wide margin
    assert bps < 0.3 * 4 * (len(full.values) + 1)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=2000), st.integers(0, 3000), st.integers(0, 255))
def test_corrupt_blobs_raise_codec_error_only(junk: bytes, cut: int, flip: int) -> None:
    block = synthetic_session(0.5, seed=1)
    for good in (encode_chunk(block), encode_chunk(block, one_frame=True)):
        for blob in (junk, good[:cut], good[:cut] + bytes([flip]) + good[cut + 1 :]):
            with contextlib.suppress(CodecError):  # anything else fails the test
                decode_chunk(blob)


def test_one_frame_blob_is_one_compressed_frame_and_decodes_the_same() -> None:
    block = synthetic_session(0.5, seed=2)
    per_channel, one = encode_chunk(block), encode_chunk(block, one_frame=True)
    assert one[5] & 2 and not per_channel[5] & 2  # header flag bit 1
    a, b = decode_chunk(per_channel), decode_chunk(one)
    np.testing.assert_array_equal(a.seq, b.seq)
    np.testing.assert_array_equal(a.t, b.t)
    for k, v in a.values.items():
        np.testing.assert_array_equal(v, b.values[k], err_msg=k)


@settings(max_examples=100, deadline=None)
@given(
    st.integers(1, 40).flatmap(
        lambda n: hnp.arrays(
            np.int64,
            (3, n),
            elements=st.one_of(
                st.integers(-(2**60), 2**60), st.integers(-300, 300), st.integers(-5, 5)
            ),
        )
    )
)
def test_compiled_encoder_restores_like_the_numpy_one(ints: np.ndarray) -> None:
    """The numba kernel and the numpy reference both give payloads that restore every row."""
    n = ints.shape[1]
    smooth = np.cumsum(np.cumsum(ints % 7, axis=1), axis=1)  # a row where order 2 wins
    rows = np.concatenate((ints, smooth))
    for encode in (codec._encode_columns, codec._encode_columns_numpy):
        for row, (order, width, init, planes) in zip(rows, encode(rows), strict=True):
            assert len(planes) == width * (n - order)
            got = codec._restore(planes, width, n, order, init, None)
            np.testing.assert_array_equal(got, row)
