"""Robot config loader: every missing field and every out-of-range value names its dotted field."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

import pytest

from controller.model import DEFAULT_ROBOT_FILE, ConfigError, load_robot, robot_from_dict

BASE: dict[str, Any] = tomllib.loads(DEFAULT_ROBOT_FILE.read_text(encoding="utf-8"))


def _leaves(d: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in d.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            out += _leaves(v, path + ".")
        else:
            out.append((path, v))
    return out


LEAVES = _leaves(BASE)
OPTIONAL = {"description"}
REQUIRED = [p for p, _ in LEAVES if p not in OPTIONAL]
NUMERIC = [p for p, v in LEAVES if isinstance(v, int | float) and not isinstance(v, bool)]


def _set(data: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    d = copy.deepcopy(data)
    *parents, leaf = path.split(".")
    node = d
    for p in parents:
        node = node[p]
    if value is _DELETE:
        del node[leaf]
    else:
        node[leaf] = value
    return d


_DELETE = object()


def test_the_field_lists_cover_the_file() -> None:
    assert len(REQUIRED) >= 30
    assert "links.upper_arm_length_mm" in NUMERIC
    assert "muscles.elbow.segments" in NUMERIC


@pytest.mark.parametrize("path", REQUIRED)
def test_every_missing_field_is_named(path: str) -> None:
    with pytest.raises(ConfigError) as ei:
        robot_from_dict(_set(BASE, path, _DELETE), source="test.toml")
    assert ei.value.field == path
    assert path in str(ei.value)
    assert "test.toml" in str(ei.value)


@pytest.mark.parametrize("path", NUMERIC)
@pytest.mark.parametrize("value", [1e9, -1e9])
def test_every_out_of_range_value_is_named(path: str, value: float) -> None:
    with pytest.raises(ConfigError) as ei:
        robot_from_dict(_set(BASE, path, value))
    assert ei.value.field == path
    assert isinstance(ei.value, ValueError)


@pytest.mark.parametrize("path", NUMERIC)
def test_every_non_number_is_named(path: str) -> None:
    with pytest.raises(ConfigError) as ei:
        robot_from_dict(_set(BASE, path, "lots"))
    assert ei.value.field == path


@pytest.mark.parametrize(
    ("path", "value"),
    [
        ("links.upper_arm_length_mm", 50.0),  # gt=50
        ("links.forearm_mass_kg", -0.01),
        ("transmission.muscles_per_couple", 0),
        ("limits.max_pressure_mpa", 1.01),
        ("limits.max_pressure_mpa", 0.0),
        ("joints.elbow.max_deg", 180.5),
        ("schema_version", 2),
        ("name", ""),
    ],
)
def test_boundary_values_are_rejected(path: str, value: Any) -> None:
    with pytest.raises(ConfigError) as ei:
        robot_from_dict(_set(BASE, path, value))
    assert ei.value.field == path


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        ("joints.shoulder.max_deg", -120.0, "joints.shoulder"),  # max below min
        ("muscles.elbow.max_diameter_mm", 20.0, "muscles.elbow"),  # below the rest diameter
        ("muscles.shoulder.max_contraction_mm", 500.0, "muscles.shoulder"),  # > length
    ],
)
def test_cross_field_errors_name_the_table(path: str, value: float, field: str) -> None:
    with pytest.raises(ConfigError) as ei:
        robot_from_dict(_set(BASE, path, value))
    assert ei.value.field == field


def test_unknown_keys_are_rejected() -> None:
    with pytest.raises(ConfigError) as ei:
        robot_from_dict(_set(BASE, "links.upper_arm_lenght_mm", 400.0))
    assert ei.value.field == "links.upper_arm_lenght_mm"


def test_default_file_converts_to_si() -> None:
    r = robot_from_dict(BASE)
    assert r.l1 == pytest.approx(0.435) and r.l2 == pytest.approx(0.385)
    assert r.pulley_radius == pytest.approx(0.03183)
    assert r.shoulder.lower == pytest.approx(math.radians(-110))
    assert r.elbow.upper == pytest.approx(math.radians(160))
    assert r.max_pressure == pytest.approx(0.24e6)
    assert r.elbow_muscle.max_contraction == pytest.approx(0.090)


def test_unreadable_and_invalid_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as ei:
        load_robot(tmp_path / "missing.toml")
    assert ei.value.field == "<file>"
    bad = tmp_path / "bad.toml"
    bad.write_text("links = [", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_robot(bad)
