"""fuzzy: paper joint controller (Table 3) per call, our compiled table vs skfuzzy, pyfuzzylite.

Same system everywhere: the reference design of peers.md section 1 (input e in [-40, 40] deg, 7
triangles with NL/PL shoulders; outputs u_flex and u_ext in [-1, 1]; Table 3, 14 rules), both
outputs computed per call. Inputs uniform in [-45, 45] deg, each call timed on its own with
perf_counter_ns; the metric is the median.

- ours: ``load_rule_file("paper").compile()["shoulder"].evaluate(e_rad)`` (the call the
  controllers make; SI input), and the uncompiled exact engine ``FuzzySystem.evaluate``.
- "skfuzzy ControlSystemSimulation" and "skfuzzy functional" (interp_membership + fmin/fmax +
  defuzz centroid) run in THIS process: scikit-fuzzy is one of our dev dependencies (it is the
  test oracle) and works with our numpy 2. Universes as in peers.md: input 801 points, output
  201 points; the CS simulation keeps its default cache=True (random inputs never hit it).
- "pyfuzzylite" 8.0.6 declares numpy<2, so it runs in its own venv (.venv-peers/fuzzy) through
  ``benchmarks.common.run_peer`` with ``benchmarks/peers/fuzzy_peer.py`` (Centroid resolution
  201). Skipped in --quick mode (no venv creation).

Accuracy: every implementation is compared with the continuous centroid computed here by brute
force (200 001-point output grid, trapezoid integrals; independent of controller.fuzzy) over the
sweep e = -45..45 deg step 0.1, and ours additionally with its own exact engine on a 90 001-point
sweep.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.common import ROOT, run_peer, stats_us, time_calls
from controller.fuzzy import load_rule_file
from controller.model import units

NAME = "fuzzy"
LABELS = ["NL", "NM", "NS", "ZR", "PS", "PM", "PL"]
CENTRES = [-1.0, -2.0 / 3.0, -1.0 / 3.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0]
PEER_REQUIREMENTS = ["pyfuzzylite==8.0.6", "numpy<2"]


# ------------------------------------------------------------------ reference
def _in_degrees(e: float) -> list[float]:
    """Degrees of the 7 input sets at e (deg), clipped to [-40, 40], closed form."""
    e = min(max(e, -40.0), 40.0)
    out = [min(1.0, max(0.0, (-20.0 - e) / 10.0))]
    out += [max(0.0, 1.0 - abs(e - (-40.0 + 10.0 * (i + 1))) / 10.0) for i in range(1, 6)]
    out.append(min(1.0, max(0.0, (e - 20.0) / 10.0)))
    return out


def _out_sets(u: np.ndarray) -> list[np.ndarray]:
    return [np.maximum(0.0, 1.0 - np.abs(u - c) * 3.0) for c in CENTRES]


def continuous_reference(e_deg: np.ndarray, grid: int = 200_001) -> np.ndarray:
    """u_flex by brute force: aggregate on a ``grid``-point output grid, trapezoid integrals."""
    u = np.linspace(-1.0, 1.0, grid)
    sets = _out_sets(u)
    w = np.full(grid, u[1] - u[0])
    w[0] = w[-1] = 0.5 * (u[1] - u[0])
    out = np.empty(len(e_deg))
    for k, e in enumerate(e_deg):
        agg = np.zeros(grid)
        for a, s in zip(_in_degrees(float(e)), sets, strict=True):
            if a > 0.0:
                np.maximum(agg, np.minimum(a, s), out=agg)
        out[k] = float(np.sum(w * u * agg) / np.sum(w * agg))
    return out


# ---------------------------------------------------------------------- peers
def _skfuzzy_cs() -> Callable[[float], tuple[float, float]]:
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    e = ctrl.Antecedent(np.linspace(-40.0, 40.0, 801), "e")
    outs = [ctrl.Consequent(np.linspace(-1.0, 1.0, 201), n) for n in ("u_flex", "u_ext")]
    e["NL"] = fuzz.trapmf(e.universe, [-40.0, -40.0, -30.0, -20.0])
    for i in range(1, 6):
        c = -40.0 + 10.0 * (i + 1)
        e[LABELS[i]] = fuzz.trimf(e.universe, [c - 10.0, c, c + 10.0])
    e["PL"] = fuzz.trapmf(e.universe, [20.0, 30.0, 40.0, 40.0])
    for o in outs:
        for i, lab in enumerate(LABELS):
            abc = [CENTRES[max(i - 1, 0)], CENTRES[i], CENTRES[min(i + 1, 6)]]
            o[lab] = fuzz.trimf(o.universe, abc)
    rules = [
        ctrl.Rule(e[lab], (outs[0][lab], outs[1][LABELS[6 - i]])) for i, lab in enumerate(LABELS)
    ]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))

    def call(x: float) -> tuple[float, float]:
        sim.input["e"] = x
        sim.compute()
        return float(sim.output["u_flex"]), float(sim.output["u_ext"])

    return call


def _skfuzzy_functional() -> Callable[[float], tuple[float, float]]:
    import skfuzzy as fuzz

    xe = np.linspace(-40.0, 40.0, 801)
    xu = np.linspace(-1.0, 1.0, 201)
    in_mfs = [fuzz.trapmf(xe, [-40.0, -40.0, -30.0, -20.0])]
    for i in range(1, 6):
        c = -40.0 + 10.0 * (i + 1)
        in_mfs.append(fuzz.trimf(xe, [c - 10.0, c, c + 10.0]))
    in_mfs.append(fuzz.trapmf(xe, [20.0, 30.0, 40.0, 40.0]))
    out_mfs = [
        fuzz.trimf(xu, [CENTRES[max(i - 1, 0)], CENTRES[i], CENTRES[min(i + 1, 6)]])
        for i in range(7)
    ]

    def call(x: float) -> tuple[float, float]:
        xc = min(max(x, -40.0), 40.0)
        lv = [fuzz.interp_membership(xe, mf, xc) for mf in in_mfs]
        agg_f = np.zeros_like(xu)
        agg_e = np.zeros_like(xu)
        for i in range(7):
            agg_f = np.fmax(agg_f, np.fmin(lv[i], out_mfs[i]))
            agg_e = np.fmax(agg_e, np.fmin(lv[i], out_mfs[6 - i]))
        return float(fuzz.defuzz(xu, agg_f, "centroid")), float(fuzz.defuzz(xu, agg_e, "centroid"))

    return call


def _peer_entry(
    ns: np.ndarray, flex: np.ndarray, ext: np.ndarray, ref: np.ndarray, exact: np.ndarray
) -> dict[str, Any]:
    s = stats_us(ns)
    return {
        "eval_us": s["median_us"],
        "p90_us": s["p90_us"],
        "p99_us": s["p99_us"],
        "n_calls": len(ns),
        "max_abs_dev": float(np.max(np.abs(flex - ref))),
        "max_abs_dev_vs_ours_exact": float(np.max(np.abs(flex - exact))),
        "antagonist_max_abs": float(np.max(np.abs(flex + ext))),
    }


# ------------------------------------------------------------------------ run
def run(quick: bool = False) -> dict[str, Any]:
    n_ours = 3000 if quick else 30000
    n_exact = 300 if quick else 3000
    n_cs = 5 if quick else 200
    n_func = 50 if quick else 2000
    n_fl = 3000
    step = 2.0 if quick else 0.1
    sweep = np.round(np.arange(-45.0, 45.0 + step / 2, step), 6)
    ref = continuous_reference(sweep, 20_001 if quick else 200_001)

    t0 = time.perf_counter()
    rule_file = load_rule_file("paper")
    system = rule_file.joints["shoulder"]
    compiled = rule_file.compile()["shoulder"]
    compile_s = time.perf_counter() - t0

    rng = np.random.default_rng(0)
    e_deg = rng.uniform(-45.0, 45.0, n_ours).tolist()
    e_rad = [units.deg(x) for x in e_deg]
    sweep_rad = units.deg(sweep)

    for x in e_rad[:200]:  # warm-up
        compiled.evaluate(x)
    ours_ns = time_calls(compiled.evaluate, e_rad)
    flex_only = compiled.scalar("u_flex")
    flex_ns = time_calls(flex_only, e_rad)
    exact_ns = time_calls(system.evaluate, e_rad[:n_exact])
    big = units.deg(rng.uniform(-45.0, 45.0, 100_000))
    compiled.evaluate_array(big)  # warm-up
    t1 = time.perf_counter()
    compiled.evaluate_array(big)
    array_ns = (time.perf_counter() - t1) / big.size * 1e9

    ours_sweep = np.array([compiled.evaluate(float(x)) for x in sweep_rad]).T
    exact_sweep = np.array([system.evaluate(float(x)) for x in sweep_rad]).T
    dense = units.deg(np.linspace(-45.0, 45.0, 9001 if quick else 90001))
    dense_dev = float(np.max(np.abs(compiled.evaluate_array(dense) - system.evaluate_array(dense))))

    peers: dict[str, dict[str, Any]] = {}
    cs = _skfuzzy_cs()
    cs_in = e_deg[:n_cs]
    cs(cs_in[0])
    cs_ns = time_calls(cs, cs_in)
    cs_sweep = np.array([cs(float(x)) for x in sweep]).T
    peers["skfuzzy ControlSystemSimulation"] = _peer_entry(
        cs_ns, cs_sweep[0], cs_sweep[1], ref, exact_sweep[0]
    )
    fn = _skfuzzy_functional()
    fn(e_deg[0])
    fn_ns = time_calls(fn, e_deg[:n_func])
    fn_sweep = np.array([fn(float(x)) for x in sweep]).T
    peers["skfuzzy functional"] = _peer_entry(fn_ns, fn_sweep[0], fn_sweep[1], ref, exact_sweep[0])

    notes = [
        "paper controller (peers.md section 1 design, 14 rules, outputs u_flex and u_ext per call);"
        " inputs uniform in [-45, 45] deg, every call timed individually (perf_counter_ns), "
        "median reported",
        f"ours: compiled 1-D table of {compiled.n_points} points (linear interpolation, pure "
        f"Python on lists), compile {compile_s:.3f} s; exact engine = continuous centroid "
        "integrated exactly over the piecewise-linear aggregate",
        "max_abs_dev: max |u_flex - continuous centroid| over e = -45..45 deg step "
        f"{step:g} (continuous centroid by brute force on a "
        f"{'20 001' if quick else '200 001'}-point grid)",
        "skfuzzy peers run in this process (numpy 2, scikit-fuzzy is our test oracle); "
        "ControlSystemSimulation with default cache=True; universes 801 (input) / 201 (output)",
    ]
    if quick:
        notes.append("quick mode: few calls, pyfuzzylite skipped (no peer venv created)")
    else:
        fl = run_peer(
            "fuzzy",
            PEER_REQUIREMENTS,
            ROOT / "benchmarks" / "peers" / "fuzzy_peer.py",
            [str(n_fl), "0", str(sweep[0]), str(sweep[-1]), str(sweep.size)],
        )
        fl_flex, fl_ext = np.asarray(fl["sweep_flex"]), np.asarray(fl["sweep_ext"])
        entry = {
            "eval_us": fl["median_us"],
            "p90_us": fl["p90_us"],
            "p99_us": fl["p99_us"],
            "n_calls": fl["n_calls"],
            "max_abs_dev": float(np.max(np.abs(fl_flex - ref))),
            "max_abs_dev_vs_ours_exact": float(np.max(np.abs(fl_flex - exact_sweep[0]))),
            "antagonist_max_abs": float(np.max(np.abs(fl_flex + fl_ext))),
        }
        peers["pyfuzzylite"] = entry
        notes.append(
            f"pyfuzzylite {fl['version']} in .venv-peers/fuzzy (numpy {fl['numpy']}), "
            "Centroid(resolution=201), timed inside the peer process"
        )

    ours = stats_us(ours_ns)
    fastest_name, fastest = min(peers.items(), key=lambda kv: kv[1]["eval_us"])
    metrics = {
        "eval_us": ours["median_us"],
        "eval_p90_us": ours["p90_us"],
        "eval_p99_us": ours["p99_us"],
        "eval_n_calls": n_ours,
        "eval_flex_only_us": stats_us(flex_ns)["median_us"],
        "exact_eval_us": stats_us(exact_ns)["median_us"],
        "array_ns_per_input": array_ns,
        "max_abs_dev": float(np.max(np.abs(ours_sweep[0] - ref))),
        "exact_max_abs_dev": float(np.max(np.abs(exact_sweep[0] - ref))),
        "compiled_vs_exact_max_abs_dev": dense_dev,
        "max_abs_dev_vs_skfuzzy_cs": float(np.max(np.abs(ours_sweep[0] - cs_sweep[0]))),
        "max_abs_dev_vs_skfuzzy_functional": float(np.max(np.abs(ours_sweep[0] - fn_sweep[0]))),
        "antagonist_max_abs": float(np.max(np.abs(ours_sweep[0] + ours_sweep[1]))),
        "saturation": float(ours_sweep[0][-1]),
        "table_points": compiled.n_points,
        "fastest_peer": fastest_name,
        "speedup_vs_fastest_peer": fastest["eval_us"] / ours["median_us"],
    }
    return {"name": NAME, "metrics": metrics, "peers": peers, "notes": notes}
