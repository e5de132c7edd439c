"""Request bodies shared by the link benchmarks (API units: mm, deg, kg)."""

from __future__ import annotations

from typing import Any

PATIENT: dict[str, Any] = {
    "identifier": "BENCH-0",
    "given_name": "Bench",
    "family_name": "Patient",
    "birth_date": "1960-01-01",
    "sex": "female",
    "affected_side": "right",
    "body_mass_kg": 70.0,
    "upper_arm_length_mm": 300.0,
    "forearm_length_mm": 340.0,
    "rom": {
        "shoulder_min_deg": -100.0,
        "shoulder_max_deg": 40.0,
        "elbow_min_deg": 10.0,
        "elbow_max_deg": 130.0,
    },
    "max_ee_speed_mm_s": 80.0,
    "consent": {"given": True, "date": "2026-01-10", "scope": "benchmark"},
}

EXERCISE: dict[str, Any] = {
    "name": "Bench circle",
    "spec": {
        "path": {"kind": "circle", "centre": [0.42, -0.30], "radius": 0.08},
        "timing": {"max_ee_speed": 0.06},
    },
    "mode": "passive",
    "controller": "fuzzy-pd",
}
