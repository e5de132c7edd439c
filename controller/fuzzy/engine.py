"""General Mamdani inference: linguistic variables, rules, exact continuous-centroid evaluation.

Inference (fixed, the classic Mamdani scheme the paper's C routine implements):

- fuzzification: each crisp input is first clipped to its universe, then every set's degree is
  computed in closed form;
- rule firing: AND = min, OR = max, NOT = 1 - x, over any number of inputs, then multiplied by
  the rule's weight in [0, 1];
- implication: min (each consequent set is clipped at its rule's firing strength);
- aggregation: max (over all rules, per output; several rules with the same consequent set clip
  it at their largest strength);
- defuzzification: the centroid of the aggregate over the output universe, the CONTINUOUS
  integral computed exactly (see :mod:`controller.fuzzy.centroid`), not a sampled sum. When no
  rule fires the output is the variable's ``default``.

Units: the engine is unit-agnostic (it works in whatever unit the variables were built in). The
rule-file loader (:mod:`controller.fuzzy.config`) converts degrees to radians, so a system loaded
from a file takes SI inputs (rad, rad/s) like every other part of the controller.

This exact engine is the reference; the control loop calls its compiled table
(:func:`controller.fuzzy.compiled.compile_system`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.fuzzy.centroid import OutputPlan
from controller.fuzzy.errors import FuzzyDefinitionError, FuzzyInputError
from controller.fuzzy.membership import MembershipFunction
from controller.fuzzy.rules import KEYWORDS, NAME_RE, Expr, parse_antecedent, parse_consequent

__all__ = ["FuzzySystem", "Rule", "Variable"]

FloatArray = npt.NDArray[np.float64]


class Variable:
    """A linguistic variable: a name, a universe [lo, hi] and named sets (terms).

    Every set's defining points must lie inside the universe (a set reaching beyond it would be
    silently cut: write the cut explicitly, e.g. ``Triangle(2/3, 1, 1)`` on [-1, 1]).
    ``default`` is used by outputs when no rule fires. ``unit`` is informational ("rad", "1").
    """

    def __init__(
        self,
        name: str,
        universe: tuple[float, float],
        terms: Iterable[tuple[str, MembershipFunction]],
        unit: str = "1",
        default: float = 0.0,
    ) -> None:
        _check_name(name, "variable")
        lo, hi = (float(v) for v in universe)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise FuzzyDefinitionError(
                f"variable {name!r}: universe [{lo}, {hi}] must be finite with lo < hi"
            )
        items = list(terms)
        if not items:
            raise FuzzyDefinitionError(f"variable {name!r} has no sets")
        seen: set[str] = set()
        for tname, mf in items:
            _check_name(tname, f"set of {name!r}")
            if tname in seen:
                raise FuzzyDefinitionError(f"variable {name!r}: set {tname!r} defined twice")
            seen.add(tname)
            outside = [p for p in mf.points() if not lo <= p <= hi]
            if outside:
                raise FuzzyDefinitionError(
                    f"variable {name!r}: set {tname!r} has point(s) {outside} outside the "
                    f"universe [{lo:g}, {hi:g}]; widen the universe or cut the set at its edge"
                )
        if not math.isfinite(default):
            raise FuzzyDefinitionError(f"variable {name!r}: default {default!r} is not finite")
        self.name = name
        self.lo = lo
        self.hi = hi
        self.unit = unit
        self.default = float(default)
        self.term_names: tuple[str, ...] = tuple(t for t, _ in items)
        self.mfs: tuple[MembershipFunction, ...] = tuple(m for _, m in items)

    @property
    def universe(self) -> tuple[float, float]:
        return (self.lo, self.hi)

    def term(self, name: str) -> MembershipFunction:
        return self.mfs[self.term_names.index(name)]

    def __repr__(self) -> str:
        return f"Variable({self.name!r}, [{self.lo:g}, {self.hi:g}], {list(self.term_names)})"


def _check_name(name: str, what: str) -> None:
    if not NAME_RE.match(name) or name.lower() in KEYWORDS:
        raise FuzzyDefinitionError(
            f"{what} name {name!r} must be an identifier (letters, digits, _) and not a keyword"
        )


@dataclass(frozen=True, slots=True)
class Rule:
    """IF antecedent THEN (output, set) pairs, firing strength scaled by ``weight`` in [0, 1]."""

    antecedent: Expr
    consequents: tuple[tuple[int, int], ...]
    weight: float = 1.0
    text: str = ""


class FuzzySystem:
    """A Mamdani system with ordered inputs and outputs.

    ``evaluate(*x)`` takes one crisp value per input (in input order) and returns one crisp
    value per output (tuple, output order). Rules are given as ``(antecedent, consequent)``
    strings (optionally with a weight) or as :class:`Rule` objects.
    """

    def __init__(
        self,
        inputs: Sequence[Variable],
        outputs: Sequence[Variable],
        rules: Sequence[Rule | tuple[str, str] | tuple[str, str, float]],
        name: str = "",
    ) -> None:
        if not inputs or not outputs:
            raise FuzzyDefinitionError(f"system {name!r} needs at least one input and one output")
        names = [v.name for v in (*inputs, *outputs)]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise FuzzyDefinitionError(f"system {name!r}: variable name(s) {dup} used twice")
        self.name = name
        self.inputs = tuple(inputs)
        self.outputs = tuple(outputs)
        parsed: list[Rule] = []
        for r in rules:
            if isinstance(r, Rule):
                parsed.append(r)
                continue
            weight = float(r[2]) if len(r) == 3 else 1.0
            parsed.append(
                Rule(
                    parse_antecedent(r[0], self.inputs),
                    tuple(parse_consequent(r[1], self.outputs)),
                    weight,
                    f"IF {r[0]} THEN {r[1]}",
                )
            )
        if not parsed:
            raise FuzzyDefinitionError(f"system {name!r} has no rules")
        for r in parsed:
            if not (math.isfinite(r.weight) and 0.0 <= r.weight <= 1.0):
                raise FuzzyDefinitionError(f"rule {r.text!r}: weight {r.weight!r} not in [0, 1]")
        used = {o for r in parsed for o, _ in r.consequents}
        unused = [v.name for i, v in enumerate(self.outputs) if i not in used]
        if unused:
            raise FuzzyDefinitionError(f"system {name!r}: output(s) {unused} appear in no rule")
        self.rules = tuple(parsed)
        self.plans = tuple(OutputPlan(v.lo, v.hi, v.mfs) for v in self.outputs)
        # per output: (rule index, set index, weight)
        self._links: tuple[tuple[tuple[int, int, float], ...], ...] = tuple(
            tuple(
                (ri, t, r.weight)
                for ri, r in enumerate(self.rules)
                for o2, t in r.consequents
                if o2 == o
            )
            for o in range(len(self.outputs))
        )

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.outputs)

    @property
    def piecewise_linear(self) -> bool:
        """True when every output set is piecewise linear (fully exact, vectorised path)."""
        return all(p.piecewise_linear for p in self.plans)

    # ---------------------------------------------------------------- scalar
    def cut_levels(self, *x: float) -> list[list[float]]:
        """Clip level of every output set, ``[output][set]``, for crisp inputs ``x``."""
        if len(x) != len(self.inputs):
            raise FuzzyInputError(
                f"system {self.name!r} takes {len(self.inputs)} input(s) "
                f"{list(self.input_names)}, got {len(x)}"
            )
        mus: list[list[float]] = []
        for var, raw in zip(self.inputs, x, strict=True):
            v = float(raw)
            if v != v:
                raise FuzzyInputError(f"input {var.name!r} of {self.name!r} is NaN")
            v = var.lo if v < var.lo else var.hi if v > var.hi else v
            mus.append([mf.mu(v) for mf in var.mfs])
        strength = [r.antecedent.eval(mus) for r in self.rules]
        out = []
        for o, links in enumerate(self._links):
            alpha = [0.0] * self.plans[o].n_terms
            for ri, t, w in links:
                s = strength[ri] * w
                if s > alpha[t]:
                    alpha[t] = s
            out.append(alpha)
        return out

    def evaluate(self, *x: float) -> tuple[float, ...]:
        """Crisp outputs (output order) for crisp inputs ``x`` (input order). Exact, ~20-60 us."""
        out = []
        for o, alpha in enumerate(self.cut_levels(*x)):
            c = self.plans[o].centroid(alpha)
            out.append(self.outputs[o].default if c is None else c)
        return tuple(out)

    # ------------------------------------------------------------ vectorised
    def cut_levels_array(self, *x: npt.ArrayLike) -> list[FloatArray]:
        """Clip levels for N inputs: one (N, n_sets) array per output."""
        if len(x) != len(self.inputs):
            raise FuzzyInputError(
                f"system {self.name!r} takes {len(self.inputs)} input(s), got {len(x)}"
            )
        arrs = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64).ravel() for a in x))
        mus: list[list[FloatArray]] = []
        for var, a in zip(self.inputs, arrs, strict=True):
            if np.isnan(a).any():
                raise FuzzyInputError(f"input {var.name!r} of {self.name!r} contains NaN")
            a = np.clip(a, var.lo, var.hi)
            mus.append([mf.mu_array(a) for mf in var.mfs])
        n = arrs[0].size
        strength = [np.broadcast_to(r.antecedent.eval_array(mus), (n,)) for r in self.rules]
        out = []
        for o, links in enumerate(self._links):
            alpha = np.zeros((n, self.plans[o].n_terms))
            for ri, t, w in links:
                np.maximum(alpha[:, t], strength[ri] * w, out=alpha[:, t])
            out.append(alpha)
        return out

    def evaluate_array(self, *x: npt.ArrayLike) -> FloatArray:
        """Exact outputs for N inputs (1-D arrays, broadcast): shape (n_outputs, N)."""
        levels = self.cut_levels_array(*x)
        return np.stack(
            [
                self.plans[o].centroid_array(alpha, self.outputs[o].default)
                for o, alpha in enumerate(levels)
            ]
        )

    def __repr__(self) -> str:
        return (
            f"FuzzySystem({self.name!r}, inputs={list(self.input_names)}, "
            f"outputs={list(self.output_names)}, rules={len(self.rules)})"
        )
