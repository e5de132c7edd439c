"""First hour: time ``make run`` in a fresh clone until the simulated robot is online.

Usage: ``git clone <repo> /tmp/fh && python3 benchmarks/first_hour.py /tmp/fh``. Runs ``make run``
in that directory, prints the seconds until the controller's "link up" line (the URL and the demo
login are printed just before it), then stops everything with Ctrl-C's signal. Standard library
only, so it runs before anything is installed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time


def main(repo: str, limit_s: float = 900.0) -> int:
    t0 = time.monotonic()
    p = subprocess.Popen(["make", "run"], cwd=repo, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True)
    assert p.stdout is not None
    ready = None
    shown = []
    for line in p.stdout:
        if "console:" in line or "login:" in line:
            shown.append(line.rstrip())
        if "link up" in line or "online (protocol" in line:
            ready = time.monotonic() - t0
            break
        if time.monotonic() - t0 > limit_s:
            break
    os.killpg(p.pid, signal.SIGINT)
    try:
        p.wait(30)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
    print("\n".join(shown))
    if ready is None:
        print(f"the robot was not online within {limit_s:g} s")
        return 1
    print(f"make run: robot online after {ready:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "."))
