"""What follows from a robot file: torque envelope, muscle sizing, workspace (`pneumarm model`).

:func:`model_report` returns plain SI data (JSON-ready); :func:`render_model_report` turns it
into an aligned text table in the units people read (mm, deg), converting only through
:mod:`controller.model.units`.
"""

from __future__ import annotations

import math
from typing import Any

from controller.kinematics.statics import (
    EnvelopePoint,
    actuator_torque_capacity,
    muscle_requirements,
    torque_envelope,
)
from controller.kinematics.workspace import sample_workspace, workspace_bbox
from controller.model import units
from controller.model.params import RobotModel

__all__ = ["model_report", "render_model_report"]


def _where(pt: EnvelopePoint) -> dict[str, float]:
    return {"q1_rad": pt.q1, "q2_rad": pt.q2, "force_dir_rad": pt.force_dir}


def model_report(robot: RobotModel, step_deg: float = 5.0) -> dict[str, Any]:
    """The robot's parameters and derived design figures, SI, JSON-serialisable.

    The torque envelope uses a 1 deg joint and force-direction grid at the design force (the
    paper's Table 1 procedure); the workspace sample uses ``step_deg`` (the paper's Figure 2
    used 5 deg). Raises ValueError for a non-positive or non-finite ``step_deg``.
    """
    if not (math.isfinite(step_deg) and 0.0 < step_deg <= 90.0):
        raise ValueError(f"step_deg must be in (0, 90] deg, got {step_deg!r}")
    env = torque_envelope(robot)
    cap = actuator_torque_capacity(robot)
    req = muscle_requirements(robot, env)
    q, _ = sample_workspace(robot, units.deg(step_deg))
    bbox = workspace_bbox(robot)
    muscles = {
        joint: {
            "required_force_n": r["required_force"],
            "required_stroke_m": r["required_stroke"],
            "rated_force_n": r["rated_force"],
            "rated_contraction_m": r["rated_contraction"],
        }
        for joint, r in req.items()
    }
    return {
        "parameters": robot.to_dict(),
        "torque_envelope": {
            "force_n": env.force,
            "joint_step_rad": env.joint_step,
            "dir_step_rad": env.dir_step,
            "shoulder_max_nm": env.shoulder_max,
            "shoulder_min_nm": env.shoulder_min,
            "elbow_max_nm": env.elbow_max,
            "elbow_min_nm": env.elbow_min,
            "shoulder_max_at": _where(env.shoulder_max_at),
            "shoulder_min_at": _where(env.shoulder_min_at),
            "elbow_max_at": _where(env.elbow_max_at),
            "elbow_min_at": _where(env.elbow_min_at),
        },
        "actuator_capacity_nm": {"shoulder": float(cap[0]), "elbow": float(cap[1])},
        "muscles": muscles,
        "workspace": {
            "step_deg": step_deg,
            "sample_count": int(q.shape[0]),
            "bbox_m": bbox.to_dict(),
        },
    }


def _row(label: str, value: str, unit: str = "") -> str:
    return f"  {label:<34s} {value:>16s} {unit}".rstrip()


def _mm(v: float, decimals: int = 1) -> str:
    return f"{units.to_mm(v):.{decimals}f}"


def _deg(v: float) -> str:
    return f"{units.to_deg(v):.1f}"


def _at(w: dict[str, float]) -> str:
    return (
        f"at q = ({_deg(w['q1_rad'])}, {_deg(w['q2_rad'])}) deg,"
        f" force dir {_deg(w['force_dir_rad'])} deg"
    )


def render_model_report(report: dict[str, Any]) -> str:
    """Readable aligned text of a :func:`model_report` dict (lengths mm, angles deg)."""
    p = report["parameters"]
    env = report["torque_envelope"]
    cap = report["actuator_capacity_nm"]
    ws = report["workspace"]
    lines = [f"Robot {p['name']} (config {p['config_version']})", "", "Parameters"]
    lines += [
        _row("upper arm length L1", _mm(p["upper_arm_length_m"]), "mm"),
        _row("forearm length L2", _mm(p["forearm_length_m"]), "mm"),
        _row("upper arm mass m1", f"{p['upper_arm_mass_kg']:.2f}", "kg"),
        _row("forearm mass m2", f"{p['forearm_mass_kg']:.2f}", "kg"),
        _row("elbow joint mass mj2", f"{p['elbow_joint_mass_kg']:.2f}", "kg"),
        _row("handle mass mh", f"{p['handle_mass_kg']:.2f}", "kg"),
    ]
    for joint in ("shoulder", "elbow"):
        lo, hi = p[f"{joint}_limits_rad"]
        lines.append(_row(f"{joint} range", f"{_deg(lo)} .. {_deg(hi)}", "deg"))
    lines += [
        _row("pulley diameter", _mm(2.0 * p["pulley_radius_m"], 2), "mm"),
        _row("muscles per couple", str(p["muscles_per_couple"])),
        _row("max pressure (gauge)", f"{units.to_mpa(p['max_pressure_pa']):.3f}", "MPa"),
        _row("design handle force", f"{p['design_force_n']:.1f}", "N"),
        "",
        f"Torque envelope (force {env['force_n']:.1f} N in every direction,"
        f" {_deg(env['joint_step_rad'])} deg grid)",
    ]
    for key in ("shoulder_max", "shoulder_min", "elbow_max", "elbow_min"):
        label = key.replace("_", " ")
        lines.append(
            _row(label, f"{env[key + '_nm']:.2f}", "N m  " + _at(env[key + "_at"])).rstrip()
        )
    lines += ["", "Actuators (per joint)"]
    lines.append(
        f"  {'joint':<10s} {'capacity':>10s} {'req. force':>11s} {'rated force':>12s}"
        f" {'req. stroke':>12s} {'rated contr.':>13s}"
    )
    lines.append(f"  {'':<10s} {'N m':>10s} {'N/muscle':>11s} {'N':>12s} {'mm':>12s} {'mm':>13s}")
    for joint in ("shoulder", "elbow"):
        mu = report["muscles"][joint]
        lines.append(
            f"  {joint:<10s} {cap[joint]:>10.2f} {mu['required_force_n']:>11.1f}"
            f" {mu['rated_force_n']:>12.1f} {_mm(mu['required_stroke_m']):>12s}"
            f" {_mm(mu['rated_contraction_m']):>13s}"
        )
    b = ws["bbox_m"]
    lines += [
        "",
        "Workspace",
        _row("joint grid step", f"{ws['step_deg']:g}", "deg"),
        _row("sampled positions", str(ws["sample_count"])),
        _row("x range", f"{_mm(b['x_min'])} .. {_mm(b['x_max'])}", "mm"),
        _row("y range", f"{_mm(b['y_min'])} .. {_mm(b['y_max'])}", "mm"),
    ]
    return "\n".join(lines)
