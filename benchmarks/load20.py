"""Load of issue 5: 20 simulated robots at 500 Hz for 2 min plus 20 live viewers (soak harness).

``benchmarks.soak`` with 20 robots, 2 minutes, 20 viewers and 10 console users (for the API's
p99): no sample lost (counted by sequence), the API answers, the loop rate reached. The 20
robots are protocol robots (``benchmarks/protocol_robots.py``: the link traffic of a robot at
500 Hz, one process for all): 20 ``pneumarm controller --sim`` processes need ~2.4 cores by
themselves (12 % each, measured) and this machine has 2. The quick mode runs 2 real twin
controllers, so the twin path of the harness is exercised too.
"""

from __future__ import annotations

from typing import Any

from benchmarks.soak import soak


def run(quick: bool = False) -> dict[str, Any]:
    res = (
        soak(2, 20.0, 0, 2, reps=1, rss_every=2.0)
        if quick
        else soak(20, 120.0, 10, 20, reps=3, robot_kind="protocol")
    )
    res["name"] = "load20"
    return res
