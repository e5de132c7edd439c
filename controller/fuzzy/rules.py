"""Rule antecedents and consequents: a tiny expression language and its parser.

Grammar (keywords ``is``, ``and``, ``or``, ``not`` are case-insensitive; names are not)::

    antecedent := disj
    disj       := conj ("or" conj)*          OR  = max
    conj       := unary ("and" unary)*       AND = min (binds tighter than "or")
    unary      := "not" unary | "(" disj ")" | NAME "is" ["not"] NAME     NOT = 1 - x
    consequent := NAME "is" NAME ("and" NAME "is" NAME)*

Example: ``"e is NS and (de is ZR or de is PS)"``, consequent ``"u_flex is NS"``.
Parsed expressions hold variable and term *indices*, so evaluating them needs only a list (per
input) of lists (per term) of membership degrees.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from controller.fuzzy.errors import RuleSyntaxError

__all__ = ["And", "Expr", "Is", "Not", "Or", "parse_antecedent", "parse_consequent"]

FloatArray = npt.NDArray[np.float64]
NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
KEYWORDS = frozenset({"is", "and", "or", "not"})
_TOKEN = re.compile(r"\s*(?:(\()|(\))|([A-Za-z_][A-Za-z0-9_]*)|(\S))")


class _Named(Protocol):
    @property
    def name(self) -> str: ...

    @property
    def term_names(self) -> tuple[str, ...]: ...


class Expr:
    """Antecedent node. ``eval`` takes degrees ``mus[var][term]`` (floats); ``eval_array`` the
    same with arrays of equal shape; both return the firing strength in [0, 1]."""

    def eval(self, mus: Sequence[Sequence[float]]) -> float:
        raise NotImplementedError

    def eval_array(self, mus: Sequence[Sequence[FloatArray]]) -> FloatArray:
        raise NotImplementedError

    def variables(self) -> frozenset[int]:
        raise NotImplementedError


@dataclass(frozen=True, slots=True)
class Is(Expr):
    var: int
    term: int

    def eval(self, mus: Sequence[Sequence[float]]) -> float:
        return mus[self.var][self.term]

    def eval_array(self, mus: Sequence[Sequence[FloatArray]]) -> FloatArray:
        return mus[self.var][self.term]

    def variables(self) -> frozenset[int]:
        return frozenset((self.var,))


@dataclass(frozen=True, slots=True)
class Not(Expr):
    item: Expr

    def eval(self, mus: Sequence[Sequence[float]]) -> float:
        return 1.0 - self.item.eval(mus)

    def eval_array(self, mus: Sequence[Sequence[FloatArray]]) -> FloatArray:
        return 1.0 - self.item.eval_array(mus)

    def variables(self) -> frozenset[int]:
        return self.item.variables()


@dataclass(frozen=True, slots=True)
class And(Expr):
    items: tuple[Expr, ...]

    def eval(self, mus: Sequence[Sequence[float]]) -> float:
        return min(i.eval(mus) for i in self.items)

    def eval_array(self, mus: Sequence[Sequence[FloatArray]]) -> FloatArray:
        out = self.items[0].eval_array(mus)
        for i in self.items[1:]:
            out = np.minimum(out, i.eval_array(mus))
        return out

    def variables(self) -> frozenset[int]:
        return frozenset().union(*(i.variables() for i in self.items))


@dataclass(frozen=True, slots=True)
class Or(Expr):
    items: tuple[Expr, ...]

    def eval(self, mus: Sequence[Sequence[float]]) -> float:
        return max(i.eval(mus) for i in self.items)

    def eval_array(self, mus: Sequence[Sequence[FloatArray]]) -> FloatArray:
        out = self.items[0].eval_array(mus)
        for i in self.items[1:]:
            out = np.maximum(out, i.eval_array(mus))
        return out

    def variables(self) -> frozenset[int]:
        return frozenset().union(*(i.variables() for i in self.items))


def _tokenize(text: str) -> list[tuple[str, str, int]]:
    """Tokens as (kind, value, position); kind in '(' ')' 'name' 'kw'."""
    out: list[tuple[str, str, int]] = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:  # only trailing whitespace left
            break
        start = m.start(m.lastindex or 0)
        if m.group(1):
            out.append(("(", "(", start))
        elif m.group(2):
            out.append((")", ")", start))
        elif m.group(3):
            word = m.group(3)
            kind = "kw" if word.lower() in KEYWORDS else "name"
            out.append((kind, word.lower() if kind == "kw" else word, start))
        else:
            raise RuleSyntaxError(f"unexpected character {m.group(4)!r}", text, start)
        pos = m.end()
    return out


class _Parser:
    def __init__(self, text: str, variables: Sequence[_Named], role: str) -> None:
        self.text = text
        self.toks = _tokenize(text)
        self.i = 0
        self.vars = variables
        self.role = role

    def _peek(self) -> tuple[str, str, int] | None:
        return self.toks[self.i] if self.i < len(self.toks) else None

    def _take(self, kind: str, value: str | None = None, what: str = "") -> tuple[str, str, int]:
        tok = self._peek()
        if tok is None or tok[0] != kind or (value is not None and tok[1] != value):
            found = f"{tok[1]!r}" if tok else "end of rule"
            pos = tok[2] if tok else len(self.text)
            raise RuleSyntaxError(
                f"expected {what or value or kind}, found {found}", self.text, pos
            )
        self.i += 1
        return tok

    def _kw(self, value: str) -> bool:
        tok = self._peek()
        if tok is not None and tok[0] == "kw" and tok[1] == value:
            self.i += 1
            return True
        return False

    def clause(self) -> tuple[int, int, bool]:
        """NAME is [not] NAME -> (variable index, term index, negated)."""
        _, vname, vpos = self._take("name", what=f"{self.role} variable name")
        names = [v.name for v in self.vars]
        if vname not in names:
            raise RuleSyntaxError(
                f"unknown {self.role} variable {vname!r} (known: {', '.join(names)})",
                self.text,
                vpos,
            )
        var = names.index(vname)
        self._take("kw", "is", what="'is'")
        negated = self._kw("not")
        _, tname, tpos = self._take("name", what=f"a set of {vname!r}")
        terms = self.vars[var].term_names
        if tname not in terms:
            raise RuleSyntaxError(
                f"unknown set {tname!r} of {self.role} {vname!r} (known: {', '.join(terms)})",
                self.text,
                tpos,
            )
        return var, terms.index(tname), negated

    def disj(self) -> Expr:
        items = [self.conj()]
        while self._kw("or"):
            items.append(self.conj())
        return items[0] if len(items) == 1 else Or(tuple(items))

    def conj(self) -> Expr:
        items = [self.unary()]
        while self._kw("and"):
            items.append(self.unary())
        return items[0] if len(items) == 1 else And(tuple(items))

    def unary(self) -> Expr:
        if self._kw("not"):
            return Not(self.unary())
        tok = self._peek()
        if tok is not None and tok[0] == "(":
            self.i += 1
            e = self.disj()
            self._take(")", what="')'")
            return e
        var, term, negated = self.clause()
        node: Expr = Is(var, term)
        return Not(node) if negated else node

    def end(self) -> None:
        tok = self._peek()
        if tok is not None:
            raise RuleSyntaxError(f"unexpected {tok[1]!r}", self.text, tok[2])


def parse_antecedent(text: str, inputs: Sequence[_Named]) -> Expr:
    """Parse an antecedent over ``inputs`` (objects with ``name`` and ``term_names``)."""
    p = _Parser(text, inputs, "input")
    if not p.toks:
        raise RuleSyntaxError("empty antecedent", text)
    e = p.disj()
    p.end()
    return e


def parse_consequent(text: str, outputs: Sequence[_Named]) -> list[tuple[int, int]]:
    """Parse ``"out is TERM [and out2 is TERM2 ...]"`` -> [(output index, term index), ...]."""
    p = _Parser(text, outputs, "output")
    if not p.toks:
        raise RuleSyntaxError("empty consequent", text)
    out: list[tuple[int, int]] = []
    while True:
        var, term, negated = p.clause()
        if negated:
            raise RuleSyntaxError("'not' is not allowed in a consequent", text)
        if any(v == var for v, _ in out):
            raise RuleSyntaxError(f"output {outputs[var].name!r} appears twice", text)
        out.append((var, term))
        if not p._kw("and"):
            break
    p.end()
    return out
