"""The pure part of a session analysis, importable without any database code (what the
process pool's children load): a picklable :class:`AnalysisJob` (compressed telemetry chunks
plus the context), :func:`block_from_blobs` and :func:`run_job`."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.reports.analysis import SessionContext, analyse_block
from backend.telemetry.channels import CHANNEL_BY_NAME
from backend.telemetry.codec import SampleBlock, decode_chunk

__all__ = ["AnalysisJob", "block_from_blobs", "run_job"]


@dataclass(frozen=True, slots=True)
class AnalysisJob:
    """What one analysis needs, picklable: the session's compressed telemetry chunks (by
    ``seq_start``), its context and the sample count it was read at."""

    clinic_id: uuid.UUID
    session_id: uuid.UUID
    samples: int
    blobs: tuple[bytes, ...]
    ctx: SessionContext


def block_from_blobs(blobs: Sequence[bytes]) -> SampleBlock:
    """The session's samples from its chunks, sorted by seq (as
    ``backend.telemetry.service.load_block`` without a window: a channel missing from some
    chunks is NaN there)."""
    blocks = [decode_chunk(b) for b in blobs]
    if not blocks:
        return SampleBlock(np.empty(0, np.int64), np.empty(0), {})
    names = sorted({k for b in blocks for k in b.values}, key=lambda k: CHANNEL_BY_NAME[k].id)
    for b in blocks:
        for k in names:
            if k not in b.values:
                b.values[k] = np.full(b.n, np.nan)
    out = SampleBlock.concat(blocks)
    order = np.argsort(out.seq, kind="stable")
    if not bool(np.all(np.diff(order) == 1)):
        vals = {k: v[order] for k, v in out.values.items()}
        out = SampleBlock(out.seq[order], out.t[order], vals)
    return out


def run_job(job: AnalysisJob) -> dict[str, Any]:
    """Decode and analyse (pure CPU; runs in a pool process or a worker thread)."""
    return analyse_block(block_from_blobs(job.blobs), job.ctx)


