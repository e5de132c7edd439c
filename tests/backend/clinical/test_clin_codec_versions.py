"""Telemetry codec versions (rollback safety): blobs written by the codec before one-frame
blobs (version 1, golden bytes below, generated once with that code) still decode; a one-frame
blob, which a version-1-only decoder would misread, carries version 2; per-channel blobs keep
version 1, the layout that code reads (backend/telemetry/codec.py, "Versions")."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from backend.telemetry import codec
from backend.telemetry.channels import CHANNEL_BY_NAME
from backend.telemetry.codec import (
    CODEC_VERSION,
    CodecError,
    SampleBlock,
    blob_version,
    decode_chunk,
    encode_chunk,
)
from backend.telemetry.service import _row

N = 12


def golden_block() -> SampleBlock:
    """The samples the golden blobs were encoded from."""
    i = np.arange(N)
    q = -0.5 + 2e-3 * i + 1e-4 * i * i  # order 2 wins
    q[4] = np.nan  # not measured once: a NaN mask
    return SampleBlock(
        1000 + i,
        np.asarray(2e-3 * i, np.float64),
        {
            "state": np.where(i < 6, 2.0, 3.0),
            "q_shoulder": q,
            "p_sh_flex": 150e3 + 37.0 * (i % 5) - 4e4 * (i > 8),  # 2-byte deltas
            "u_sh_flex": np.asarray(0.16 * ((7 * i) % 11 - 5), np.float64),
            "q_true_elbow": np.full(N, np.nan),  # never measured: not stored
        },
    )


# encode_chunk(golden_block()) of the codec at d5b6df1 (before one-frame blobs), zstandard 0.26
OLD_ZSTD = bytes.fromhex(
    "504e544d01010c000000060000020100000000000000f03fe803000000000000010000000000000013000000"
    "00000000010201008dedb5a0f7c6b03e0000000000000000d007000000000000130000000000000002010100"
    "000000000000f03f02000000000000000000000000000000140000000000000006020201f168e388b5f8e43e"
    "b03cffffffffffffd2000000000000001d0000000b0000000a0102000000000000002440983a000000000000"
    "00000000000000001f000000000000000e0202002d431cebe2361a3fc0e0ffffffffffffc02b000000000000"
    "1d0000000000000028b52ffd200a5100000000000000000000000028b52ffd200a5100000000000000000000"
    "000028b52ffd200b590000000000000002000000000028b52ffd2014a100002828f360f32828282828000001"
    "0401000000000028b52ffd2002110000080028b52ffd2016b10000080608081d080608371d08000000000000"
    "00001f000028b52ffd2014a100007f807f00807f00807f0089898900898900898900"
)
# the same codec without the zstandard package (raw DEFLATE payloads, header flags 0)
OLD_ZLIB = bytes.fromhex(
    "504e544d01000c000000060000020100000000000000f03fe803000000000000010000000000000005000000"
    "00000000010201008dedb5a0f7c6b03e0000000000000000d007000000000000050000000000000002010100"
    "000000000000f03f02000000000000000000000000000000090000000000000006020201f168e388b5f8e43e"
    "b03cffffffffffffd20000000000000011000000040000000a0102000000000000002440983a000000000000"
    "000000000000000012000000000000000e0202002d431cebe2361a3fc0e0ffffffffffffc02b000000000000"
    "0d0000000000000063608001006360800100636000022610c10000d3d0f89cf0590304181818591819400000"
    "e3600000e360e3e090e560e33097e560800279060600ab6fa86780a0cece4e06080200"
)
# encode_chunk(golden_block(), one_frame=True) of the codec at 049174e (58e2cc3 ..
# 049174e wrote one-frame blobs as version 1 with header flag bit 1 set)
INTERIM_ONE_FRAME = bytes.fromhex(
    "504e544d01030c000000060000020100000000000000f03fe80300000000000001000000000000000a000000"
    "00000000010201008dedb5a0f7c6b03e0000000000000000d0070000000000000a0000000000000002010100"
    "000000000000f03f020000000000000000000000000000000b0000000000000006020201f168e388b5f8e43e"
    "b03cffffffffffffd20000000000000014000000020000000a0102000000000000002440983a000000000000"
    "000000000000000016000000000000000e0202002d431cebe2361a3fc0e0ffffffffffffc02b000000000000"
    "140000000000000028b52ffd205ffd0100f402000002002828f360f3280000010401000800080608081d0806"
    "08371d08001f00007f807f00898989008989008989000600ba618054c00ab0022c5c032c"
)

_HEADER = struct.Struct("<4sBBIH")
_ENTRY = struct.Struct("<BBBBdqqII")


def _header(blob: bytes) -> tuple[int, int, int, int]:
    """(version, flags, n, channel count) of a blob."""
    magic, version, flags, n, count = _HEADER.unpack_from(blob, 0)
    assert magic == b"PNTM"
    return version, flags, n, count


def _directory(blob: bytes) -> list[tuple[int, ...]]:
    """Per channel (id, order, width, flags, quantum, i0, i1): the directory without the
    payload lengths (those depend on the compressor's version)."""
    count = _header(blob)[3]
    return [_ENTRY.unpack_from(blob, _HEADER.size + k * _ENTRY.size)[:7] for k in range(count)]


def _assert_golden(out: SampleBlock) -> None:
    want = golden_block()
    np.testing.assert_array_equal(out.seq, want.seq)
    np.testing.assert_allclose(out.t, want.t, atol=0.5e-6, rtol=0)
    assert set(out.values) == {"state", "q_shoulder", "p_sh_flex", "u_sh_flex"}
    for k, v in out.values.items():
        w = want.values[k]
        np.testing.assert_array_equal(np.isnan(v), np.isnan(w), err_msg=k)
        ok = ~np.isnan(w)
        q = CHANNEL_BY_NAME[k].quantum
        np.testing.assert_allclose(v[ok], w[ok], atol=0.5 * q * (1 + 1e-9), rtol=0, err_msg=k)


@pytest.mark.parametrize(("blob", "flags"), [(OLD_ZSTD, 1), (OLD_ZLIB, 0), (INTERIM_ONE_FRAME, 3)])
def test_version_1_golden_blobs_decode_to_their_samples(blob: bytes, flags: int) -> None:
    version, hflags, n, _ = _header(blob)
    assert (version, hflags, n) == (1, flags, N)
    assert blob_version(blob) == 1
    _assert_golden(decode_chunk(blob))
    part = decode_chunk(blob, ["p_sh_flex", "q_true_elbow"])  # the elbow's was never stored
    assert set(part.values) == {"p_sh_flex"}
    np.testing.assert_array_equal(part.values["p_sh_flex"], decode_chunk(blob).values["p_sh_flex"])


def test_a_one_frame_blob_is_version_2_which_a_version_1_decoder_refuses() -> None:
    blob = encode_chunk(golden_block(), one_frame=True)
    version, hflags, n, _ = _header(blob)
    assert (version, n) == (CODEC_VERSION, N) and CODEC_VERSION == 2
    assert hflags & 2  # one frame
    assert blob_version(blob) == 2
    assert version != 1  # the old decoder's check: "not a version 1 telemetry chunk"
    _assert_golden(decode_chunk(blob))
    # same directory (orders, widths, first integers) as the one-frame blobs written as v1
    assert _directory(blob) == _directory(INTERIM_ONE_FRAME)


def test_a_per_channel_blob_keeps_version_1_in_the_old_layout() -> None:
    blob = encode_chunk(golden_block())
    version, hflags, n, count = _header(blob)
    assert (version, hflags & 2, n) == (1, 0, N)
    assert blob_version(blob) == 1
    # the directory of the old encoder's blob, field for field
    assert _directory(blob) == _directory(OLD_ZSTD)
    # the old layout: the payloads and masks, each its own frame, follow the directory
    end = _HEADER.size + count * _ENTRY.size
    lengths = [_ENTRY.unpack_from(blob, _HEADER.size + k * _ENTRY.size)[7:] for k in range(count)]
    assert end + sum(a + b for a, b in lengths) == len(blob)
    _assert_golden(decode_chunk(blob))


def test_a_zlib_only_encoder_writes_the_same_versions(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(codec, "_zstd", None)
    per_channel = encode_chunk(golden_block())
    one = encode_chunk(golden_block(), one_frame=True)
    assert _header(per_channel)[:2] == (1, 0)
    assert _header(one)[:2] == (2, 2)
    assert _directory(per_channel) == _directory(OLD_ZLIB)
    monkeypatch.undo()
    _assert_golden(decode_chunk(per_channel))
    _assert_golden(decode_chunk(one))


@pytest.mark.parametrize("version", [0, 3, 255])
def test_other_versions_are_refused(version: int) -> None:
    blob = bytearray(encode_chunk(golden_block()))
    blob[4] = version
    with pytest.raises(CodecError, match="not a version 1 or 2 telemetry chunk"):
        decode_chunk(bytes(blob))


@pytest.mark.parametrize("flag", [4, 0x80])
def test_unknown_header_flags_are_refused(flag: int) -> None:
    for blob in (bytearray(OLD_ZSTD), bytearray(encode_chunk(golden_block(), one_frame=True))):
        blob[5] |= flag
        with pytest.raises(CodecError, match="unknown header flags"):
            decode_chunk(bytes(blob))


def test_blob_version_refuses_what_is_not_a_chunk() -> None:
    for junk in (b"", b"PNTM", b"XXXX" + OLD_ZSTD[4:]):
        with pytest.raises(CodecError, match="not a telemetry chunk"):
            blob_version(junk)


@pytest.mark.parametrize(("summary", "version"), [(False, 2), (True, 1)])
def test_a_chunk_row_records_its_blob_version(summary: bool, version: int) -> None:
    row = _row(golden_block(), summary=summary)
    assert row["codec"] == version == _header(row["blob"])[0]
