"""The telemetry spool is durable across a kill -9 and replays exactly what was not acked."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from controller.runtime.spool import Spool, SpoolError


def test_append_ack_pending_in_order(tmp_path: Path) -> None:
    sp = Spool(tmp_path / "spool.db")
    for k in range(5):
        sp.append("s1", k * 10, 10, bytes([k]))
    sp.append("s2", 0, 3, b"x")
    sp.append("s1", 0, 10, b"dup")  # replayed append is ignored
    assert [r[1] for r in sp.pending("s1")] == [0, 10, 20, 30, 40]
    assert next(iter(sp.pending("s1")))[3] == bytes([0])
    assert sp.ack("s1", 19) == 2
    assert sp.ack("s1", 25) == 0  # batch 20..29 is only partly acknowledged: kept
    assert [r[1] for r in sp.pending("s1")] == [20, 30, 40]
    assert sp.status() == [("s1", 20, 49), ("s2", 0, 2)]
    st = sp.stats()
    assert (st.batches, st.samples, st.sessions) == (4, 33, 2)


def test_survives_kill_9(tmp_path: Path) -> None:
    """A child appends batches and prints each seq after the commit; we SIGKILL it mid-stream.
    Every batch it reported as committed must be in the spool after a reopen."""
    path = tmp_path / "spool.db"
    code = textwrap.dedent(
        f"""
        import sys
        from controller.runtime.spool import Spool
        sp = Spool({str(path)!r})
        k = 0
        while True:
            sp.append("s", k * 5, 5, b"p" * 200)
            print(k, flush=True)
            k += 1
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    committed = -1
    for line in proc.stdout:
        committed = int(line)
        if committed >= 300:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    sp = Spool(path)
    seqs = [r[1] for r in sp.pending("s")]
    assert len(seqs) >= committed + 1
    assert seqs[: committed + 1] == [k * 5 for k in range(committed + 1)]


def test_unwritable_location_is_a_clear_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SpoolError, match="cannot open telemetry spool"):
        Spool(blocker / "sub" / "spool.db")
