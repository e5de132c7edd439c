"""Fuzzy rule files: TOML, one rule base per joint, validated by a pydantic v2 schema.

Layout (see ``paper.toml`` and ``fuzzy_pd.toml`` beside this module)::

    schema_version = 1
    name = "paper-fuzzy"
    [joints.shoulder]                     # one system per joint; shoulder and elbow may differ
    [joints.shoulder.inputs.e]
    unit = "deg"                          # deg | deg_s | rad | rad_s | 1
    universe = [-40.0, 40.0]
    sets.NL = { shape = "shoulder_left", points = [-30.0, -20.0] }
    sets.NM = { shape = "triangle", points = [-30.0, -20.0, -10.0] }
    [joints.shoulder.outputs.u_flex]
    unit = "1"
    universe = [-1.0, 1.0]
    default = 0.0                         # output when no rule fires
    sets.NL = { shape = "triangle", points = [-1.0, -1.0, -0.6666666666666666] }
    [[joints.shoulder.rules]]
    if = "e is NL"
    then = ["u_flex is NL", "u_ext is PL"]
    weight = 1.0                          # optional, in [0, 1]
    [[joints.shoulder.tables]]            # optional shorthand: a 2-input rule matrix
    output = "u"; row = "e"; col = "de"   # cells[r][c] = output set ("" = no rule)
    cells = [["NL", "NL", ...], ...]      # rows/cols in the order the sets are declared

Shapes: triangle [a, b, c], trapezoid [a, b, c, d], shoulder_left [c, d], shoulder_right [a, b],
gaussian {mean, sigma}, bell {width, slope, center}. Every set must lie inside its universe.

Units: angles and angular rates are written in degrees (deg, deg/s) because the file is an
edge of the system edited by people; :func:`rule_file_from_dict` converts universes and set
parameters to radians (rad/s) with :mod:`controller.model.units`, so the loaded systems take SI
inputs. Outputs are dimensionless couple commands.

Every problem is reported as :class:`FuzzyConfigError` with the dotted field (for example
``joints.elbow.rules.3.if``) and a message naming the bad value.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from controller.fuzzy.compiled import CompiledFuzzy, compile_system
from controller.fuzzy.engine import FuzzySystem, Rule, Variable
from controller.fuzzy.errors import FuzzyConfigError, FuzzyDefinitionError
from controller.fuzzy.membership import (
    Bell,
    Gaussian,
    MembershipFunction,
    ShoulderLeft,
    ShoulderRight,
    Trapezoid,
    Triangle,
)
from controller.fuzzy.rules import parse_antecedent, parse_consequent
from controller.model import units

__all__ = [
    "FUZZY_PD_FILE",
    "PAPER_FILE",
    "RuleFile",
    "load_compiled",
    "load_rule_file",
    "rule_file_from_dict",
    "system_from_dict",
]

HERE = Path(__file__).resolve().parent
PAPER_FILE = HERE / "paper.toml"
FUZZY_PD_FILE = HERE / "fuzzy_pd.toml"
NAMED_FILES = {
    "paper": PAPER_FILE,
    "paper-fuzzy": PAPER_FILE,
    "fuzzy-pd": FUZZY_PD_FILE,
    "fuzzy_pd": FUZZY_PD_FILE,
}
_SCALE = {"deg": units.deg(1.0), "deg_s": units.deg(1.0), "rad": 1.0, "rad_s": 1.0, "1": 1.0}
_SI_UNIT = {"deg": "rad", "deg_s": "rad/s", "rad": "rad", "rad_s": "rad/s", "1": "1"}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class _Triangle(_Strict):
    shape: Literal["triangle"]
    points: tuple[float, float, float]


class _Trapezoid(_Strict):
    shape: Literal["trapezoid"]
    points: tuple[float, float, float, float]


class _ShoulderLeft(_Strict):
    shape: Literal["shoulder_left"]
    points: tuple[float, float]


class _ShoulderRight(_Strict):
    shape: Literal["shoulder_right"]
    points: tuple[float, float]


class _Gaussian(_Strict):
    shape: Literal["gaussian"]
    mean: float
    sigma: float = Field(gt=0)


class _Bell(_Strict):
    shape: Literal["bell"]
    width: float = Field(gt=0)
    slope: float = Field(gt=0)
    center: float


_SetSpec = Annotated[
    _Triangle | _Trapezoid | _ShoulderLeft | _ShoulderRight | _Gaussian | _Bell,
    Field(discriminator="shape"),
]
Unit = Literal["deg", "deg_s", "rad", "rad_s", "1"]


class _Input(_Strict):
    unit: Unit
    universe: tuple[float, float]
    sets: dict[str, _SetSpec] = Field(min_length=1)


class _Output(_Input):
    default: float = 0.0


class _Rule(_Strict):
    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, populate_by_name=True
    )
    if_: str = Field(alias="if", min_length=1)
    then: str | list[str] = Field(min_length=1)
    weight: float = Field(default=1.0, ge=0.0, le=1.0)


class _Table(_Strict):
    output: str
    row: str
    col: str
    cells: list[list[str]] = Field(min_length=1)
    weight: float = Field(default=1.0, ge=0.0, le=1.0)


class _System(_Strict):
    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, populate_by_name=True
    )
    description: str = ""
    and_: Literal["min"] = Field(default="min", alias="and")
    or_: Literal["max"] = Field(default="max", alias="or")
    implication: Literal["min"] = "min"
    aggregation: Literal["max"] = "max"
    defuzzifier: Literal["centroid"] = "centroid"
    inputs: dict[str, _Input] = Field(min_length=1)
    outputs: dict[str, _Output] = Field(min_length=1)
    rules: list[_Rule] = []
    tables: list[_Table] = []


class _Joints(_Strict):
    shoulder: _System
    elbow: _System


class _File(_Strict):
    schema_version: Literal[1]
    name: str = Field(min_length=1, max_length=100)
    description: str = ""
    joints: _Joints


@dataclass
class RuleFile:
    """A loaded rule file: one exact :class:`FuzzySystem` per joint (SI inputs)."""

    name: str
    description: str
    source: str
    joints: dict[str, FuzzySystem]
    _compiled: dict[int, CompiledFuzzy] = field(default_factory=dict, repr=False)

    def compile(self) -> dict[str, CompiledFuzzy]:
        """Compiled table per joint (joints sharing one identical system share one table)."""
        out = {}
        for joint, system in self.joints.items():
            if id(system) not in self._compiled:
                self._compiled[id(system)] = compile_system(system)
            out[joint] = self._compiled[id(system)]
        return out


def _pydantic_errors(exc: ValidationError, prefix: str) -> list[tuple[str, str]]:
    out = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"])
        out.append((f"{prefix}.{loc}" if prefix and loc else prefix or loc or "<root>", e["msg"]))
    return out


def _make_mf(spec: _SetSpec) -> MembershipFunction:
    if isinstance(spec, _Triangle):
        return Triangle(*spec.points)
    if isinstance(spec, _Trapezoid):
        return Trapezoid(*spec.points)
    if isinstance(spec, _ShoulderLeft):
        return ShoulderLeft(*spec.points)
    if isinstance(spec, _ShoulderRight):
        return ShoulderRight(*spec.points)
    if isinstance(spec, _Gaussian):
        return Gaussian(spec.mean, spec.sigma)
    return Bell(spec.width, spec.slope, spec.center)


def _variable(
    name: str, spec: _Input, loc: str, errors: list[tuple[str, str]], default: float = 0.0
) -> Variable | None:
    lo, hi = spec.universe
    n_err = len(errors)
    if not lo < hi:
        errors.append((f"{loc}.universe", f"[{lo:g}, {hi:g}] must have lo < hi"))
        return None
    terms = []
    for tname, sspec in spec.sets.items():
        try:
            mf = _make_mf(sspec)
        except FuzzyDefinitionError as exc:
            errors.append((f"{loc}.sets.{tname}", str(exc)))
            continue
        outside = [p for p in mf.points() if not lo <= p <= hi]
        if outside:
            errors.append(
                (
                    f"{loc}.sets.{tname}",
                    f"point(s) {outside} outside the universe [{lo:g}, {hi:g}] {spec.unit}: the "
                    "universe must cover every set (cut a set at the universe edge explicitly)",
                )
            )
            continue
        terms.append((tname, mf.scaled(_SCALE[spec.unit])))
    if len(errors) > n_err:
        return None
    k = _SCALE[spec.unit]
    try:
        return Variable(name, (lo * k, hi * k), terms, _SI_UNIT[spec.unit], default)
    except FuzzyDefinitionError as exc:
        errors.append((loc, str(exc)))
        return None


def _build(spec: _System, loc: str, name: str) -> tuple[FuzzySystem | None, list[tuple[str, str]]]:
    errors: list[tuple[str, str]] = []
    ins = [_variable(n, s, f"{loc}.inputs.{n}", errors) for n, s in spec.inputs.items()]
    outs = [
        _variable(n, s, f"{loc}.outputs.{n}", errors, s.default) for n, s in spec.outputs.items()
    ]
    clash = sorted(set(spec.inputs) & set(spec.outputs))
    if clash:
        errors.append((f"{loc}.outputs", f"name(s) {clash} used for an input and an output"))
    if errors:
        return None, errors
    inputs = [v for v in ins if v is not None]
    outputs = [v for v in outs if v is not None]
    rules: list[Rule] = []
    for i, r in enumerate(spec.rules):
        then = r.then if isinstance(r.then, str) else " and ".join(r.then)
        try:
            ante = parse_antecedent(r.if_, inputs)
        except FuzzyDefinitionError as exc:
            errors.append((f"{loc}.rules.{i}.if", str(exc)))
            continue
        try:
            cons = parse_consequent(then, outputs)
        except FuzzyDefinitionError as exc:
            errors.append((f"{loc}.rules.{i}.then", str(exc)))
            continue
        rules.append(Rule(ante, tuple(cons), r.weight, f"IF {r.if_} THEN {then}"))
    for i, t in enumerate(spec.tables):
        rules.extend(_table_rules(t, inputs, outputs, f"{loc}.tables.{i}", errors))
    if errors:
        return None, errors
    try:
        return FuzzySystem(inputs, outputs, rules, name), []
    except FuzzyDefinitionError as exc:
        return None, [(loc, str(exc))]


def _table_rules(
    t: _Table,
    inputs: list[Variable],
    outputs: list[Variable],
    loc: str,
    errors: list[tuple[str, str]],
) -> list[Rule]:
    names = {v.name: v for v in inputs}
    onames = {v.name: v for v in outputs}
    bad = [
        (f"{loc}.{key}", f"unknown {what} {val!r} (known: {', '.join(known)})")
        for key, val, known, what in (
            ("row", t.row, names, "input"),
            ("col", t.col, names, "input"),
            ("output", t.output, onames, "output"),
        )
        if val not in known
    ]
    if not bad and t.row == t.col:
        bad.append((f"{loc}.col", f"row and col are the same input {t.row!r}"))
    if bad:
        errors.extend(bad)
        return []
    rv, cv, ov = names[t.row], names[t.col], onames[t.output]
    if len(t.cells) != len(rv.term_names):
        errors.append(
            (f"{loc}.cells", f"{len(t.cells)} rows, {t.row!r} has {len(rv.term_names)} sets")
        )
        return []
    rules = []
    for r, row in enumerate(t.cells):
        if len(row) != len(cv.term_names):
            errors.append(
                (f"{loc}.cells.{r}", f"{len(row)} cells, {t.col!r} has {len(cv.term_names)} sets")
            )
            continue
        for c, label in enumerate(row):
            if label in ("", "-"):
                continue
            if label not in ov.term_names:
                errors.append(
                    (
                        f"{loc}.cells.{r}.{c}",
                        f"unknown set {label!r} of output {t.output!r} "
                        f"(known: {', '.join(ov.term_names)})",
                    )
                )
                continue
            ante = f"{t.row} is {rv.term_names[r]} and {t.col} is {cv.term_names[c]}"
            cons = f"{t.output} is {label}"
            rules.append(
                Rule(
                    parse_antecedent(ante, inputs),
                    tuple(parse_consequent(cons, outputs)),
                    t.weight,
                    f"IF {ante} THEN {cons}",
                )
            )
    return rules


def system_from_dict(data: dict[str, Any], source: str = "<dict>", name: str = "") -> FuzzySystem:
    """Validate one system table (the content of ``[joints.<joint>]``) and build it (SI)."""
    try:
        spec = _System.model_validate(data)
    except ValidationError as exc:
        raise FuzzyConfigError(source, _pydantic_errors(exc, "")) from None
    system, errors = _build(spec, "", name)
    if system is None:
        raise FuzzyConfigError(source, [(loc.lstrip("."), msg) for loc, msg in errors])
    return system


def rule_file_from_dict(data: dict[str, Any], source: str = "<dict>") -> RuleFile:
    """Validate a parsed rule file and build one system per joint. Raises FuzzyConfigError."""
    try:
        spec = _File.model_validate(data)
    except ValidationError as exc:
        raise FuzzyConfigError(source, _pydantic_errors(exc, "")) from None
    joints: dict[str, FuzzySystem] = {}
    errors: list[tuple[str, str]] = []
    specs = {"shoulder": spec.joints.shoulder, "elbow": spec.joints.elbow}
    for joint, sys_spec in specs.items():
        same = next((j for j in joints if _same(specs[j], sys_spec)), None)
        if same is not None:  # identical rule base: share the system (and its compiled table)
            joints[joint] = joints[same]
            continue
        system, errs = _build(sys_spec, f"joints.{joint}", f"{spec.name}/{joint}")
        errors.extend(errs)
        if system is not None:
            joints[joint] = system
    if errors:
        raise FuzzyConfigError(source, errors)
    return RuleFile(spec.name, spec.description, source, joints)


def _same(a: _System, b: _System) -> bool:
    return a.model_dump(exclude={"description"}) == b.model_dump(exclude={"description"})


def _resolve(name_or_path: str | Path) -> Path:
    if isinstance(name_or_path, str) and name_or_path in NAMED_FILES:
        return NAMED_FILES[name_or_path]
    return Path(name_or_path)


def load_rule_file(name_or_path: str | Path) -> RuleFile:
    """Load ``paper`` / ``fuzzy-pd`` (the shipped files) or a TOML rule file by path."""
    path = _resolve(name_or_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise FuzzyConfigError(str(path), [("<toml>", str(exc))]) from None
    return rule_file_from_dict(data, str(path))


@functools.lru_cache(maxsize=16)
def _compiled_cached(path: str, mtime_ns: int) -> dict[str, CompiledFuzzy]:
    return load_rule_file(path).compile()


def load_compiled(name_or_path: str | Path) -> dict[str, CompiledFuzzy]:
    """Compiled evaluator per joint (``{"shoulder": ..., "elbow": ...}``), cached per process
    while the file is unchanged. This is what controllers call at construction."""
    path = _resolve(name_or_path).resolve()
    return dict(_compiled_cached(str(path), path.stat().st_mtime_ns))
