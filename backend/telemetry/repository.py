"""SQL for telemetry chunks (scoped by clinic). Blobs are loaded only when needed."""

from __future__ import annotations

import uuid
from collections.abc import Sequence

from sqlalchemy import func, select
from sqlalchemy.orm import defer

from backend.core.repository import TenantRepository
from backend.models.clinical import TelemetryChunk

__all__ = ["ChunkRepository"]


class ChunkRepository(TenantRepository[TelemetryChunk]):
    model = TelemetryChunk
    not_found_name = "telemetry chunk"

    def around(self, session_id: uuid.UUID, seq_min: int, seq_max: int) -> list[TelemetryChunk]:
        """Chunks (blobs deferred) overlapping ``[seq_min, seq_max]`` plus the one just before
        ``seq_min``, ordered by ``seq_start``."""
        overlap = (
            self.select(
                TelemetryChunk.session_id == session_id,
                TelemetryChunk.seq_end >= seq_min,
                TelemetryChunk.seq_start <= seq_max,
            )
            .options(defer(TelemetryChunk.blob))
            .order_by(TelemetryChunk.seq_start)
        )
        before = (
            self.select(TelemetryChunk.session_id == session_id, TelemetryChunk.seq_start < seq_min)
            .options(defer(TelemetryChunk.blob))
            .order_by(TelemetryChunk.seq_start.desc())
            .limit(1)
        )
        prev = list(self.db.scalars(before))
        return prev + [c for c in self.db.scalars(overlap) if not prev or c.id != prev[0].id]

    def in_window(
        self, session_id: uuid.UUID, t_from: float | None, t_to: float | None
    ) -> Sequence[tuple[int, float, float, int, bytes]]:
        """(seq_start, t_start, t_end, n, blob) of the chunks intersecting the time window."""
        stmt = select(
            TelemetryChunk.seq_start,
            TelemetryChunk.t_start,
            TelemetryChunk.t_end,
            TelemetryChunk.n,
            TelemetryChunk.blob,
        ).where(TelemetryChunk.clinic_id == self.clinic_id, TelemetryChunk.session_id == session_id)
        if t_from is not None:
            stmt = stmt.where(TelemetryChunk.t_end >= t_from)
        if t_to is not None:
            stmt = stmt.where(TelemetryChunk.t_start <= t_to)
        return self.db.execute(stmt.order_by(TelemetryChunk.seq_start)).all()

    def window_meta(
        self, session_id: uuid.UUID, t_from: float | None, t_to: float | None
    ) -> Sequence[tuple[uuid.UUID, float, float, int, bytes | None]]:
        """(id, t_start, t_end, n, summary) of the chunks intersecting the time window, by
        seq_start (no blob; summaries are small)."""
        stmt = select(
            TelemetryChunk.id,
            TelemetryChunk.t_start,
            TelemetryChunk.t_end,
            TelemetryChunk.n,
            TelemetryChunk.summary,
        ).where(TelemetryChunk.clinic_id == self.clinic_id, TelemetryChunk.session_id == session_id)
        if t_from is not None:
            stmt = stmt.where(TelemetryChunk.t_end >= t_from)
        if t_to is not None:
            stmt = stmt.where(TelemetryChunk.t_start <= t_to)
        return self.db.execute(stmt.order_by(TelemetryChunk.seq_start)).all()

    def columns_of(
        self, session_id: uuid.UUID, ids: Sequence[uuid.UUID], column: str
    ) -> dict[uuid.UUID, bytes | None]:
        """``blob`` or ``summary`` of the chunks ``ids`` of a session (id -> bytes; a chunk
        stored before summaries existed maps to None)."""
        if not ids:
            return {}
        col = TelemetryChunk.blob if column == "blob" else TelemetryChunk.summary
        out: dict[uuid.UUID, bytes | None] = {}
        step = 500  # bound the IN list
        for k in range(0, len(ids), step):
            stmt = select(TelemetryChunk.id, col).where(
                TelemetryChunk.clinic_id == self.clinic_id,
                TelemetryChunk.session_id == session_id,
                TelemetryChunk.id.in_(list(ids[k : k + step])),
            )
            out.update({i: b for i, b in self.db.execute(stmt)})
        return out

    def ranges(self, session_id: uuid.UUID) -> list[tuple[int, int]]:
        """(seq_start, seq_end) of every chunk of a session, by seq_start."""
        stmt = (
            select(TelemetryChunk.seq_start, TelemetryChunk.seq_end)
            .where(
                TelemetryChunk.clinic_id == self.clinic_id,
                TelemetryChunk.session_id == session_id,
            )
            .order_by(TelemetryChunk.seq_start)
        )
        return [(int(a), int(b)) for a, b in self.db.execute(stmt)]

    def stats(self, session_id: uuid.UUID) -> tuple[int, int, float | None, float | None, int]:
        """(chunks, samples, t_first, t_last, stored bytes: blobs and summaries) of a session."""
        row = self.db.execute(
            select(
                func.count(),
                func.coalesce(func.sum(TelemetryChunk.n), 0),
                func.min(TelemetryChunk.t_start),
                func.max(TelemetryChunk.t_end),
                func.coalesce(func.sum(func.length(TelemetryChunk.blob)), 0)
                + func.coalesce(func.sum(func.length(TelemetryChunk.summary)), 0),
            ).where(
                TelemetryChunk.clinic_id == self.clinic_id,
                TelemetryChunk.session_id == session_id,
            )
        ).one()
        return int(row[0]), int(row[1]), row[2], row[3], int(row[4])
