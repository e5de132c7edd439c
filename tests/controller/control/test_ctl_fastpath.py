"""The rate form's scalar tick (RateFormController.update) equals its array reference
(update_reference) within 1e-9 on random inputs, state included, with and without measured
pressures, feed-forward and co-contraction."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control import ControlInput, make_controller
from controller.control.rate_form import RateFormController
from controller.model import default_robot
from controller.model.patient import PatientEnvelope, PatientProfile

ROBOT = default_robot()
PROFILE = PatientProfile(80.0, ROBOT.l1, ROBOT.l2, PatientEnvelope.machine(ROBOT))


def pair(**options: object) -> tuple[RateFormController, RateFormController]:
    a = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate", **options)
    b = make_controller("fuzzy-pd", ROBOT, PROFILE, inner="rate", **options)
    ra, rb = a.rate, b.rate  # type: ignore[attr-defined]
    assert isinstance(ra, RateFormController) and isinstance(rb, RateFormController)
    return ra, rb


@pytest.mark.parametrize(
    ("seed", "pressures", "options"),
    [
        (0, False, {}),
        (1, False, {"feedforward": False}),
        (2, True, {}),
        (3, False, {"inertia_ff": False, "rate_lead": 0.0}),
    ],
)
def test_scalar_tick_equals_the_array_reference(
    seed: int, pressures: bool, options: dict[str, object]
) -> None:
    rng = np.random.default_rng(seed)
    for _trial in range(6):
        ref, fast = pair(**options)
        q = np.array([rng.uniform(-1.3, 0.3), rng.uniform(0.1, 1.9)])
        ref.reset(q)
        fast.reset(q)
        stiffness = float(rng.uniform(0.0, 1.0)) if _trial % 2 else 0.0
        dt = float(rng.choice([0.002, 0.005]))
        for k in range(150):
            p = rng.uniform(0.0, 0.25e6, 4) if pressures and k % 3 else None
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
            ua = ref.update_reference(inp)
            ub = fast.update(inp)
            np.testing.assert_allclose(ub, ua, rtol=0.0, atol=1e-9)
            np.testing.assert_allclose(fast.queue, ref.queue, rtol=1e-12, atol=1e-6)
            np.testing.assert_allclose(fast.observer.p, ref.observer.p, rtol=1e-12, atol=1e-6)
            np.testing.assert_allclose(fast.last_u_fb, ref.last_u_fb, rtol=0.0, atol=1e-9)
            q = np.clip(q + rng.normal(0.0, 0.003, 2), [-1.5, 0.0], [0.5, 2.0])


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
