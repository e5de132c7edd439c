"""Session analyses computed when a session ends, in the background, and in parallel as a
fallback.

Flow:

1. An ORM hook (``after_flush``) notices a therapy session whose status becomes finished
   (completed, stopped, aborted; every path - console, API, robot link, link loss - goes
   through the ORM) or a finished session that receives late telemetry (``telemetry_samples``
   changes). After the COMMIT (``after_commit``; a rollback forgets it) the session is
   submitted to the :class:`AnalysisQueue` of that database, if the server runs one.
2. The queue is a bounded ``asyncio.Queue`` on the server's event loop, started and stopped by
   the reports router's lifespan; one worker task takes a session at a time (duplicates are
   merged), reads its telemetry in a thread (a reader session: no write lock), runs the
   CPU work (:func:`run_job`: decode + :func:`~backend.reports.analysis.analyse_block`) in a
   single worker thread, then stores the result under the analysis version in one short write
   transaction (``independent_session``: the SQLite write turn), which also queues
   ``report.ready`` for the clinic's webhooks. A ROM-assessment session (exercise mode
   ``rom-assessment``) also gets its envelope recorded as a PROPOSED assessment
   (``interop.propose_rom``; the patient's ROM changes only on the therapist's
   ``apply-rom``). A full queue drops the session (logged): the
   report computes it on demand.
3. Reports read stored analyses; the sessions still missing one (never analysed, a new
   :data:`~backend.reports.analysis.ANALYSIS_VERSION`, telemetry received since) are computed
   by :func:`compute_many`: in parallel on a process pool of up to :data:`POOL_WORKERS`
   processes when there are at least :data:`PARALLEL_MIN`, inline otherwise.

The process pool uses the ``forkserver`` start method (the server is multi-threaded: ``fork``
could copy a held lock into the child), is created on first use and shut down with the app.
The children receive the compressed telemetry chunks, not decoded arrays (a 20 s session at
500 Hz is ~0.1 MB compressed, ~1.6 MB decoded).
"""

from __future__ import annotations

import asyncio
import atexit
import concurrent.futures as cf
import contextlib
import logging
import multiprocessing as mp
import os
import threading
import uuid
from collections.abc import Iterable, Sequence
from typing import Any

from sqlalchemy import event, inspect
from sqlalchemy.orm import Session

from backend.models.clinical import TherapySession
from backend.reports.compute import AnalysisJob, block_from_blobs, run_job

__all__ = [
    "FINISHED",
    "PARALLEL_MIN",
    "POOL_WORKERS",
    "AnalysisJob",
    "AnalysisQueue",
    "block_from_blobs",
    "compute_many",
    "queue_for",
    "run_job",
    "shutdown_pool",
]

log = logging.getLogger("pneumarm.reports.queue")

FINISHED = frozenset({"completed", "stopped", "aborted"})
#: at least this many missing analyses: compute them on the process pool
PARALLEL_MIN = 4
#: processes of the pool (this machine class has 2 cores)
POOL_WORKERS = max(1, min(2, os.cpu_count() or 1))
#: sessions waiting in the background queue at most (beyond: dropped, computed on demand)
QUEUE_MAX = 1000
_INFO = "pneumarm.analysis.pending"


# --------------------------------------------------------------------------- process pool

_pool: cf.ProcessPoolExecutor | None = None
_pool_lock = threading.Lock()


def _pool_get() -> cf.ProcessPoolExecutor:
    global _pool
    with _pool_lock:
        if _pool is None:
            ctx = mp.get_context("forkserver")
            ctx.set_forkserver_preload(["backend.reports.compute"])  # no database code
            _pool = cf.ProcessPoolExecutor(max_workers=POOL_WORKERS, mp_context=ctx)
        return _pool


def shutdown_pool() -> None:
    """Stop the pool's processes (app shutdown, interpreter exit)."""
    global _pool
    with _pool_lock:
        pool, _pool = _pool, None
    if pool is not None:
        pool.shutdown(wait=True, cancel_futures=True)


atexit.register(shutdown_pool)


def _noop() -> None:
    return None


def compute_many(jobs: Sequence[AnalysisJob]) -> list[dict[str, Any]]:
    """Results of ``jobs`` in order. With at least :data:`PARALLEL_MIN` jobs and more than one
    core, the calling thread works through the list while a feeder thread hands jobs to the
    process pool (at most 2 per process in flight); the feeder takes jobs only once the pool
    answers, so a pool still starting (the forkserver imports scipy: seconds on a loaded
    machine) never delays the result - the caller simply does more itself. A broken pool
    (a child killed) leaves its jobs to the caller."""
    n = len(jobs)
    if n < PARALLEL_MIN or POOL_WORKERS < 2:
        return [run_job(j) for j in jobs]
    results: list[dict[str, Any] | None] = [None] * n
    lock = threading.Lock()
    nxt = [0]
    left: list[int] = []  # taken by the feeder but not computed (pool broken)

    def take() -> int | None:
        with lock:
            i = nxt[0]
            if i >= n:
                return None
            nxt[0] = i + 1
            return i

    def feeder() -> None:
        try:
            pool = _pool_get()
            pool.submit(_noop).result()
        except Exception:
            log.warning("analysis process pool unavailable; computing inline", exc_info=True)
            return
        inflight: dict[cf.Future[dict[str, Any]], int] = {}
        while True:
            while len(inflight) < 2 * POOL_WORKERS:
                i = take()
                if i is None:
                    break
                try:
                    inflight[pool.submit(run_job, jobs[i])] = i
                except Exception:
                    left.append(i)
            if not inflight:
                return
            done, _ = cf.wait(list(inflight), return_when=cf.FIRST_COMPLETED)
            for f in done:
                i = inflight.pop(f)
                try:
                    results[i] = f.result()
                except cf.BrokenExecutor:
                    left.append(i)
                except Exception:
                    left.append(i)  # recomputed inline: raises there with its own traceback

    t = threading.Thread(target=feeder, name="pneumarm-analysis-feeder", daemon=True)
    t.start()
    while (i := take()) is not None:
        results[i] = run_job(jobs[i])
    with lock:
        fed = nxt[0]
    if any(r is None for r in results[:fed]):  # the feeder still has jobs in flight
        t.join()
    for i in left:
        results[i] = run_job(jobs[i])
    if left:
        shutdown_pool()
    return [r if r is not None else run_job(jobs[i]) for i, r in enumerate(results)]


# --------------------------------------------------------------------------- background queue


class AnalysisQueue:
    """The background analyses of one app's :class:`~backend.core.db.Database` (see the module
    doc). :meth:`start` on the server's loop, :meth:`submit` from any thread."""

    def __init__(self, database: Any, maxsize: int = QUEUE_MAX) -> None:
        self.database = database
        self.maxsize = maxsize
        self.loop: asyncio.AbstractEventLoop | None = None
        self._queue: asyncio.Queue[tuple[uuid.UUID, uuid.UUID]] | None = None
        self._pending: set[uuid.UUID] = set()
        self._task: asyncio.Task[None] | None = None
        self._executor: cf.ThreadPoolExecutor | None = None
        self.done = 0
        self.dropped = 0
        self.failed = 0
        self._idle: asyncio.Event | None = None

    # -- lifecycle (on the loop)
    async def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        self._queue = asyncio.Queue(self.maxsize)
        self._idle = asyncio.Event()
        self._idle.set()
        self._executor = cf.ThreadPoolExecutor(1, thread_name_prefix="pneumarm-analysis")
        self._task = asyncio.create_task(self._run(), name="pneumarm-analysis-queue")
        _register(self)

    async def stop(self) -> None:
        _unregister(self)
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        if self._executor is not None:
            await asyncio.to_thread(self._executor.shutdown, wait=True, cancel_futures=True)

    async def drained(self) -> None:
        """Wait until nothing is queued or running (tests, the benchmark)."""
        assert self._idle is not None
        while not (self._idle.is_set() and not self._pending):
            await asyncio.sleep(0.02)

    # -- submission (any thread)
    def submit(self, items: Iterable[tuple[uuid.UUID, uuid.UUID]]) -> None:
        """Queue (clinic_id, session_id) analyses (thread-safe, never blocks)."""
        loop = self.loop
        items = list(items)
        if loop is None or loop.is_closed() or not items:
            return
        try:
            loop.call_soon_threadsafe(self._put, items)
        except RuntimeError:  # loop closed meanwhile
            return

    def _put(self, items: list[tuple[uuid.UUID, uuid.UUID]]) -> None:
        assert self._queue is not None and self._idle is not None
        for clinic_id, session_id in items:
            if session_id in self._pending:
                continue
            try:
                self._queue.put_nowait((clinic_id, session_id))
            except asyncio.QueueFull:
                self.dropped += 1
                log.warning("analysis queue full: session %s analysed on demand", session_id)
                continue
            self._pending.add(session_id)
            self._idle.clear()

    async def _run(self) -> None:
        assert self._queue is not None and self._idle is not None
        loop = asyncio.get_running_loop()
        while True:
            clinic_id, session_id = await self._queue.get()
            self._pending.discard(session_id)
            try:
                await loop.run_in_executor(self._executor, analyse_and_store, self.database,
                                           clinic_id, session_id)
                self.done += 1
            except asyncio.CancelledError:
                raise
            except Exception:
                self.failed += 1
                log.exception("background analysis of session %s failed", session_id)
            finally:
                if self._queue.empty():
                    self._idle.set()


def analyse_and_store(database: Any, clinic_id: uuid.UUID, session_id: uuid.UUID) -> bool:
    """Analyse a finished session and store it if its stored analysis is missing or stale;
    True if stored. Reads in a reader session, computes with no transaction open, writes in
    one short write transaction."""
    from backend.core.db import independent_session
    from backend.reports import interop, service

    with database.reader() as db:
        job = service.prepare_job(db, clinic_id, session_id)
        rom = interop.needs_rom_proposal(db, clinic_id, session_id)
    if job is None and not rom:
        return False
    result = run_job(job) if job is not None else None
    with independent_session(database) as w:
        stored = job is not None and result is not None and service.store_result(w, job, result)
        if rom:  # a ROM-assessment session: its envelope, proposed for the therapist to confirm
            interop.propose_rom(w, clinic_id, session_id)
        return stored


# --------------------------------------------------------------------------- registry, ORM hooks

_QUEUES: dict[int, AnalysisQueue] = {}
_QLOCK = threading.Lock()


def _engines(q: AnalysisQueue) -> list[Any]:
    db = q.database
    return [e for e in (getattr(db, "engine", None), getattr(db, "write_engine", None)) if e]


def _register(q: AnalysisQueue) -> None:
    with _QLOCK:
        for e in _engines(q):
            _QUEUES[id(e)] = q


def _unregister(q: AnalysisQueue) -> None:
    with _QLOCK:
        for e in _engines(q):
            if _QUEUES.get(id(e)) is q:
                del _QUEUES[id(e)]


def queue_for(bind: Any) -> AnalysisQueue | None:
    """The running queue of the engine ``bind`` (None: no server runs one)."""
    with _QLOCK:
        return _QUEUES.get(id(bind))


@event.listens_for(Session, "after_flush")
def _on_flush(session: Session, _ctx: Any) -> None:
    # after the flush: new rows have their ids; the attribute history is still there
    for obj in list(session.new) + list(session.dirty):
        if not isinstance(obj, TherapySession) or obj.status not in FINISHED:
            continue
        st = inspect(obj).attrs
        if obj in session.new or st.status.history.added or st.telemetry_samples.history.added:
            session.info.setdefault(_INFO, []).append((obj.clinic_id, obj.id))


@event.listens_for(Session, "after_commit")
def _on_commit(session: Session) -> None:
    items = session.info.pop(_INFO, None)
    if not items:
        return
    try:
        bind = session.get_bind()
    except Exception:  # unbound session: nothing to notify
        return
    q = queue_for(bind)
    if q is not None:
        q.submit(items)


@event.listens_for(Session, "after_rollback")
def _on_rollback(session: Session) -> None:
    session.info.pop(_INFO, None)
