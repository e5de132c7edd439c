"""Online backups.

SQLite: :func:`backup_sqlite` copies the live database with the SQLite online backup API in
one step (a consistent snapshot even while the server writes: in WAL mode the copy reads one
snapshot and writers are not blocked), then checks the copy with ``PRAGMA integrity_check``.
PostgreSQL: use ``pg_dump`` (:func:`pg_dump_command`); see docs/operations.md.
"""

from __future__ import annotations

import os
import shlex
import sqlite3
from pathlib import Path
from typing import Any

from sqlalchemy.engine import make_url


class BackupError(RuntimeError):
    """The backup could not be made (the message says why)."""


def sqlite_path(url: str) -> Path:
    u = make_url(url)
    if u.get_backend_name() != "sqlite" or not u.database or u.database == ":memory:":
        raise BackupError(f"not a file-backed SQLite URL: {u.render_as_string(hide_password=True)}")
    return Path(u.database)


def backup_sqlite(url: str, dest: Path) -> dict[str, Any]:
    """Write a consistent copy of the SQLite database at ``url`` to ``dest`` (must not exist)."""
    src_path = sqlite_path(url)
    if not src_path.exists():
        raise BackupError(f"database file {src_path} does not exist")
    dest = Path(dest)
    if dest.exists():
        raise BackupError(f"{dest} exists already; choose a new file")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(dest.name + ".partial")
    src = sqlite3.connect(src_path, timeout=30)
    try:
        src.execute("PRAGMA busy_timeout=30000")
        out = sqlite3.connect(tmp)
        try:
            src.backup(out, pages=-1)  # one step: one consistent snapshot
            out.execute("PRAGMA journal_mode=DELETE")
            integrity = out.execute("PRAGMA integrity_check").fetchone()[0]
            out.commit()
        finally:
            out.close()
    finally:
        src.close()
    if integrity != "ok":
        tmp.unlink(missing_ok=True)
        raise BackupError(f"the backup copy failed its integrity check: {integrity}")
    os.replace(tmp, dest)
    return {"path": str(dest), "bytes": dest.stat().st_size, "integrity": integrity}


def pg_dump_command(url: str, dest: Path) -> str:
    """The ``pg_dump`` command line for a PostgreSQL URL (password via PGPASSWORD, not shown)."""
    u = make_url(url)
    parts = ["pg_dump", "--format=custom", "--no-owner", f"--file={dest}"]
    if u.host:
        parts.append(f"--host={u.host}")
    if u.port:
        parts.append(f"--port={u.port}")
    if u.username:
        parts.append(f"--username={u.username}")
    parts.append(u.database or "")
    return " ".join(shlex.quote(p) for p in parts)
