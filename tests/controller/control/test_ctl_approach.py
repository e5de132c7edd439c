"""The rate form's step approach (``approach``): full duty towards a resting reference far
away, hand-over to the feedback law ahead of the target, the damping hold after it, same
result on both tick paths."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from controller.control import ControlInput, make_controller
from controller.control.rate_form import RateFormController, TableLaw
from controller.model import default_robot, units
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()
PROFILE = PatientProfile(80.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))
Q0 = np.array([units.deg(-30.0), units.deg(30.0)])
Z = np.zeros(2)
ON = (units.deg(5.0), 0.0)


def law() -> TableLaw:
    return TableLaw.from_rule_file("fuzzy-pd", (4.0, 6.0), (0.2, 0.2))


def rate(**kw: object) -> RateFormController:
    opts: dict[str, object] = {"damping": (4e4, 2e4), "damping_band": 0.05, "t_q": 0.075}
    opts.update(kw)
    return RateFormController(ROBOT, law(), PROFILE, **opts)  # type: ignore[arg-type]


def inp(
    t: float,
    q_ref: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray = Z,
    qd_ref: np.ndarray = Z,
) -> ControlInput:
    return ControlInput(t, 0.005, q_ref, qd_ref, Z, q.copy(), qd.copy(), None)


def test_full_duty_towards_a_resting_reference_then_hand_over() -> None:
    c = rate(approach=ON)
    c.reset(Q0)
    down = Q0 - np.array([units.deg(30.0), 0.0])
    u = c.update(inp(0.0, down, Q0))
    # the shoulder goes down at full duty: flexion couple vents, extension couple fills
    assert u[0] == -1.0 and u[1] == 1.0
    assert c._approaching == [True, False]
    # far from the target and moving fast towards it: still full duty
    q = Q0 - np.array([units.deg(20.0), 0.0])
    qd = np.array([units.deg(-20.0), 0.0])
    u = c.update(inp(0.005, down, q, qd))
    assert u[0] == -1.0 and u[1] == 1.0
    # 3 deg short at 20 deg/s: inside exit (1 deg) + brake (0.15 s) x 20 deg/s = 4 deg
    c.queue = np.array([5e3, -5e3, 1e3, -1e3])
    q = down + np.array([units.deg(3.0), 0.0])
    u = c.update(inp(0.01, down, q, qd))
    assert c._approaching == [False, False]
    assert c.queue[0] == 0.0 and c.queue[1] == 0.0  # the shoulder's queue is dropped
    assert abs(c.queue[2] - 1e3) < 1e3  # the elbow's is not (it is being delivered)
    assert -1.0 < u[0] < 1.0 or -1.0 < u[1] < 1.0


def test_the_up_step_and_the_elbow_mirror() -> None:
    c = rate(approach=(units.deg(5.0), units.deg(5.0)))
    c.reset(Q0)
    target = Q0 + np.array([units.deg(10.0), units.deg(-10.0)])
    u = c.update(inp(0.0, target, Q0))
    assert list(u) == [1.0, -1.0, -1.0, 1.0]


def test_off_below_the_threshold_when_the_reference_moves_and_by_default() -> None:
    small = Q0 - np.array([units.deg(4.0), 0.0])
    for c, ref, qd_ref in (
        (rate(approach=ON), small, Z),  # 4 deg < 5 deg
        (rate(approach=ON), Q0 - units.deg(30.0), np.array([0.01, 0.0])),  # moving
        (rate(), Q0 - units.deg(30.0), Z),  # approach off
    ):
        c.reset(Q0)
        ref_c = rate(approach=(0.0, 0.0), damping=c.damping)
        ref_c.reset(Q0)
        a = c.update(inp(0.0, ref, Q0, qd_ref=qd_ref))
        b = ref_c.update(inp(0.0, ref, Q0, qd_ref=qd_ref))
        assert c._approaching == [False, False]
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_kernel_and_reference_paths_agree() -> None:
    fast = rate(approach=(units.deg(5.0), units.deg(5.0)))
    slow = rate(approach=(units.deg(5.0), units.deg(5.0)), kernel=False)
    ref = copy.deepcopy(fast)
    for c in (fast, slow, ref):
        c.reset(Q0)
    rng = np.random.default_rng(7)
    target = Q0 + np.array([units.deg(-30.0), units.deg(25.0)])
    q = Q0.copy()
    seen: set[tuple[bool, bool]] = set()
    for k in range(400):
        # the arm crawls towards the target, so the approach enters and hands over
        q = q + (target - q) * 0.02 + rng.normal(0.0, 1e-4, 2)
        qd = (target - q) * 4.0 + rng.normal(0.0, 1e-3, 2)
        r = target if k < 300 else target + 0.002 * (k - 300)
        qr = np.zeros(2) if k < 300 else np.full(2, 0.4)
        x = inp(k * 0.005, r, q, qd, qr)
        a, b, c = fast.update(x), slow.update(x), ref.update_reference(x)
        np.testing.assert_allclose(a, c, atol=1e-9)
        np.testing.assert_allclose(b, c, atol=1e-9)
        np.testing.assert_allclose(fast.queue, ref.queue, atol=1e-6)
        np.testing.assert_allclose(fast.observer.p, ref.observer.p, atol=1e-6)
        assert fast._approaching == slow._approaching == ref._approaching
        seen.add((fast._approaching[0], fast._approaching[1]))
    # both joints approached, handed over, and ran on the law
    assert (True, True) in seen and (False, False) in seen


def test_fuzzy_pd_default_has_the_approach_on_both_joints() -> None:
    c = make_controller("fuzzy-pd", ROBOT, PROFILE)
    r = c.rate  # type: ignore[attr-defined]
    assert isinstance(r, RateFormController)
    assert r.approach == pytest.approx((units.deg(20.0), units.deg(20.0)))
    off = make_controller("fuzzy-pd", ROBOT, PROFILE, rate_approach=(0.0, 0.0))
    assert off.rate.approach == (0.0, 0.0)  # type: ignore[attr-defined]


def test_bad_options_raise() -> None:
    with pytest.raises(ValueError, match="approach"):
        rate(approach=(-1.0, 0.0))
    with pytest.raises(ValueError, match="approach_exit"):
        rate(approach=ON, approach_exit=1.0)
    with pytest.raises(ValueError, match="approach_brake"):
        rate(approach=ON, approach_brake=-0.1)


@pytest.mark.parametrize("name", ["rate_approach_decel", "rate_hold_bleed"])
def test_the_removed_experiment_options_are_refused(name: str) -> None:
    # measured and not adopted, then removed: a stale option fails loudly, not silently
    with pytest.raises(ValueError, match=name):
        make_controller("fuzzy-pd", ROBOT, PROFILE, **{name: 0.0})


@pytest.mark.parametrize("path", ["kernel", "reference"])
def test_damping_hold_after_the_hand_over(path: str) -> None:
    """``approach_hold``: from the hand-over until the joint's velocity error is inside the
    damping band, the deceleration queues no damping increment (without it, it queues the
    release of the damping offset of the hand-over speed: a push towards the target)."""
    ON2 = (units.deg(5.0), units.deg(5.0))
    target = Q0 + np.array([0.0, units.deg(30.0)])  # an elbow step up

    def run(hold: bool) -> list[float]:
        c = rate(approach=ON2, approach_hold=(False, hold), kernel=path == "kernel")
        c.reset(Q0)
        q = Q0.copy()
        c.update(inp(0.0, target, q))
        # the arm arrives fast, hand-over 3 deg short at 30 deg/s (inside 1 + 0.15 x 30 deg)
        q = target - np.array([0.0, units.deg(3.0)])
        c.update(inp(0.005, target, q, np.array([0.0, units.deg(30.0)])))
        assert c._approaching == [False, False]
        assert c._damping_hold == [False, hold]
        queues = []
        for k, speed in enumerate((20.0, 10.0, 4.0, 1.0, 0.5)):  # decelerating
            q = q + np.array([0.0, units.deg(speed) * 0.005])
            before = c.queue[2]
            c.update(inp(0.01 + 0.005 * k, target, q, np.array([0.0, units.deg(speed)])))
            queues.append(float(c.queue[2] - before))
        assert c._damping_hold == [False, False]  # released inside the band (2.9 deg/s)
        return queues

    held, free = run(True), run(False)
    # without the hold, the elbow flexion couple's queue grows by the released damping
    # (2e4 Pa s/rad x the fall of the dead-banded velocity error), minus what was delivered
    assert max(free) > 1e3
    assert max(held) < 0.1 * max(free)


def test_the_hold_is_off_by_default_and_checked() -> None:
    c = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate")
    assert c.rate.approach_hold == (False, False)  # type: ignore[attr-defined]
    c = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate", rate_approach_hold=[False, True])
    assert c.rate.approach_hold == (False, True)  # type: ignore[attr-defined]
    for bad in ((1, 0), "true", 1, (True, False, True)):
        with pytest.raises(ValueError, match="two booleans"):
            make_controller("fuzzy-pd", ROBOT, PROFILE, rate_approach_hold=bad)
    with pytest.raises(ValueError, match="approach_hold must be two booleans"):
        rate(approach_hold=(True,))


def _handed_over() -> tuple[RateFormController, np.ndarray, np.ndarray]:
    """An elbow step up with the hold on, just past the hand-over (the hold active)."""
    c = rate(approach=(units.deg(5.0), units.deg(5.0)), approach_hold=(False, True))
    c.reset(Q0)
    target = Q0 + np.array([0.0, units.deg(30.0)])
    c.update(inp(0.0, target, Q0))
    q = target - np.array([0.0, units.deg(3.0)])
    c.update(inp(0.005, target, q, np.array([0.0, units.deg(30.0)])))
    assert c._damping_hold == [False, True]
    return c, target, q


def test_a_refused_tick_leaves_the_hold_as_it_was() -> None:
    c, target, q = _handed_over()
    before = c._st.copy()
    bad = inp(0.01, target, np.array([q[0], np.nan]), np.array([0.0, units.deg(20.0)]))
    with pytest.raises(ValueError):  # the fuzzy table refuses the NaN error
        c.update(bad)
    np.testing.assert_array_equal(c._st, before)
    assert c._damping_hold == [False, True]


def test_the_hold_ends_when_the_reference_moves() -> None:
    c, target, q = _handed_over()
    c.update(inp(0.01, target, q, np.array([0.0, units.deg(20.0)]), np.array([0.0, 0.05])))
    assert c._damping_hold == [False, False]
