"""Standard robot tests whose metrics are comparable across sessions: a fixed exercise
specification and mode, analysed by the fixed, versioned analysis.

A session is recognised as a standard test when its exercise version has exactly the test's
specification (compared after pydantic fills every default) and mode; the progress report
trends standard-test sessions separately, per test and analysis version. Clinics create the
exercise from ``GET /api/v1/reports/standard-tests`` (``exercise`` is a ready ``POST
/api/v1/exercises`` body). Never change a published test: add ``-v2``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

from controller.trajectory import ExerciseSpec

__all__ = ["STANDARD_TESTS", "StandardTest", "match_standard_test", "spec_hash"]


def spec_hash(spec: dict[str, Any] | ExerciseSpec) -> str:
    """SHA-256 of the canonical JSON of the fully defaulted specification."""
    es = spec if isinstance(spec, ExerciseSpec) else ExerciseSpec.model_validate(spec)
    canon = json.dumps(es.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canon.encode()).hexdigest()


@dataclass(frozen=True, slots=True)
class StandardTest:
    key: str
    name: str
    description: str
    mode: str
    spec: dict[str, Any]

    @property
    def hash(self) -> str:
        return spec_hash(self.spec)

    def exercise_body(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description, "spec": self.spec,
                "mode": self.mode, "controller": "paper-fuzzy"}


STANDARD_TESTS: tuple[StandardTest, ...] = (
    StandardTest(
        "reach-v1",
        "Standard test: forward reach v1",
        "Five straight reaches forward and up (140 mm) and back, patient-driven in path "
        "guidance; fixed geometry and timing caps (analysis: docs/reports.md).",
        "active-constrained",
        {"name": "standard reach v1",
         "path": {"kind": "line", "start": [0.40, -0.33], "end": [0.52, -0.26]},
         "timing": {"max_ee_speed": 0.08, "repetitions": 5, "rest": 2.0,
                    "return_to_start": True}},
    ),
    StandardTest(
        "circle-v1",
        "Standard test: circle v1",
        "Three counter-clockwise circles (radius 70 mm) in front of the trunk, patient-driven "
        "in path guidance; fixed geometry and timing caps.",
        "active-constrained",
        {"name": "standard circle v1",
         "path": {"kind": "circle", "centre": [0.45, -0.28], "radius": 0.07},
         "timing": {"max_ee_speed": 0.06, "repetitions": 3, "rest": 2.0}},
    ),
)
_BY_HASH: dict[tuple[str, str], StandardTest] = {(t.hash, t.mode): t for t in STANDARD_TESTS}


def match_standard_test(spec: dict[str, Any] | None, mode: str | None) -> StandardTest | None:
    """The standard test whose specification and mode these are, or None."""
    if spec is None or mode is None:
        return None
    try:
        h = spec_hash(spec)
    except ValueError:
        return None
    return _BY_HASH.get((h, mode))
