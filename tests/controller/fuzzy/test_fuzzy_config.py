"""Rule files: the shipped files load (units converted), and every kind of mistake is reported
with the dotted field that holds it."""

from __future__ import annotations

import copy
import re
import tomllib

import numpy as np
import pytest

from controller.fuzzy import (
    FUZZY_PD_FILE,
    PAPER_FILE,
    FuzzyConfigError,
    load_rule_file,
    rule_file_from_dict,
    system_from_dict,
)
from controller.model import units


@pytest.fixture()
def paper_data() -> dict:
    return tomllib.loads(PAPER_FILE.read_text(encoding="utf-8"))


@pytest.fixture()
def pd_data() -> dict:
    return tomllib.loads(FUZZY_PD_FILE.read_text(encoding="utf-8"))


def _error(data: dict) -> FuzzyConfigError:
    with pytest.raises(FuzzyConfigError) as info:
        rule_file_from_dict(data, "test.toml")
    assert isinstance(info.value, ValueError)
    assert "invalid fuzzy rule file test.toml" in str(info.value)
    return info.value


def test_shipped_files_load_in_si():
    paper = load_rule_file("paper")
    assert paper.name == "paper-fuzzy"
    e = paper.joints["shoulder"].inputs[0]
    assert e.universe == (units.deg(-40.0), units.deg(40.0))
    assert e.unit == "rad"
    assert e.term_names == ("NL", "NM", "NS", "ZR", "PS", "PM", "PL")
    assert paper.joints["shoulder"].output_names == ("u_flex", "u_ext")
    assert len(paper.joints["elbow"].rules) == 7
    pd = load_rule_file(FUZZY_PD_FILE)
    s = pd.joints["elbow"]
    assert s.input_names == ("e", "de")
    assert s.inputs[1].unit == "rad/s"
    assert s.inputs[1].universe == pytest.approx((units.deg(-80.0), units.deg(80.0)))
    assert len(s.rules) == 49
    assert load_rule_file("fuzzy_pd").name == load_rule_file("fuzzy-pd").name == "fuzzy-pd"


def test_fuzzy_pd_surface_is_a_sensible_pd_law():
    s = load_rule_file("fuzzy-pd").joints["shoulder"]
    e = units.deg(np.linspace(-40.0, 40.0, 81))
    de = units.deg(np.linspace(-80.0, 80.0, 81))
    E, DE = np.meshgrid(e, de, indexing="ij")
    u = s.evaluate_array(E.ravel(), DE.ravel())[0].reshape(E.shape)
    assert u[40, 40] == pytest.approx(0.0, abs=1e-12)  # at rest on target: no command
    np.testing.assert_allclose(u, -u[::-1, ::-1], atol=1e-12)  # odd symmetry
    assert np.all(np.diff(u[:, 40]) >= -1e-12)  # de = 0: more error -> more command
    assert np.all(np.diff(u[40, :]) >= -1e-12)  # e = 0: error growing -> more command
    assert np.all(u[41:, 41:] > 0) and np.all(u[:40, :40] < 0)  # same signs push the same way
    # (min/max Mamdani is not monotone everywhere: e.g. at de = -15 deg/s the NL and NM rows
    # both map NS to NL, so raising e from -25 to -24.5 deg strengthens NL)
    assert u.max() == pytest.approx(8.0 / 9.0, abs=1e-12)
    # the diagonal table: e PS with de NS cancel (label index 4 + 2 - 3 = 3 = ZR)
    assert s.evaluate(units.deg(10.0), units.deg(-20.0))[0] == pytest.approx(0.0, abs=1e-12)


def test_joints_may_differ(paper_data):
    d = copy.deepcopy(paper_data)
    el = d["joints"]["elbow"]["inputs"]["e"]
    el["universe"] = [-20.0, 20.0]
    for name, spec in el["sets"].items():
        spec["points"] = [p / 2.0 for p in spec["points"]]
        assert name
    rf = rule_file_from_dict(d)
    assert rf.joints["elbow"] is not rf.joints["shoulder"]
    x = units.deg(10.0)
    assert rf.joints["elbow"].evaluate(x)[0] == pytest.approx(
        rf.joints["shoulder"].evaluate(2 * x)[0], abs=1e-12
    )
    tables = rf.compile()
    assert tables["elbow"] is not tables["shoulder"]


@pytest.mark.parametrize(
    ("mutate", "field", "match"),
    [
        (
            lambda d: d["joints"]["shoulder"]["rules"][3].__setitem__("if", "e is XX"),
            "joints.shoulder.rules.3.if",
            r"unknown set 'XX' of input 'e' \(known: NL, NM, NS, ZR, PS, PM, PL\)",
        ),
        (
            lambda d: d["joints"]["elbow"]["rules"][0].__setitem__("then", ["u_flex is BIG"]),
            "joints.elbow.rules.0.then",
            r"unknown set 'BIG' of output 'u_flex'",
        ),
        (
            lambda d: d["joints"]["elbow"]["rules"][0].__setitem__("if", "angle is NL"),
            "joints.elbow.rules.0.if",
            r"unknown input variable 'angle'",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"]["sets"]["NM"].__setitem__(
                "points", [-50.0, -20.0, -10.0]
            ),
            "joints.shoulder.inputs.e.sets.NM",
            r"point\(s\) \[-50.0\] outside the universe \[-40, 40\] deg",
        ),
        (
            lambda d: d["joints"]["shoulder"]["outputs"]["u_ext"]["sets"]["PL"].__setitem__(
                "points", [2.0 / 3.0, 1.0, 4.0 / 3.0]
            ),
            "joints.shoulder.outputs.u_ext.sets.PL",
            r"outside the universe \[-1, 1\] 1",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"]["sets"]["NM"].__setitem__(
                "points", [-10.0, -20.0, -30.0]
            ),
            "joints.shoulder.inputs.e.sets.NM",
            r"a <= b <= c",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"].__setitem__("universe", [40.0, -40.0]),
            "joints.shoulder.inputs.e.universe",
            r"lo < hi",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"].__setitem__(
                "universe", [float("nan"), 40.0]
            ),
            "joints.shoulder.inputs.e.universe.0",
            r"finite number",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"]["sets"]["ZR"].__setitem__(
                "points", [-10.0, float("inf"), 10.0]
            ),
            "joints.shoulder.inputs.e.sets.ZR.triangle.points.1",
            r"finite number",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"]["sets"]["ZR"].__setitem__(
                "shape", "hexagon"
            ),
            "joints.shoulder.inputs.e.sets.ZR",
            r"does not match any of the expected tags",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"]["sets"]["ZR"].__setitem__(
                "points", [-10.0, 10.0]
            ),
            "joints.shoulder.inputs.e.sets.ZR.triangle.points.2",
            r"Field required",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"].__setitem__("unit", "degree"),
            "joints.shoulder.inputs.e.unit",
            r"'deg', 'deg_s', 'rad', 'rad_s' or '1'",
        ),
        (
            lambda d: d["joints"]["shoulder"]["inputs"]["e"].__setitem__("univers", [0, 1]),
            "joints.shoulder.inputs.e.univers",
            r"Extra inputs are not permitted",
        ),
        (
            lambda d: d["joints"]["shoulder"]["rules"][1].__setitem__("weight", 1.5),
            "joints.shoulder.rules.1.weight",
            r"less than or equal to 1",
        ),
        (
            lambda d: d["joints"]["shoulder"].__setitem__("defuzzifier", "bisector"),
            "joints.shoulder.defuzzifier",
            r"'centroid'",
        ),
        (lambda d: d["joints"].pop("elbow"), "joints.elbow", r"Field required"),
        (lambda d: d.__setitem__("schema_version", 2), "schema_version", r"1"),
        (
            lambda d: [
                r.__setitem__("then", [r["then"][0]]) for r in d["joints"]["elbow"]["rules"]
            ],
            "joints.elbow",
            r"output\(s\) \['u_ext'\] appear in no rule",
        ),
        (
            lambda d: d["joints"]["shoulder"]["outputs"].__setitem__(
                "e", d["joints"]["shoulder"]["outputs"]["u_ext"]
            ),
            "joints.shoulder.outputs",
            r"used for an input and an output",
        ),
    ],
)
def test_errors_name_the_field(paper_data, mutate, field, match):
    mutate(paper_data)
    err = _error(paper_data)
    assert err.field == field, err.errors
    assert any(loc == field and re.search(match, msg) for loc, msg in err.errors), err.errors


def test_all_errors_are_collected(paper_data):
    paper_data["joints"]["shoulder"]["rules"][0]["if"] = "e is A"
    paper_data["joints"]["shoulder"]["rules"][1]["if"] = "e is B"
    paper_data["joints"]["elbow"]["inputs"]["e"]["universe"] = [-10.0, 10.0]
    err = _error(paper_data)
    fields = [loc for loc, _ in err.errors]
    assert "joints.shoulder.rules.0.if" in fields
    assert "joints.shoulder.rules.1.if" in fields
    assert "joints.elbow.inputs.e.sets.NL" in fields  # NL at -30..-20 now outside [-10, 10]


@pytest.mark.parametrize(
    ("mutate", "field", "match"),
    [
        (
            lambda t: t["cells"][2].__setitem__(3, "HUGE"),
            "joints.shoulder.tables.0.cells.2.3",
            r"unknown set 'HUGE' of output 'u'",
        ),
        (lambda t: t["cells"].pop(), "joints.shoulder.tables.0.cells", r"6 rows, 'e' has 7 sets"),
        (
            lambda t: t["cells"][0].pop(),
            "joints.shoulder.tables.0.cells.0",
            r"6 cells, 'de' has 7 sets",
        ),
        (lambda t: t.__setitem__("row", "err"), "joints.shoulder.tables.0.row", r"unknown input"),
        (lambda t: t.__setitem__("col", "e"), "joints.shoulder.tables.0.col", r"the same input"),
        (
            lambda t: t.__setitem__("output", "v"),
            "joints.shoulder.tables.0.output",
            r"unknown output",
        ),
    ],
)
def test_table_errors(pd_data, mutate, field, match):
    mutate(pd_data["joints"]["shoulder"]["tables"][0])
    err = _error(pd_data)
    assert err.field == field, err.errors
    assert re.search(match, err.errors[0][1]), err.errors


def test_empty_cells_mean_no_rule(pd_data):
    t = pd_data["joints"]["shoulder"]["tables"][0]
    t["cells"] = [
        ["" if (i + j) % 2 else c for j, c in enumerate(row)] for i, row in enumerate(t["cells"])
    ]
    rf = rule_file_from_dict(pd_data)
    assert len(rf.joints["shoulder"].rules) == 25
    assert len(rf.joints["elbow"].rules) == 49


def test_toml_syntax_error_and_nan_literal(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("schema_version = 1\nname = [\n", encoding="utf-8")
    with pytest.raises(FuzzyConfigError) as info:
        load_rule_file(bad)
    assert info.value.field == "<toml>"
    text = PAPER_FILE.read_text(encoding="utf-8").replace(
        "universe = [-40.0, 40.0]", "universe = [-40.0, nan]", 1
    )
    f = tmp_path / "nan.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(FuzzyConfigError) as info:
        load_rule_file(f)
    assert info.value.field == "joints.shoulder.inputs.e.universe.1"
    with pytest.raises(FileNotFoundError):
        load_rule_file(tmp_path / "missing.toml")


def test_system_from_dict(paper_data):
    s = system_from_dict(paper_data["joints"]["shoulder"], name="one")
    assert s.evaluate(units.deg(23.7))[0] == pytest.approx(0.688139, abs=1e-6)
    d = copy.deepcopy(paper_data["joints"]["shoulder"])
    d["rules"][0]["if"] = "e is"
    with pytest.raises(FuzzyConfigError) as info:
        system_from_dict(d)
    assert info.value.field == "rules.0.if"
    with pytest.raises(FuzzyConfigError) as info:
        system_from_dict({"inputs": {}, "outputs": {}})
    assert info.value.field == "inputs"
