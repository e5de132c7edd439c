"""Peer for ``pneumarm bench fuzzy``: the paper's joint controller in pyfuzzylite 8.

Runs in its own venv (pyfuzzylite 8.0.6 declares numpy<2, our env has numpy 2), created by
``benchmarks.common.run_peer``. Builds the reference design of peers.md section 1 (input e in
[-40, 40] deg, 7 triangles with NL/PL shoulders; outputs u_flex, u_ext in [-1, 1], 7 triangles
of half-width 1/3 cut at the ends; Table 3: u_flex = label(e), u_ext = mirror(label(e));
min/max, Centroid(resolution=201), the library's default-style midpoint rule), times N
individually timed scalar calls (inputs uniform in [-45, 45] deg, perf_counter_ns) and
evaluates a sweep. Prints one JSON object on the last line.

Usage: python fuzzy_peer.py N SEED SWEEP_LO SWEEP_HI SWEEP_N
"""

from __future__ import annotations

import json
import sys
import time

import fuzzylite as fl
import numpy as np

LABELS = ["NL", "NM", "NS", "ZR", "PS", "PM", "PL"]


def build() -> fl.Engine:
    ins = [fl.Ramp("NL", -20.0, -30.0)]
    ins += [
        fl.Triangle(LABELS[i], -40.0 + 10 * i, -30.0 + 10 * i, -20.0 + 10 * i) for i in range(1, 6)
    ]
    ins += [fl.Ramp("PL", 20.0, 30.0)]
    c = [-1.0, -2.0 / 3.0, -1.0 / 3.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0]

    def out_terms() -> list[fl.Term]:
        return [fl.Triangle(LABELS[i], c[max(i - 1, 0)], c[i], c[min(i + 1, 6)]) for i in range(7)]

    def output(name: str) -> fl.OutputVariable:
        return fl.OutputVariable(
            name=name,
            minimum=-1.0,
            maximum=1.0,
            lock_range=False,
            lock_previous=False,
            default_value=fl.nan,
            aggregation=fl.Maximum(),
            defuzzifier=fl.Centroid(resolution=201),
            terms=out_terms(),
        )

    rules = [
        fl.Rule.create(f"if e is {lab} then u_flex is {lab} and u_ext is {LABELS[6 - i]}")
        for i, lab in enumerate(LABELS)
    ]
    return fl.Engine(
        name="paper",
        input_variables=[
            fl.InputVariable(name="e", minimum=-40.0, maximum=40.0, lock_range=True, terms=ins)
        ],
        output_variables=[output("u_flex"), output("u_ext")],
        rule_blocks=[
            fl.RuleBlock(
                name="table3",
                conjunction=fl.Minimum(),
                disjunction=fl.Maximum(),
                implication=fl.Minimum(),
                activation=fl.General(),
                rules=rules,
            )
        ],
    )


def _scalar(v: object) -> float:
    return float(np.asarray(v, dtype=np.float64).reshape(-1)[0])


def main() -> None:
    n, seed = int(sys.argv[1]), int(sys.argv[2])
    lo, hi, m = float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
    engine = build()
    e_in = engine.input_variable("e")
    flex = engine.output_variable("u_flex")
    ext = engine.output_variable("u_ext")

    def call(x: float) -> tuple[float, float]:
        e_in.value = x
        engine.process()
        return _scalar(flex.value), _scalar(ext.value)

    xs = np.random.default_rng(seed).uniform(-45.0, 45.0, n).tolist()
    for x in xs[:50]:  # warm-up
        call(x)
    pc = time.perf_counter_ns
    ns = []
    for x in xs:
        t0 = pc()
        call(x)
        ns.append(pc() - t0)
    a = np.asarray(ns, dtype=np.float64) / 1e3
    sweep = [call(float(x)) for x in np.linspace(lo, hi, m)]
    print(
        json.dumps(
            {
                "library": "pyfuzzylite",
                "version": fl.__version__,
                "numpy": np.__version__,
                "n_calls": n,
                "median_us": float(np.median(a)),
                "p90_us": float(np.percentile(a, 90)),
                "p99_us": float(np.percentile(a, 99)),
                "sweep_flex": [s[0] for s in sweep],
                "sweep_ext": [s[1] for s in sweep],
            }
        )
    )


if __name__ == "__main__":
    main()
