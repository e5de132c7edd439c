"""The trajectory spec: JSON round trip of every kind, and validation errors naming the field."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest
from pydantic import ValidationError

from controller.trajectory import (
    ADL_PRESETS,
    MAX_WAYPOINTS,
    Adl,
    Arc,
    Circle,
    ExerciseSpec,
    JointMinJerk,
    JointStep,
    JointWaypoints,
    Line,
    Polyline,
    Spline,
    TimingSpec,
    parse_path,
)

EXAMPLES = [
    JointStep(start=(-1.2, 0.4), target=(-0.5, 1.2), hold=3.0),
    JointMinJerk(start=(-1.2, 0.4), target=(-0.5, 1.2), duration=6.0),
    JointMinJerk(start=(-1.2, 0.4), target=(-0.5, 1.2)),
    JointWaypoints(waypoints=((-1.2, 0.4), (-0.8, 0.9), (-0.4, 0.5)), dwell=0.5),
    JointWaypoints(waypoints=((-1.2, 0.4), (-0.8, 0.9), (-0.4, 0.5)), interpolation="catmull_rom"),
    Line(start=(0.3, -0.2), end=(0.6, -0.2)),
    Circle(centre=(0.45, 0.0), radius=0.15, start_angle=0.5, direction="cw", turns=2.5),
    Arc(centre=(0.45, 0.0), radius=0.1, start_angle=0.0, end_angle=-2.0),
    Polyline(points=((0.3, 0.0), (0.5, 0.0), (0.5, 0.2)), corner_radius=0.02, closed=True),
    Spline(waypoints=((0.3, 0.0), (0.4, 0.1), (0.5, 0.0)), method="natural_cubic"),
    *(Adl(preset=p, rom_fraction=0.6) for p in ADL_PRESETS),  # type: ignore[arg-type]
]


def test_examples_cover_every_kind() -> None:
    kinds = {e.kind for e in EXAMPLES}
    assert kinds == {
        "joint_step", "joint_min_jerk", "joint_waypoints", "line", "circle", "arc",
        "polyline", "spline", "adl",
    }  # fmt: skip


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda e: e.kind)
def test_json_round_trip(path: object) -> None:
    ex = ExerciseSpec(name="t", path=path, timing=TimingSpec(repetitions=3, rest=2.0))  # type: ignore[arg-type]
    text = ex.model_dump_json()
    back = ExerciseSpec.model_validate_json(text)
    assert back == ex
    assert json.loads(text)["path"]["kind"] == ex.path.kind
    # The bare path parses from JSON and from a dict, through the discriminated union.
    assert parse_path(ex.path.model_dump_json()) == ex.path
    assert parse_path(json.loads(ex.path.model_dump_json())) == ex.path


def test_json_schema_has_discriminator() -> None:
    schema = ExerciseSpec.model_json_schema()
    text = json.dumps(schema)
    assert '"discriminator"' in text and '"circle"' in text


def _loc(exc: ValidationError) -> list[tuple[object, ...]]:
    return [tuple(e["loc"]) for e in exc.errors()]


@pytest.mark.parametrize(
    ("data", "loc"),
    [
        ({"kind": "circle", "centre": [0.4, 0.0], "radius": math.nan}, ("circle", "radius")),
        ({"kind": "circle", "centre": [math.inf, 0.0], "radius": 0.1}, ("circle", "centre", 0)),
        ({"kind": "circle", "centre": [0.4, 0.0], "radius": 0.0}, ("circle", "radius")),
        ({"kind": "circle", "centre": [0.4, 0.0], "radius": 0.1, "turns": 0}, ("circle", "turns")),
        ({"kind": "circle", "centre": [0.4, 0.0], "radius": 0.1, "direction": "up"},
         ("circle", "direction")),
        ({"kind": "line", "start": [0.4, 0.0], "end": [0.4, 0.0]}, ("line", "end")),
        ({"kind": "line", "start": [0.4, 0.0], "end": [99.0, 0.0]}, ("line", "end", 0)),
        ({"kind": "line", "start": [0.4, 0.0]}, ("line", "end")),
        ({"kind": "line", "start": [0.4, 0.0], "end": [0.5, 0.0], "speed": 1}, ("line", "speed")),
        ({"kind": "arc", "centre": [0.4, 0.0], "radius": 0.1, "start_angle": 1.0,
          "end_angle": 1.0}, ("arc", "end_angle")),
        ({"kind": "arc", "centre": [0.4, 0.0], "radius": 0.1, "start_angle": -3.0,
          "end_angle": 3.5}, ("arc", "end_angle")),
        ({"kind": "polyline", "points": [[0.3, 0.0]]}, ("polyline", "points")),
        ({"kind": "polyline", "points": [[0.3, 0.0], [0.3, 0.0], [0.4, 0.0]]},
         ("polyline", "points")),
        ({"kind": "polyline", "points": [[0.3, 0.0], [0.4, 0.0]], "closed": True},
         ("polyline", "closed")),
        ({"kind": "spline", "waypoints": [[0.3 + 1e-4 * i, 0.0] for i in range(MAX_WAYPOINTS + 1)]},
         ("spline", "waypoints")),
        ({"kind": "spline", "waypoints": [[0.3, 0.0], [0.4, math.nan]]},
         ("spline", "waypoints", 1, 1)),
        ({"kind": "joint_step", "start": [0.0, 0.5], "target": [0.0, 0.5]},
         ("joint_step", "target")),
        ({"kind": "joint_min_jerk", "start": [0.0, 0.5], "target": [0.3, 0.5], "duration": -1},
         ("joint_min_jerk", "duration")),
        ({"kind": "joint_waypoints", "waypoints": [[0.0, 0.5], [0.0, 0.5]]},
         ("joint_waypoints", "waypoints")),
        ({"kind": "adl", "preset": "juggling"}, ("adl", "preset")),
        ({"kind": "adl", "preset": "reach_up", "rom_fraction": 1.5}, ("adl", "rom_fraction")),
        ({"kind": "teleport", "to": [0, 0]}, ()),
    ],
)  # fmt: skip
def test_bad_path_names_the_field(data: dict[str, object], loc: tuple[object, ...]) -> None:
    with pytest.raises(ValidationError) as err:
        parse_path(data)
    locs = _loc(err.value)
    if loc:
        assert loc in locs, locs
    else:  # unknown kind: the discriminator itself is reported
        assert "union_tag_invalid" in {e["type"] for e in err.value.errors()}


def test_error_message_says_why() -> None:
    with pytest.raises(ValidationError) as err:
        parse_path({"kind": "polyline", "points": [[0.3, 0.0], [0.4, 0.0], [0.4, 0.0]]})
    assert "point 2" in str(err.value) and "point 1" in str(err.value)
    with pytest.raises(ValidationError) as err:
        parse_path({"kind": "line", "start": [0.4, 0.0], "end": [0.4, 0.0]})
    assert "zero length" in str(err.value)


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"max_ee_speed": 0}, "max_ee_speed"),
        ({"max_ee_speed": math.inf}, "max_ee_speed"),
        ({"max_ee_acceleration": math.nan}, "max_ee_acceleration"),
        ({"max_joint_speed": -1.0}, "max_joint_speed"),
        ({"repetitions": 0}, "repetitions"),
        ({"repetitions": 100000}, "repetitions"),
        ({"rest": -1}, "rest"),
        ({"profile": "fast"}, "profile"),
    ],
)
def test_bad_timing_names_the_field(data: dict[str, object], field: str) -> None:
    with pytest.raises(ValidationError) as err:
        TimingSpec.model_validate(data)
    assert (field,) in _loc(err.value)


def test_exercise_loc_is_nested() -> None:
    with pytest.raises(ValidationError) as err:
        ExerciseSpec.model_validate(
            {"path": {"kind": "circle", "centre": [0.4, 0.0], "radius": -1}, "schema_version": 1}
        )
    assert ("path", "circle", "radius") in _loc(err.value)
    with pytest.raises(ValidationError) as err:
        ExerciseSpec.model_validate(
            {"path": {"kind": "line", "start": [0, 0], "end": [0.1, 0]}, "schema_version": 2}
        )
    assert ("schema_version",) in _loc(err.value)


def test_specs_are_immutable() -> None:
    c = Circle(centre=(0.45, 0.0), radius=0.15)
    with pytest.raises(ValidationError):
        c.radius = 0.2  # type: ignore[misc]


SNAPSHOT = Path(__file__).with_name("exercise_spec.schema.json")


def _structure(node: object) -> object:
    """The schema without its prose (docstrings are not part of the contract)."""
    if isinstance(node, dict):
        return {k: _structure(v) for k, v in node.items() if k != "description"}
    if isinstance(node, list):
        return [_structure(v) for v in node]
    return node


def test_schema_snapshot() -> None:
    """The stored/wire schema changes only on purpose: regenerate the snapshot with
    PNEUMARM_UPDATE_SNAPSHOTS=1 and bump ExerciseSpec.schema_version if old specs break."""
    schema = json.dumps(_structure(ExerciseSpec.model_json_schema()), indent=1, sort_keys=True)
    schema += "\n"
    if os.environ.get("PNEUMARM_UPDATE_SNAPSHOTS") == "1":
        SNAPSHOT.write_text(schema, encoding="utf-8")
    assert SNAPSHOT.read_text(encoding="utf-8") == schema


@pytest.mark.parametrize(
    "field",
    [
        "max_ee_speed",
        "max_ee_acceleration",
        "max_ee_jerk",
        "max_joint_speed",
        "max_joint_acceleration",
        "max_joint_jerk",
    ],
)
def test_degenerate_timing_caps_are_rejected_naming_the_field(field: str) -> None:
    """A cap like 5e-324 used to reach the time law and divide by zero (found by the backend's
    schemathesis run); it is now a validation error on that field."""
    from pydantic import ValidationError

    from controller.trajectory import TimingSpec

    with pytest.raises(ValidationError) as exc:
        TimingSpec.model_validate({field: 5e-324})
    assert exc.value.errors()[0]["loc"] == (field,)
