"""Rule language: precedence, parentheses, NOT, consequents, errors that point at the problem."""

from __future__ import annotations

import pytest

from controller.fuzzy import RuleSyntaxError, Triangle, Variable
from controller.fuzzy.rules import And, Is, Not, Or, parse_antecedent, parse_consequent

SETS = [
    ("N", Triangle(-1.0, -1.0, 0.0)),
    ("Z", Triangle(-1.0, 0.0, 1.0)),
    ("P", Triangle(0.0, 1.0, 1.0)),
]
E = Variable("e", (-1.0, 1.0), SETS)
DE = Variable("de", (-1.0, 1.0), SETS)
U = Variable("u", (-1.0, 1.0), SETS)
V = Variable("v", (-1.0, 1.0), SETS)
MUS = [[0.2, 0.7, 0.0], [0.9, 0.4, 0.1]]  # degrees [input][set]


def test_and_binds_tighter_than_or():
    ex = parse_antecedent("e is N or e is Z and de is Z", [E, DE])
    assert ex == Or((Is(0, 0), And((Is(0, 1), Is(1, 1)))))
    assert ex.eval(MUS) == pytest.approx(max(0.2, min(0.7, 0.4)))


def test_parentheses_and_not():
    ex = parse_antecedent("(e is N or e is Z) AND NOT de is N", [E, DE])
    assert ex.eval(MUS) == pytest.approx(min(max(0.2, 0.7), 1.0 - 0.9))
    ex2 = parse_antecedent("e is not Z", [E, DE])
    assert ex2 == Not(Is(0, 1))
    assert ex2.eval(MUS) == pytest.approx(0.3)


def test_many_inputs_and_keywords_case_insensitive():
    ex = parse_antecedent("e IS P And de Is P", [E, DE])
    assert ex.variables() == frozenset({0, 1})
    assert ex.eval(MUS) == 0.0


def test_consequent_list():
    assert parse_consequent("u is P and v is N", [U, V]) == [(0, 2), (1, 0)]


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("e is X", r"unknown set 'X' of input 'e' \(known: N, Z, P\) at character 5"),
        ("q is N", r"unknown input variable 'q' \(known: e, de\) at character 0"),
        ("e N", r"expected 'is', found 'N'"),
        ("e is N and", r"expected input variable name, found end of rule"),
        ("(e is N", r"expected '\)'"),
        ("e is N de is Z", r"unexpected 'de'"),
        ("e is N ; ", r"unexpected character ';'"),
        ("", r"empty antecedent"),
    ],
)
def test_antecedent_errors(text, match):
    with pytest.raises(RuleSyntaxError, match=match):
        parse_antecedent(text, [E, DE])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("u is not P", r"'not' is not allowed"),
        ("u is P and u is N", r"output 'u' appears twice"),
        ("u is P or v is N", r"unexpected 'or'"),
        ("w is P", r"unknown output variable 'w'"),
    ],
)
def test_consequent_errors(text, match):
    with pytest.raises(RuleSyntaxError, match=match):
        parse_consequent(text, [U, V])
