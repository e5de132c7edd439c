"""The tracking-error lower bound (``python -m controller.validation.tracking_bound``): sound on
a path the twin really drove (no contradiction at delta = 0 there), positive on a reference
the twin cannot follow exactly, monotone in delta, and below what a controller achieved."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest

from controller.control import make_controller
from controller.hardware.sim import TwinTruth
from controller.model import default_robot, units
from controller.plant import layout as lay
from controller.plant.pack import pack
from controller.plant.params import TwinParams
from controller.plant.patient import patient_preset
from controller.validation.experiments import experiments
from controller.validation.loop import run_reference
from controller.validation.references import Reference, joint_track_reference
from controller.validation.run import profile_for
from controller.validation.tracking_bound import (
    TubeProblem,
    force_high,
    force_low,
    main,
    tracking_bound,
    tracking_bound_report,
)
from controller.validation.twin import twin_factory

D = units.deg
MODEL = default_robot()
RATE = 200.0  # the control loop's, as validate
BOUND_RATE = 100.0  # the bound's sampling of the reference (as its command's default)


def _ref(rate: float = BOUND_RATE) -> Reference:
    # the validate shoulder trajectory from the rest pose, one cycle (40 deg, 10 s)
    return joint_track_reference(np.array([D(-90.0), D(10.0)]), 0, D(40.0), 10.0, 1, rate, 1.0)


@pytest.fixture(scope="module")
def pk():  # type: ignore[no-untyped-def]
    return pack(TwinParams.sample(1), patient_preset("passive-80kg"))


@dataclass(frozen=True)
class Driven:
    """A run of the twin at the bound's sampling: the TRUE path as a reference of its own,
    the twin's true actuator torques (N, 2), couple pressures (N, 4, gauge Pa), couple forces
    (N, 4) and joint rates (N, 2), and the controller's max error on the joint (rad)."""

    path: Reference
    tau: npt.NDArray[np.float64]
    pressure: npt.NDArray[np.float64]
    force: npt.NDArray[np.float64]
    qd: npt.NDArray[np.float64]
    err: float


def _drive(ref: Reference, joint: int) -> Driven:
    plant = twin_factory(MODEL, 1, "passive", 80.0)(ref.q[0])
    ctl = make_controller("fuzzy-pd", MODEL, profile_for(MODEL, 80.0))
    truth: list[TwinTruth] = []
    try:
        rec = run_reference(
            plant.hardware, ctl, ref, RATE, plant.true_angles,
            on_tick=lambda k, t: truth.append(plant.sim.truth()),
        )  # fmt: skip
    finally:
        plant.close()
    tr = truth[::2]  # at the bound's sampling
    t = np.array([x.t for x in tr]) - tr[0].t
    q = np.array([x.q for x in tr])
    dt = float(t[1] - t[0])
    qd = np.gradient(q, dt, axis=0)
    path = Reference("driven", t, q, qd, np.gradient(qd, dt, axis=0))
    return Driven(
        path,
        np.array([x.tau_actuator for x in tr]),
        np.array([x.pressure for x in tr]),
        np.array([x.couple_force for x in tr]),
        np.array([x.qd for x in tr]),
        float(np.max(np.abs(rec.q_true[:, joint] - rec.q_ref[:, joint]))),
    )


@pytest.fixture(scope="module")
def driven() -> Driven:
    """fuzzy-pd on the validate shoulder trajectory (seed 1, passive 80 kg): 10 deg behind on
    the descent, both shoulder valves at full duty there."""
    return _drive(_ref(RATE), 0)


@pytest.fixture(scope="module")
def circle() -> Driven:
    """fuzzy-pd on the quick quarter circle: both joints move (Coriolis and inertial coupling)."""
    (ex,) = [e for e in experiments(MODEL, RATE, quick=True) if e.key == "circle_300mm"]
    return _drive(ex.reference, 0)


def _bump(w: float, dt: float) -> npt.NDArray[np.float64]:
    s = np.arange(round(w / dt) + 1) * dt / w
    return np.asarray(np.sin(np.pi * s) ** 2)


def test_a_path_the_twin_drove_is_never_ruled_out(pk, driven) -> None:  # type: ignore[no-untyped-def]
    # The twin itself followed this path with its valves saturated on the descent (fuzzy-pd
    # is 10 deg behind there): an exact tube around it must not be contradicted by either
    # couple's argument (the parts are checked one by one below, where a wrong term shows).
    assert driven.err > D(5.0)  # the case where the actuators are at their limits
    prob = TubeProblem(pk, driven.path, 0)
    assert prob.contradiction(0.0, flexion=True) is None
    assert prob.contradiction(0.0, flexion=False) is None


def test_the_exact_reference_is_ruled_out_and_the_bound_is_below_what_was_achieved(
    pk,
    driven,  # type: ignore[no-untyped-def]
) -> None:
    err = driven.err
    b = tracking_bound(pk, _ref(), 0, name="track", tol=D(0.05))
    assert b.couple == "flexion"  # the descent: the flexion couple cannot vent fast enough
    assert 0.0 < b.delta_deg < units.to_deg(err)
    assert b.anchors_s is not None and b.test_s is not None
    assert b.anchors_s[0] < b.test_s[0]  # the flexion anchor comes first
    # the contradiction is on the way down (t 6..11 s: top at 6 s, back at rest at 11 s)
    assert 6.0 <= b.test_s[0] <= 11.0


@pytest.mark.parametrize("case", ["driven", "circle"])
@pytest.mark.parametrize("joint", [0, 1])
def test_the_motion_side_brackets_the_twins_own_torque(pk, case, joint, request) -> None:  # type: ignore[no-untyped-def]
    # The weak form's interval for int tau phi, computed from the path alone (mass matrix,
    # Coriolis, gravity, passive tissue, joint friction anywhere in [-tau_c, tau_c]), must
    # contain the twin's true actuator torque integrated against the same bumps. Its width
    # on an exact tube is only 2 tau_c int phi: a wrong or missing term falls outside.
    d: Driven = request.getfixturevalue(case)
    prob = TubeProblem(pk, d.path, joint)
    dt = float(d.path.t[1] - d.path.t[0])
    for w in (0.3, 1.2):
        lo, hi = prob.torque_bounds(0.0, w)
        ph = _bump(w, dt)
        got = np.correlate(d.tau[:, joint], ph, mode="valid") * dt
        size = np.correlate(np.abs(d.tau[:, joint]), ph, mode="valid") * dt
        tol = 0.01 * size + 0.01  # quadrature of a path sampled at 100 Hz
        assert np.all(got >= lo - tol), float(np.max(lo - got))
        assert np.all(got <= hi + tol), float(np.max(got - hi))
        assert float(np.median(hi - lo)) < 2.5 * float(pk.p[lay.P_TC + joint]) * w / 2.0 + 0.05


def test_the_couple_force_bounds_hold_on_the_twin(pk, driven) -> None:  # type: ignore[no-untyped-def]
    # force_low(p) <= F + n c_v x' always; <= force_high(p) where the couple is taut. The
    # twin's force is that of its last substep's start, the pressure and angle its end's:
    # 0.5 % + 0.1 N covers that (the violations seen were up to 0.2 %)
    prob = TubeProblem(pk, driven.path, 0)
    r = float(pk.p[lay.P_R])
    for c in (0, 1):
        ea, pel, sp, _ = prob.muscle(c, driven.path.q[:, :1])
        sg = float(pk.p[lay.P_XSIGN + c])
        visc = prob.nm * float(pk.p[lay.P_CV + c]) * sg * r * driven.qd[:, 0]
        f = driven.force[:, c] + visc
        pg = driven.pressure[:, c]
        mu = float(pk.p[lay.P_MUH + c])
        low = force_low(ea, pel, sp, mu, pg[:, None])[:, 0]
        high = force_high(ea, pel, sp, mu, pg[:, None])[:, 0]
        tol = 0.005 * np.abs(f) + 0.1
        assert np.all(f >= low - tol), float(np.max(low - f))
        taut = driven.force[:, c] > 0.0
        assert np.all(f[taut] <= high[taut] + tol[taut]), float(np.max(f - high))
        # not wider than the twin's own hysteresis: both ends are met in the run
        where = ((f - low) / (high - low))[taut & (pg > 20e3)]
        assert float(np.min(where)) < 0.1 and float(np.max(where)) > 0.9, (
            c,
            where.min(),
            where.max(),
        )


def test_the_pressure_bounds_hold_for_the_valves_the_controller_used(pk, driven) -> None:  # type: ignore[no-untyped-def]
    # whatever the controller did, from any instant on a couple's pressure stays between its
    # fastest venting and its fastest filling; on the descent the flexion couple's exhaust
    # was wide open, so its pressure follows the venting bound closely there
    prob = TubeProblem(pk, driven.path, 0)
    dt = float(driven.path.t[1] - driven.path.t[0])
    close = []
    for c in (0, 1):
        for t0 in (2.0, 5.0, 6.5, 8.0):
            k0 = round(t0 / dt)
            lo, hi = prob.pressure_bounds(0.0, c, k0, float(driven.pressure[k0, c]))
            p = driven.pressure[k0:, c]
            assert np.all(p >= lo - 1.0), (c, t0, float(np.max(lo - p)))
            assert np.all(p <= hi + 1.0), (c, t0, float(np.max(p - hi)))
            if c == 0 and t0 == 6.5:
                k1 = round(1.5 / dt)  # 1.5 s on, venting all the way
                close.append(float(p[k1] - lo[k1]) / float(p[0] - lo[k1]))
    assert close[0] < 0.5


def test_a_contradiction_at_delta_holds_for_every_smaller_delta(pk) -> None:  # type: ignore[no-untyped-def]
    prob = TubeProblem(pk, _ref(), 0)
    b = tracking_bound(pk, _ref(), 0, tol=D(0.05))
    d = D(b.delta_deg)
    for f in (0.0, 0.5, 0.9):
        assert prob.contradiction(f * d, flexion=True) is not None
    assert prob.contradiction(d + D(0.2), flexion=True) is None


def test_the_bound_moves_with_the_plant(pk) -> None:  # type: ignore[no-untyped-def]
    # a twice larger exhaust valve vents faster: the bound must not grow
    p2 = pack(TwinParams.sample(1), patient_preset("passive-80kg"))
    p2.p[lay.P_VC + 1] *= 2.0  # shoulder flexion couple's exhaust conductance
    slow = tracking_bound(pk, _ref(), 0, tol=D(0.05)).delta_deg
    fast = tracking_bound(p2, _ref(), 0, tol=D(0.05)).delta_deg
    assert fast < slow


def test_quick_report_and_cli(capsys: pytest.CaptureFixture[str]) -> None:
    rep = tracking_bound_report(seed=1, quick=True)
    (row,) = rep["bounds"]
    assert row["joint"] == "shoulder" and row["delta_deg"] > 0.0
    assert main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "track_shoulder_10s_rest" in out and "flexion" in out
