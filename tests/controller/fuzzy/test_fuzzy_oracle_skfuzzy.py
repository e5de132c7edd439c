"""scikit-fuzzy as an independent ORACLE for the engine and its compiled tables.

The same systems are built with scikit-fuzzy's own membership generators and defuzzifier on a
fine output grid (its centroid integrates the sampled aggregate piecewise-linearly, i.e. the
trapezoid rule, so it converges to the continuous centroid as the grid is refined; the grids
below contain the set corners +-1/3, +-2/3, so only the cut corners fall between samples).
Our exact engine and compiled tables must agree within 2e-4 over dense sweeps.

Why a plain-sum discrete centroid (simpful's ``sum(u*mu)/sum(mu)`` on linspace(-1, 1, 201))
would NOT match (peers.md section 2): the plain sum gives the two end samples full weight
instead of half. Whenever the aggregate is non-zero at u = +-1 (|e| > 20 deg, where NL/PL fire
and their cut sets peak at the universe ends) that is an O(h) bias: the plain sum saturates at
0.892178 instead of the continuous 8/9 = 0.888889, a 3.3e-3 gap (up to 3.9e-3 near |e| = 29).
``test_plain_sum_centroid_is_biased`` shows it.
"""

from __future__ import annotations

import numpy as np
import pytest
import skfuzzy as fuzz
from skfuzzy import control as ctrl

from controller.fuzzy import (
    Bell,
    FuzzySystem,
    Gaussian,
    Variable,
    compile_system,
    load_rule_file,
)
from controller.fuzzy.compiled import TOL_2D
from controller.model import units

pytestmark = pytest.mark.filterwarnings(
    "ignore:Passing more than 2 positional arguments:DeprecationWarning"  # skfuzzy on numpy 2
)

LABELS = ["NL", "NM", "NS", "ZR", "PS", "PM", "PL"]
CENTRES = [-1.0, -2.0 / 3.0, -1.0 / 3.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0]
XU = np.linspace(-1.0, 1.0, 3001)  # step 1/1500: +-1/3 and +-2/3 are grid points
ORACLE_TOL = 2e-4


def _in_sets(step: float):
    """skfuzzy MF parameters of the reference input partition (corners at k*step)."""
    out = [("trap", [-4 * step, -4 * step, -3 * step, -2 * step])]
    out += [("tri", [(i - 4) * step, (i - 3) * step, (i - 2) * step]) for i in range(1, 6)]
    out.append(("trap", [2 * step, 3 * step, 4 * step, 4 * step]))
    return out


def _degree(kind: str, params: list[float], x: float) -> float:
    lo, hi = params[0], params[-1]
    x = min(max(x, lo), hi)  # inputs clipped to the universe, as our engine does
    f = fuzz.trimf if kind == "tri" else fuzz.trapmf
    return float(f(np.array([x]), params)[0])


OUT_MFS = [
    fuzz.trimf(XU, [CENTRES[max(i - 1, 0)], CENTRES[i], CENTRES[min(i + 1, 6)]]) for i in range(7)
]


def _defuzz(levels: list[float]) -> float:
    agg = np.zeros_like(XU)
    for a, mf in zip(levels, OUT_MFS, strict=True):
        agg = np.fmax(agg, np.fmin(a, mf))
    return float(fuzz.defuzz(XU, agg, "centroid"))


def skf_paper(e_deg: float) -> tuple[float, float]:
    mu = [_degree(k, p, e_deg) for k, p in _in_sets(10.0)]
    return _defuzz(mu), _defuzz(mu[::-1])  # Table 3: extension takes the mirrored label


def skf_pd(e_deg: float, de_deg_s: float) -> float:
    me = [_degree(k, p, e_deg) for k, p in _in_sets(10.0)]
    md = [_degree(k, p, de_deg_s) for k, p in _in_sets(20.0)]
    levels = [0.0] * 7
    for i in range(7):
        for j in range(7):
            k = min(6, max(0, i + j - 3))  # the diagonal PD table, written independently
            levels[k] = max(levels[k], min(me[i], md[j]))
    return _defuzz(levels)


@pytest.fixture(scope="module")
def paper():
    rf = load_rule_file("paper")
    return rf.joints["shoulder"], rf.compile()["shoulder"]


def test_paper_matches_skfuzzy_dense_sweep(paper):
    system, compiled = paper
    e_deg = np.linspace(-45.0, 45.0, 721)  # step 0.125 deg, beyond the universe both sides
    oracle = np.array([skf_paper(float(x)) for x in e_deg]).T
    exact = system.evaluate_array(units.deg(e_deg))
    table = compiled.evaluate_array(units.deg(e_deg))
    dev_exact = float(np.max(np.abs(exact - oracle)))
    dev_table = float(np.max(np.abs(table - oracle)))
    assert dev_exact < ORACLE_TOL, dev_exact
    assert dev_table < ORACLE_TOL, dev_table
    # the oracle's own residual is the cut corners between grid samples (h^2): tiny here
    assert dev_exact < 1e-5


def test_paper_matches_skfuzzy_control_system(paper):
    """The library's ControlSystem API (rule objects, its own upsampling at cut crossings)."""
    system, _ = paper
    e = ctrl.Antecedent(np.linspace(-40.0, 40.0, 801), "e")
    outs = [ctrl.Consequent(np.linspace(-1.0, 1.0, 2001), n) for n in ("u_flex", "u_ext")]
    for lab, (kind, p) in zip(LABELS, _in_sets(10.0), strict=True):
        e[lab] = (fuzz.trimf if kind == "tri" else fuzz.trapmf)(e.universe, p)
    for o in outs:
        for i, lab in enumerate(LABELS):
            o[lab] = fuzz.trimf(
                o.universe, [CENTRES[max(i - 1, 0)], CENTRES[i], CENTRES[min(i + 1, 6)]]
            )
    rules = [
        ctrl.Rule(e[lab], (outs[0][lab], outs[1][LABELS[6 - i]])) for i, lab in enumerate(LABELS)
    ]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))
    for x in np.linspace(-44.0, 44.0, 23):
        sim.input["e"] = float(x)
        sim.compute()
        ours = system.evaluate(units.deg(float(x)))
        assert ours[0] == pytest.approx(sim.output["u_flex"], abs=ORACLE_TOL)
        assert ours[1] == pytest.approx(sim.output["u_ext"], abs=ORACLE_TOL)


def test_plain_sum_centroid_is_biased(paper):
    """simpful-style sum(u*mu)/sum(mu) on 201 points vs trapezoid weights on the same points."""
    system, _ = paper
    u = np.linspace(-1.0, 1.0, 201)
    sets = [np.maximum(0.0, 1.0 - 3.0 * np.abs(u - c)) for c in CENTRES]
    w = np.ones_like(u)
    w[0] = w[-1] = 0.5  # the trapezoid rule: half weight at the ends

    def discrete(e_deg: float, weights: np.ndarray) -> float:
        mu = [_degree(k, p, e_deg) for k, p in _in_sets(10.0)]
        agg = np.max([np.minimum(a, s) for a, s in zip(mu, sets, strict=True)], axis=0)
        return float(np.sum(weights * u * agg) / np.sum(weights * agg))

    e_deg = np.linspace(-45.0, 45.0, 181)
    ours = system.evaluate_array(units.deg(e_deg))[0]
    plain = np.array([discrete(float(x), np.ones_like(u)) for x in e_deg])
    trapz = np.array([discrete(float(x), w) for x in e_deg])
    assert discrete(40.0, np.ones_like(u)) == pytest.approx(0.892178, abs=1e-6)  # peers.md
    assert ours[-1] == pytest.approx(8.0 / 9.0, abs=1e-12)
    assert float(np.max(np.abs(plain - ours))) > 3e-3  # would fail a 2e-4 oracle check
    assert float(np.max(np.abs(trapz - ours))) < ORACLE_TOL  # same samples, right weights
    inner = np.abs(e_deg) < 20.0  # NL/PL silent: the aggregate is 0 at the ends, no bias
    assert float(np.max(np.abs(plain[inner] - trapz[inner]))) < 1e-12


def test_fuzzy_pd_matches_skfuzzy():
    rf = load_rule_file("fuzzy-pd")
    system, compiled = rf.joints["shoulder"], rf.compile()["shoulder"]
    g_e, g_de = np.meshgrid(np.linspace(-44.0, 44.0, 15), np.linspace(-88.0, 88.0, 15))
    rng = np.random.default_rng(2)
    e_deg = np.concatenate([g_e.ravel(), rng.uniform(-45.0, 45.0, 150)])
    de_deg = np.concatenate([g_de.ravel(), rng.uniform(-90.0, 90.0, 150)])
    oracle = np.array([skf_pd(float(a), float(b)) for a, b in zip(e_deg, de_deg, strict=True)])
    exact = system.evaluate_array(units.deg(e_deg), units.deg(de_deg))[0]
    table = compiled.evaluate_array(units.deg(e_deg), units.deg(de_deg))[0]
    assert float(np.max(np.abs(exact - oracle))) < ORACLE_TOL
    # the 2-D table carries its own documented bound (TOL_2D) on top of the oracle's residual
    assert float(np.max(np.abs(table - oracle))) < TOL_2D + ORACLE_TOL


def test_smooth_sets_match_skfuzzy():
    """Gaussian and bell sets (adaptive quadrature path) vs skfuzzy gaussmf/gbellmf."""
    x = Variable(
        "x",
        (-3.0, 3.0),
        [("n", Gaussian(-1.0, 0.8)), ("z", Bell(0.6, 2.0, 0.0)), ("p", Gaussian(1.0, 0.8))],
    )
    u = Variable(
        "u",
        (-2.0, 2.0),
        [("n", Gaussian(-1.0, 0.5)), ("z", Bell(0.4, 1.5, 0.0)), ("p", Gaussian(1.2, 0.4))],
    )
    s = FuzzySystem([x], [u], [("x is n", "u is n"), ("x is z", "u is z"), ("x is p", "u is p")])
    xu = np.linspace(-2.0, 2.0, 8001)
    out = [fuzz.gaussmf(xu, -1.0, 0.5), fuzz.gbellmf(xu, 0.4, 1.5, 0.0), fuzz.gaussmf(xu, 1.2, 0.4)]
    compiled = compile_system(s, tol=1e-4)
    for xv in np.linspace(-3.5, 3.5, 36):
        xc = float(np.clip(xv, -3.0, 3.0))
        mu = [
            float(fuzz.gaussmf(np.array([xc]), -1.0, 0.8)[0]),
            float(fuzz.gbellmf(np.array([xc]), 0.6, 2.0, 0.0)[0]),
            float(fuzz.gaussmf(np.array([xc]), 1.0, 0.8)[0]),
        ]
        agg = np.max([np.fmin(a, m) for a, m in zip(mu, out, strict=True)], axis=0)
        want = float(fuzz.defuzz(xu, agg, "centroid"))
        assert s.evaluate(float(xv))[0] == pytest.approx(want, abs=2e-6)
        assert compiled.evaluate(float(xv))[0] == pytest.approx(want, abs=1e-4)
