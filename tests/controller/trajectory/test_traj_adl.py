"""ADL presets: laid out inside the range of motion they were given."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.model.params import RobotModel, default_robot
from controller.model.patient import PatientEnvelope
from controller.trajectory import (
    ADL_PRESETS,
    Adl,
    TimingSpec,
    TrajectoryError,
    check_feasibility,
    plan,
)
from controller.trajectory.adl import ADL_MIN_ELBOW, adl_box

D = math.radians
MODEL = default_robot()

envelopes = st.tuples(
    st.floats(D(-110), D(60)),
    st.floats(D(20), D(200)),
    st.floats(D(0), D(120)),
    st.floats(D(30), D(160)),
).map(
    lambda a: PatientEnvelope(a[0], min(a[0] + a[1], D(90)), a[2], min(a[2] + a[3], D(160)), 0.08)
)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(ADL_PRESETS), envelopes, st.floats(0.1, 1.0))
def test_presets_stay_within_the_rom_they_were_given(
    preset: str, env: PatientEnvelope, frac: float
) -> None:
    spec = Adl(preset=preset, rom_fraction=frac)  # type: ignore[arg-type]
    try:
        pl = plan(spec, TimingSpec(repetitions=2, rest=0.5), MODEL, env)
    except TrajectoryError as exc:
        assert "does not move" in str(exc)
        return
    x = pl.sample(50.0)
    lo, hi = adl_box(env, MODEL, frac)
    assert np.all(x.q >= lo - 1e-12) and np.all(x.q <= hi + 1e-12)
    assert np.all(x.q >= env.q_min - 1e-12) and np.all(x.q <= env.q_max + 1e-12)
    assert np.all(x.q[:, 1] >= ADL_MIN_ELBOW - 1e-12)
    # The box is the central fraction of the ROM.
    width = env.q_max - env.q_min
    assert np.all(hi - lo <= frac * width + 1e-12)
    rep = check_feasibility(pl, MODEL, env)
    assert not rep.of_kind("rom_limit") and not rep.of_kind("machine_limit")
    assert np.max(np.linalg.norm(x.pd, axis=1)) <= 0.08 * (1 + 1e-3)  # the patient's cap


@pytest.mark.parametrize(
    ("preset", "joint", "sign"),
    [
        ("hand_to_mouth", 1, +1),  # the elbow bends
        ("forward_reach", 1, -1),  # the elbow extends
        ("reach_up", 0, +1),  # the shoulder rises
        ("shoulder_flexion_sweep", 0, +1),
        ("elbow_flexion_sweep", 1, +1),
    ],
)
def test_presets_move_the_right_way(model: RobotModel, preset: str, joint: int, sign: int) -> None:
    env = PatientEnvelope.machine(model)
    pl = plan(Adl(preset=preset, rom_fraction=0.9), TimingSpec(return_to_start=False), model, env)  # type: ignore[arg-type]
    assert sign * (pl.at(pl.duration).q[joint] - pl.at(0.0).q[joint]) > D(20)
    assert check_feasibility(pl, model, env).feasible
    # Minimum-jerk by default (bell-shaped, human-like): the speed peaks half-way.
    sp = np.linalg.norm(pl.sample(200.0).qd, axis=1)
    assert abs(np.argmax(sp) / (len(sp) - 1) - 0.5) < 0.02


def test_sweeps_use_the_requested_fraction(model: RobotModel) -> None:
    env = PatientEnvelope(D(-90), D(30), D(20), D(140), max_ee_speed=0.1)
    pl = plan(
        Adl(preset="shoulder_flexion_sweep", rom_fraction=0.5),
        TimingSpec(return_to_start=False),
        model,
        env,
    )
    x = pl.sample(20.0)
    assert pl.at(0.0).q[0] == pytest.approx(D(-60)) and pl.at(pl.duration).q[0] == pytest.approx(
        D(0)
    )
    assert np.allclose(x.q[:, 1], D(20 + 30))  # elbow 15 deg clamped into the box's 50..110 deg


def test_narrow_rom_that_cannot_move_is_an_error(model: RobotModel) -> None:
    env = PatientEnvelope(D(-50), D(-49.999), D(60), D(60.001), max_ee_speed=0.1)
    with pytest.raises(TrajectoryError) as err:
        plan(Adl(preset="reach_up"), None, model, env)
    assert err.value.field == "preset" and "reach_up" in str(err.value)
    disjoint = PatientEnvelope(D(100), D(120), D(10), D(20), max_ee_speed=0.1)
    with pytest.raises(TrajectoryError, match="does not overlap"):
        plan(Adl(preset="reach_up"), None, model, disjoint)
