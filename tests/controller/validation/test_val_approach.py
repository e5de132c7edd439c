"""The rate form's step approach on the twin: the shoulder's 30 deg step back down (the slow
one) settles sooner with it than without, on the true angle, and holds as well."""

from __future__ import annotations

import numpy as np

from controller.model import default_robot, units
from controller.validation.loop import run_reference
from controller.validation.metrics import step_metrics
from controller.validation.references import step_reference
from controller.validation.run import ValidationConfig, controller_for, plant_factory

ROBOT = default_robot()
D = units.deg


def _down_step(**options: object) -> dict[str, float | None]:
    cfg = ValidationConfig(seed=1, options=dict(options))
    ref = step_reference(np.array([D(-60.0), D(30.0)]), 0, D(30.0), 200.0, 2.0, 6.0)
    plant = plant_factory(cfg, ROBOT)(ref.q[0])
    try:
        rec = run_reference(
            plant.hardware, controller_for(cfg, ROBOT), ref, 200.0, plant.true_angles
        )
    finally:
        plant.close()
    w = ref.windows[1]
    return step_metrics(rec.t, rec.q_true[:, 0], w.target, w.start, w.t0, w.t1)


def test_the_approach_shortens_the_shoulder_step_down() -> None:
    on = _down_step()
    off = _down_step(rate_approach=(0.0, 0.0))
    t_on, t_off = on["time_to_target_s"], off["time_to_target_s"]
    assert t_on is not None and t_off is not None
    assert t_on < t_off - 0.3
    ss_on, ss_off = on["steady_state_error_deg"], off["steady_state_error_deg"]
    assert ss_on is not None and ss_off is not None
    assert ss_on < max(0.5, ss_off)
