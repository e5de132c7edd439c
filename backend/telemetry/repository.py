"""SQL for telemetry chunks (scoped by clinic). Blobs are loaded only when needed.

The ingest statements (:meth:`ChunkRepository.lock_session`, :meth:`~ChunkRepository.near`,
:meth:`~ChunkRepository.insert`, :meth:`~ChunkRepository.delete_ids`,
:meth:`~ChunkRepository.count_samples`) are SQLAlchemy Core: one small batch per robot every
0.1 s must not pay for ORM objects, identity map and flush."""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from sqlalchemy import Connection, Table, bindparam, delete, func, select, update
from sqlalchemy.orm.util import identity_key

from backend.core.repository import TenantRepository
from backend.models.clinical import TelemetryChunk, TherapySession

__all__ = ["ChunkMeta", "ChunkRepository", "SessionRow"]

_C = TelemetryChunk
_T: Table = TelemetryChunk.__table__  # type: ignore[assignment]
_S: Table = TherapySession.__table__  # type: ignore[assignment]
_SESSION = (_S.c.clinic_id == bindparam("clinic"), _S.c.id == bindparam("sid"))
_OWN = (_T.c.clinic_id == bindparam("clinic"), _T.c.session_id == bindparam("sid"))

_LOCK_SESSION = select(_S.c.status, _S.c.robot_id, _S.c.summary).where(*_SESSION).with_for_update()
_BEFORE = select(func.max(_T.c.seq_start)).where(*_OWN, _T.c.seq_start < bindparam("lo"))
_NEAR = (
    select(_T.c.id, _T.c.seq_start, _T.c.seq_end, _T.c.t_start, _T.c.t_end, _T.c.n, _T.c.channels)
    .where(
        *_OWN,
        _T.c.seq_start >= func.coalesce(_BEFORE.scalar_subquery(), bindparam("lo")),
        _T.c.seq_start <= bindparam("hi"),
    )
    .order_by(_T.c.seq_start)
)
_INSERT = _T.insert()
_DELETE = delete(_T).where(*_OWN, _T.c.id.in_(bindparam("ids", expanding=True)))
_COUNT = (
    update(_S).where(*_SESSION).values(telemetry_samples=_S.c.telemetry_samples + bindparam("n"))
)
_COUNT_STALE = _COUNT.values(summary=bindparam("summary", type_=_S.c.summary.type))
_RUNS = (
    select(_T.c.seq_start, func.lag(_T.c.seq_end).over(order_by=_T.c.seq_start).label("prev"))
    .where(*_OWN)
    .subquery()
)
_THROUGH = select(
    select(_RUNS.c.prev)
    .where(_RUNS.c.prev.is_not(None), _RUNS.c.seq_start != _RUNS.c.prev + 1)
    .order_by(_RUNS.c.seq_start)
    .limit(1)
    .scalar_subquery(),
    select(_T.c.seq_end).where(*_OWN).order_by(_T.c.seq_start.desc()).limit(1).scalar_subquery(),
)


# queries (Core, built once: a plot is polled every few seconds by every viewer); an open end
# of the time window binds +-_FAR (times are finite)
_FAR = 1e300
_IN_TIME = (*_OWN, _T.c.t_end >= bindparam("t_from"), _T.c.t_start <= bindparam("t_to"))
_IN_WINDOW = (
    select(_T.c.seq_start, _T.c.t_start, _T.c.t_end, _T.c.n, _T.c.blob)
    .where(*_IN_TIME)
    .order_by(_T.c.seq_start)
)
_WINDOW_META = (
    select(_T.c.id, _T.c.t_start, _T.c.t_end, _T.c.n, _T.c.summary.is_not(None))
    .where(*_IN_TIME)
    .order_by(_T.c.seq_start)
)
_COLUMNS_OF = {
    name: select(_T.c.id, _T.c[name]).where(*_OWN, _T.c.id.in_(bindparam("ids", expanding=True)))
    for name in ("blob", "summary")
}


class ChunkMeta(NamedTuple):
    """A chunk without its blob and summary."""

    id: uuid.UUID
    seq_start: int
    seq_end: int
    t_start: float
    t_end: float
    n: int
    channels: int


class SessionRow(NamedTuple):
    """What ingest needs of a session."""

    status: str
    robot_id: uuid.UUID | None
    summary: dict[str, Any] | None


class ChunkRepository(TenantRepository[TelemetryChunk]):
    model = TelemetryChunk
    not_found_name = "telemetry chunk"

    # --- ingest (Core, statements built once) -----------------------------------------------

    _connection: Connection | None = None

    def _conn(self) -> Connection:
        """The ORM session's connection (its transaction), for the ingest statements: Core on
        the connection skips the ORM execute path (a statement costs about half). Pending ORM
        changes are flushed first, as ``Session.execute`` would."""
        conn = self._connection
        if conn is None:
            db = self.db
            if db.new or db.dirty or db.deleted:
                db.flush()
            conn = self._connection = db.connection()
        return conn

    def lock_session(self, session_id: uuid.UUID) -> SessionRow | None:
        """The session's ingest fields, row-locked until the transaction ends (PostgreSQL;
        SQLite writers are serialised by ``BEGIN IMMEDIATE``); None if not this clinic's."""
        row = self._conn().execute(_LOCK_SESSION, {"clinic": self.clinic_id, "sid": session_id})
        r = row.one_or_none()
        return None if r is None else SessionRow(r[0], r[1], r[2])

    def near(
        self, session_id: uuid.UUID, seq_min: int, seq_max: int, reach: int
    ) -> list[ChunkMeta]:
        """Chunks (no blobs) starting in ``[seq_min - reach, seq_max + reach]`` plus the last one
        starting before that, by ``seq_start``: with non-overlapping chunks, every chunk that
        overlaps ``[seq_min, seq_max]``, the one just before it and the runs of chunks of fewer
        than ``reach`` samples next to it. One statement; index range on (session, seq_start)."""
        params = {
            "clinic": self.clinic_id,
            "sid": session_id,
            "lo": seq_min - reach,
            "hi": seq_max + reach,
        }
        return [ChunkMeta(*r) for r in self._conn().execute(_NEAR, params)]

    def insert(self, session_id: uuid.UUID, rows: Sequence[Mapping[str, Any]]) -> None:
        """Insert chunks (``rows``: the columns but ``clinic_id``, ``session_id``; a new ``id``
        unless given)."""
        if rows:
            ids = {"clinic_id": self.clinic_id, "session_id": session_id}
            self._conn().execute(_INSERT, [{"id": uuid.uuid4(), **r, **ids} for r in rows])

    def delete_ids(self, session_id: uuid.UUID, ids: Sequence[uuid.UUID]) -> None:
        if ids:
            params = {"clinic": self.clinic_id, "sid": session_id, "ids": list(ids)}
            self._conn().execute(_DELETE, params)

    def count_samples(
        self, session_id: uuid.UUID, stored: int, summary: dict[str, Any] | None = None
    ) -> None:
        """``telemetry_samples += stored`` (and replace ``summary`` if given) on the session;
        the session object, if this ORM session holds it, is expired (reloaded on next use)."""
        params = {"clinic": self.clinic_id, "sid": session_id, "n": stored}
        if summary is None:
            self._conn().execute(_COUNT, params)
        else:
            self._conn().execute(_COUNT_STALE, {**params, "summary": summary})
        obj = self.db.identity_map.get(identity_key(TherapySession, session_id))
        if obj is not None:
            self.db.expire(obj, ["telemetry_samples", "summary"])

    def through(self, session_id: uuid.UUID) -> tuple[int | None, int | None]:
        """(last seq of the gap-free run from the first stored seq, highest stored seq), in one
        statement computed by the database (window function over the session's chunks)."""
        row = self.db.execute(_THROUGH, {"clinic": self.clinic_id, "sid": session_id}).one()
        first_gap, top = row[0], row[1]
        if top is None:
            return None, None
        return (int(first_gap) if first_gap is not None else int(top)), int(top)

    # --- queries ----------------------------------------------------------------------------

    def in_window(
        self, session_id: uuid.UUID, t_from: float | None, t_to: float | None
    ) -> Sequence[tuple[int, float, float, int, bytes]]:
        """(seq_start, t_start, t_end, n, blob) of the chunks intersecting the time window."""
        return self.db.execute(_IN_WINDOW, self._window(session_id, t_from, t_to)).all()

    def _window(
        self, session_id: uuid.UUID, t_from: float | None, t_to: float | None
    ) -> dict[str, Any]:
        return {
            "clinic": self.clinic_id,
            "sid": session_id,
            "t_from": -_FAR if t_from is None else t_from,
            "t_to": _FAR if t_to is None else t_to,
        }

    def window_meta(
        self, session_id: uuid.UUID, t_from: float | None, t_to: float | None
    ) -> Sequence[tuple[uuid.UUID, float, float, int, bool]]:
        """(id, t_start, t_end, n, has a summary) of the chunks intersecting the time window,
        by seq_start (no blob, no summary: :meth:`columns_of` reads the ones needed)."""
        return self.db.execute(_WINDOW_META, self._window(session_id, t_from, t_to)).all()

    def columns_of(
        self, session_id: uuid.UUID, ids: Sequence[uuid.UUID], column: str
    ) -> dict[uuid.UUID, bytes | None]:
        """``blob`` or ``summary`` of the chunks ``ids`` of a session (id -> bytes; a chunk
        stored before summaries existed maps to None)."""
        if not ids:
            return {}
        stmt = _COLUMNS_OF["blob" if column == "blob" else "summary"]
        out: dict[uuid.UUID, bytes | None] = {}
        step = 500  # bound the IN list
        for k in range(0, len(ids), step):
            params = {"clinic": self.clinic_id, "sid": session_id, "ids": list(ids[k : k + step])}
            out.update({i: b for i, b in self.db.execute(stmt, params)})
        return out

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
