"""The rate form's fast tick (RateFormController.update: the numba kernel of
controller.control.rate_kernel) equals the array reference (update_reference, also what
``kernel=False`` runs) within 1e-9 on random inputs, state included: with and without measured
pressures, feed-forward, inertia, lead, co-contraction, damping, compression, the lag boost,
the Coulomb friction feed-forward and per-valve conductances, for the fuzzy-pd table law, a
plain per-joint law and a whole-tick RateLaw."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable

import numpy as np
import pytest

from controller.control import ControlInput, make_controller
from controller.control.rate_form import RateFormController, RateLaw, TableLaw
from controller.control.registry import DEFAULTS
from controller.fuzzy.errors import FuzzyInputError
from controller.model import default_robot
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()
PROFILE = PatientProfile(80.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))
FloatArray = np.ndarray


def pair(**options: object) -> tuple[RateFormController, RateFormController]:
    a = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate", **options)
    b = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate", **options)
    ra, rb = a.rate, b.rate  # type: ignore[attr-defined]
    assert isinstance(ra, RateFormController) and isinstance(rb, RateFormController)
    return ra, rb


class Spy:
    """Counts the ticks of one controller that went through the array reference instead of
    the kernel."""

    def __init__(self, c: RateFormController) -> None:
        self.calls = 0
        inner = c.update_reference

        def spy(inp: ControlInput) -> FloatArray:
            self.calls += 1
            return inner(inp)

        c.update_reference = spy  # type: ignore[method-assign]


def retype(inp: ControlInput, dtype: type) -> ControlInput:
    p = inp.pressure
    return ControlInput(
        inp.t,
        inp.dt,
        inp.q_ref.astype(dtype),
        inp.qd_ref.astype(dtype),
        inp.qdd_ref.astype(dtype),
        inp.q.astype(dtype),
        inp.qd.astype(dtype),
        None if p is None else p.astype(dtype),
        inp.stiffness,
    )


def drive(
    ref: RateFormController,
    fast: RateFormController,
    rng: np.random.Generator,
    *,
    pressures: bool,
    trials: int = 6,
    ticks: int = 150,
    between: Callable[[int], None] | None = None,
    dtype: type = np.float64,
) -> None:
    """Random ticks on both controllers, commands and state compared after each."""
    for trial in range(trials):
        q = np.array([rng.uniform(-1.3, 0.3), rng.uniform(0.1, 1.9)])
        ref.reset(q)
        fast.reset(q)
        stiffness = float(rng.uniform(0.0, 1.0)) if trial % 2 else 0.0
        dt = float(rng.choice([0.002, 0.005]))
        for k in range(ticks):
            p = None
            if pressures and k % 3:
                p = rng.uniform(0.0, 0.25e6, 4)
                if k % 7 == 0:
                    p[k % 4] = np.nan  # not all finite: the estimate is used
            inp = ControlInput(
                k * dt,
                dt,
                q + rng.normal(0.0, 0.05, 2),
                rng.normal(0.0, 0.3, 2),
                rng.normal(0.0, 1.0, 2),
                q + rng.normal(0.0, 0.01, 2),
                rng.normal(0.0, 0.2, 2),
                p,
                stiffness,
            )
            if dtype is not np.float64:  # the same values in arrays the kernel does not take
                inp = retype(retype(inp, dtype), np.float64)
                ua = ref.update_reference(inp)
                inp = retype(inp, dtype)
            else:
                ua = ref.update_reference(inp)
            if between is not None:
                between(k)
            ub = fast.update(inp)
            np.testing.assert_allclose(ub, ua, rtol=0.0, atol=1e-9)
            np.testing.assert_allclose(fast.queue, ref.queue, rtol=1e-12, atol=1e-6)
            np.testing.assert_allclose(fast.observer.p, ref.observer.p, rtol=1e-12, atol=1e-6)
            assert fast.observer.volumes is not None and ref.observer.volumes is not None
            np.testing.assert_allclose(
                fast.observer.volumes, ref.observer.volumes, rtol=1e-12, atol=0.0
            )
            np.testing.assert_allclose(fast.last_u_fb, ref.last_u_fb, rtol=0.0, atol=1e-9)
            np.testing.assert_allclose(fast.last_p_ff, ref.last_p_ff, rtol=1e-12, atol=1e-6)
            q = np.clip(q + rng.normal(0.0, 0.003, 2), [-1.5, 0.0], [0.5, 2.0])


VARIANTS = [
    (0, False, {}),
    (1, False, {"feedforward": False}),
    (2, True, {}),
    (3, False, {"inertia_ff": False, "rate_lead": 0.0}),
    (4, False, {"rate_damping": 0.0}),
    (5, True, {"rate_damping": (3e4, 0.0), "rate_damping_band": 0.0, "min_duty": 0.1}),
    (6, False, {"rate_gain": (0.7, 2.0), "t_q": 0.02, "p_floor": 0.03e6}),
    # Coulomb friction feed-forward: the random reference speeds (sd 0.3 rad/s) cross the tanh
    # scale both ways (0.5 rad/s: mostly inside it; 0.01: mostly saturated)
    (7, False, {"rate_friction": (1.0, 0.5), "rate_friction_v": 0.5}),
    (8, True, {"rate_friction": (2.0, 0.2)}),
    (9, False, {"rate_friction": (0.0, 0.5), "inertia_ff": False, "rate_lead": 0.0}),
    # compression feed-forward: off, on the elbow only without lead, with the absolute pressure
    (10, False, {"rate_compress": (0.0, 0.0)}),
    (11, False, {"rate_compress": (0.0, 1.5), "rate_lead": 0.0}),
    (12, True, {"rate_compress": (1.0, 2.5), "rate_compress_p0": 101325.0}),
    # lag boost: off, the shoulder only without a band, the elbow only with a wide band
    (13, False, {"rate_lag_boost": (0.0, 0.0)}),
    (14, False, {"rate_lag_boost": (300.0, 0.0), "rate_lag_boost_band": 0.0}),
    (15, True, {"rate_lag_boost": (0.0, 50.0), "rate_lag_boost_band": 0.05}),
    # measured per-valve conductances (each valve its own, supply != exhaust)
    (16, False, {"valve_conductance": [6e-9, 2.5e-9, 5e-9, 3.5e-9, 2e-9, 7e-9, 4e-9, 8e-9]}),
    (17, True, {"valve_conductance": [3e-9, 9e-9, 1e-9, 5e-9, 7e-9, 2e-9, 6e-9, 4.5e-9]}),
]


@pytest.mark.parametrize(("seed", "pressures", "options"), VARIANTS)
def test_fast_tick_equals_the_array_reference(
    seed: int, pressures: bool, options: dict[str, object]
) -> None:
    ref, fast = pair(**options)
    spy = Spy(fast)
    drive(ref, fast, np.random.default_rng(seed), pressures=pressures)
    assert spy.calls == 0  # the kernel ran every tick


def law_tanh(j: int, e: float, ed: float) -> float:
    return math.tanh((3.0, 5.0)[j] * e + 0.2 * ed)


class Whole(RateLaw):
    """A whole-tick law with state (a leaky integral of the error)."""

    def __init__(self) -> None:
        self.i = np.zeros(2)

    def reset(self) -> None:
        self.i = np.zeros(2)

    def __call__(self, inp: ControlInput) -> FloatArray:
        e = inp.q_ref - inp.q
        self.i = 0.99 * self.i + inp.dt * e
        return np.asarray(np.tanh(4.0 * e + 20.0 * self.i + 0.1 * (inp.qd_ref - inp.qd)))


@pytest.mark.parametrize("path", ["kernel", "reference"])
@pytest.mark.parametrize("law", ["joint", "whole"])
@pytest.mark.parametrize("pressures", [False, True])
def test_other_laws_and_options(path: str, law: str, pressures: bool) -> None:
    """path "kernel": the kernel against the array reference, tick by tick. path "reference":
    ``kernel=False`` must send every tick through the array reference (the spy's count); its
    numeric comparison is then the reference against itself and adds nothing."""

    def make() -> RateFormController:
        return RateFormController(
            ROBOT,
            Whole() if law == "whole" else law_tanh,
            PROFILE,
            gain=(1.2, 0.8),
            lead=0.1,
            min_duty=0.05,
            damping=(2e4, 1e4),
            damping_band=0.02,
            muscle_gamma=1.4,
            muscle_k_el=2.0,
            kernel=path == "kernel",
        )

    ref, fast = make(), make()
    spy = Spy(fast)
    drive(ref, fast, np.random.default_rng(11), pressures=pressures, trials=4, ticks=100)
    assert spy.calls == (0 if path == "kernel" else 4 * 100)


def table_pair(**kw: object) -> tuple[RateFormController, RateFormController]:
    """fuzzy-pd's rate form with its law as a TableLaw (looked up inside the kernel)."""
    d = DEFAULTS["fuzzy-pd"]

    def make() -> RateFormController:
        law = TableLaw.from_rule_file(d["rule_file"], d["rate_k_e"], d["rate_k_d"])
        opts: dict[str, object] = {
            "gain": d["rate_gain"],
            "lead": d["rate_lead"],
            "t_q": d["t_q"],
            "min_duty": d["min_duty"],
            "damping": d["rate_damping"],
            "damping_band": d["rate_damping_band"],
            "compress": d["rate_compress"],
            "compress_p0": d["rate_compress_p0"],
            "lag_boost": d["rate_lag_boost"],
            "lag_boost_band": d["rate_lag_boost_band"],
            **kw,
        }
        return RateFormController(ROBOT, law, PROFILE, **opts)  # type: ignore[arg-type]

    return make(), make()


@pytest.mark.parametrize("path", ["kernel", "reference"])
@pytest.mark.parametrize("pressures", [False, True])
def test_table_law_in_the_kernel_equals_the_reference(path: str, pressures: bool) -> None:
    """As :func:`test_other_laws_and_options`: the kernel path compares two implementations,
    the reference path checks the dispatch only."""
    ref, fast = table_pair(kernel=path == "kernel")
    assert fast._f_tab.size > 1000  # the tables are packed for the kernel
    spy = Spy(fast)
    drive(ref, fast, np.random.default_rng(12), pressures=pressures, trials=4, ticks=120)
    assert spy.calls == (0 if path == "kernel" else 4 * 120)


def test_table_law_gives_the_registry_law_s_commands() -> None:
    """TableLaw is fuzzy-pd's rate law (registry closure over the same tables and gains)."""
    _, table = table_pair()
    closure, _ = pair()
    rng = np.random.default_rng(13)
    drive(closure, table, rng, pressures=False, trials=2, ticks=100)


@pytest.mark.parametrize(("q_ref", "qd", "which"), [(np.nan, 0.0, 0), (0.1, np.nan, 1)])
def test_table_law_nan_input_raises_and_changes_nothing(
    q_ref: float, qd: float, which: int
) -> None:
    _, fast = table_pair()
    q = np.array([-0.8, 0.9])
    fast.reset(q)
    good = ControlInput(0.0, 0.002, q + 0.01, np.zeros(2), np.zeros(2), q, np.zeros(2))
    fast.update(good)
    before = fast._st.copy()
    bad = ControlInput(
        0.002, 0.002, np.array([-0.8, q_ref]), np.zeros(2), np.zeros(2), q, np.array([0.0, qd])
    )
    with pytest.raises(FuzzyInputError) as kernel_err:
        fast.update(bad)
    np.testing.assert_array_equal(fast._st, before)
    fast._tick = None
    with pytest.raises(FuzzyInputError) as reference_err:
        fast.update(bad)
    assert str(kernel_err.value) == str(reference_err.value)
    assert isinstance(fast.law, TableLaw)
    name = fast.law.tables[1].input_names[which]  # the elbow's error / error-rate input
    assert str(kernel_err.value) == f"input {name!r} is NaN"


def test_arrays_of_another_type_are_converted_for_the_kernel() -> None:
    ref, fast = pair()
    spy = Spy(fast)
    drive(ref, fast, np.random.default_rng(7), pressures=True, trials=2, ticks=60, dtype=np.float32)
    # float32 inputs: the kernel refused them (TypeError before it ran), then ran on the same
    # values as float64 and gave the reference's commands
    assert spy.calls == 0


def test_switching_paths_mid_run_keeps_one_state() -> None:
    """The kernel and the array reference share the state (queue, observer, previous values):
    alternating them tick by tick still equals a reference-only run."""
    ref, fast = pair()
    kernel = fast._tick

    def between(k: int) -> None:
        fast._tick = kernel if (k // 3) % 2 else None

    drive(ref, fast, np.random.default_rng(8), pressures=True, trials=3, between=between)


def test_a_deep_copy_goes_on_like_the_original() -> None:
    a, _ = pair()
    q = np.array([-0.7, 0.9])
    a.reset(q)
    rng = np.random.default_rng(9)

    def inp(k: int) -> ControlInput:
        return ControlInput(
            k * 0.002, 0.002, q + 0.02, np.full(2, 0.2), np.zeros(2), q + rng.normal(0, 0.01, 2),
            rng.normal(0.0, 0.2, 2),
        )  # fmt: skip

    for k in range(50):
        a.update(inp(k))
    b = copy.deepcopy(a)
    assert b._st is not a._st
    for k in range(50, 120):
        x = inp(k)
        np.testing.assert_array_equal(b.update(x), a.update(x))
        np.testing.assert_array_equal(b.observer.p, a.observer.p)
    assert not np.shares_memory(b.observer.p, a.observer.p)


def test_changing_a_tunable_repacks_the_kernel() -> None:
    ref, fast = pair()
    for c in (ref, fast):
        c.gain = (0.3, 2.5)
        c.damping = (1e4, 5e4)
        c.lead = 0.05
    from controller.control import rate_kernel as rk

    assert fast._f_pr[rk.R_GAIN : rk.R_GAIN + 2].tolist() == [0.3, 2.5]
    drive(ref, fast, np.random.default_rng(10), pressures=False, trials=2, ticks=80)


def test_a_nan_reference_raises_on_both_paths() -> None:
    ref, fast = pair(feedforward=False)
    q = np.array([-0.8, 0.9])
    for c in (ref, fast):
        c.reset(q)
    bad = ControlInput(0.0, 0.002, np.array([np.nan, 0.9]), np.zeros(2), np.zeros(2), q, q * 0)
    with pytest.raises(ValueError):  # the fuzzy table refuses NaN on both paths alike
        ref.update_reference(bad)
    with pytest.raises(ValueError):
        fast.update(bad)
    fast._tick = None
    with pytest.raises(ValueError):
        fast.update(bad)


def test_friction_feedforward_changes_the_pressures_by_the_expected_torque() -> None:
    """With the friction guess on, the feed-forward pressures differ from the same controller
    without it exactly as the muscle model's pressures for tau_ff + tau_c tanh(qd_ff / v_eps)
    (so the tests above compare a term that is really there), on both paths; and the
    increments of a reversal of the reference go to the queue."""
    base, fric = pair()[0], pair(rate_friction=(1.0, 0.5), rate_friction_v=0.02)[0]
    py = pair(rate_friction=(1.0, 0.5), rate_friction_v=0.02)[0]
    py._tick = None
    q = np.array([-0.9, 0.6])
    for c in (base, fric, py):
        c.reset(q)
    qd = np.array([0.05, -0.1])
    inp = ControlInput(0.0, 0.005, q, qd, np.zeros(2), q, np.zeros(2))
    base.update_reference(inp)
    fric.update(inp)
    py.update(inp)
    lead = fric.lead
    q_ff = q + lead * qd
    tau = fric.ff.torque(q_ff, qd, np.zeros(2)) + np.array([1.0, 0.5]) * np.tanh(qd / 0.02)
    want, _ = fric.muscles.pressures(q_ff, tau, 0.0, fric.p_floor)
    np.testing.assert_allclose(fric.last_p_ff, want, rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(py.last_p_ff, want, rtol=1e-12, atol=1e-6)
    # the shoulder moves up (flexion): more flexion pressure than without friction, elbow down
    d = fric.last_p_ff - base.last_p_ff
    assert d[0] > 1e3 and d[1] <= 0.0 and d[2] < -1e3 and d[3] >= 0.0
    # a reversal of the reference queues the step (about twice the friction's share)
    before = fric.queue.copy()
    rev = ControlInput(0.005, 0.005, q, -qd, np.zeros(2), q, np.zeros(2))
    fric.update(rev)
    assert fric.queue[0] - before[0] < -1.5 * d[0] * 0.9


def test_friction_options_are_checked() -> None:
    with pytest.raises(ValueError, match="friction"):
        pair(rate_friction=(-1.0, 0.0))
    with pytest.raises(ValueError, match="friction_v"):
        pair(rate_friction_v=0.0)
