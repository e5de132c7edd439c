"""The paper's published figures, the issue's goals, and the text rendering of a validation.

Paper (Durante et al. 2022, section 3-4): steps reach the target in 4-6 s; max error about
1 deg (elbow) and 2 deg (shoulder); joint tracking within +-3 deg; Cartesian within +-30 mm.
Goals (issue 3, for the best controller, on the TRUE angle): 30 deg steps within 1 deg in
<= 2.5 s; steady-state error <= 0.5 deg; joint tracking max error <= 1.5 deg; the 300 mm circle
at <= 100 mm/s within 12 mm.
"""

from __future__ import annotations

from typing import Any

__all__ = ["GOALS", "PAPER", "ROWS", "render_text"]

# (key, metric, unit)
ROWS: tuple[tuple[str, str, str], ...] = (
    ("step_shoulder", "time_to_target_s", "s"),
    ("step_shoulder", "max_abs_error_deg", "deg"),
    ("step_shoulder", "steady_state_error_deg", "deg"),
    ("step_elbow", "time_to_target_s", "s"),
    ("step_elbow", "max_abs_error_deg", "deg"),
    ("step_elbow", "steady_state_error_deg", "deg"),
    ("accuracy_shoulder", "max_abs_error_deg", "deg"),
    ("accuracy_elbow", "max_abs_error_deg", "deg"),
    ("track_shoulder", "max_abs_error_deg", "deg"),
    ("track_elbow", "max_abs_error_deg", "deg"),
    ("track_shoulder_slow", "max_abs_error_deg", "deg"),
    ("track_elbow_slow", "max_abs_error_deg", "deg"),
    ("line_horizontal", "max_abs_error_mm", "mm"),
    ("line_vertical", "max_abs_error_mm", "mm"),
    ("circle_300mm", "max_abs_error_mm", "mm"),
)

PAPER: dict[str, dict[str, str]] = {
    "step_shoulder": {"time_to_target_s": "4-6", "max_abs_error_deg": "~2"},
    "step_elbow": {"time_to_target_s": "4-6", "max_abs_error_deg": "~1"},
    "accuracy_shoulder": {"max_abs_error_deg": "~2"},
    "accuracy_elbow": {"max_abs_error_deg": "~1"},
    "track_shoulder": {"max_abs_error_deg": "±3"},
    "track_elbow": {"max_abs_error_deg": "±3"},
    "line_horizontal": {"max_abs_error_mm": "±30"},
    "line_vertical": {"max_abs_error_mm": "±30"},
    "circle_300mm": {"max_abs_error_mm": "±30"},
}

GOALS: dict[str, dict[str, float]] = {
    "step_shoulder": {"time_to_target_s": 2.5, "steady_state_error_deg": 0.5},
    "step_elbow": {"time_to_target_s": 2.5, "steady_state_error_deg": 0.5},
    "track_shoulder": {"max_abs_error_deg": 1.5},
    "track_elbow": {"max_abs_error_deg": 1.5},
    "circle_300mm": {"max_abs_error_mm": 12.0},
}


def _fmt(v: Any) -> str:
    if v is None:
        return "never"
    if isinstance(v, float):
        return f"{v:.2f}"
    return str(v)


def goal_status(key: str, metric: str, value: Any) -> str:
    """'ok', 'MISS' or '' (no goal for this figure)."""
    goal = GOALS.get(key, {}).get(metric)
    if goal is None:
        return ""
    if value is None:
        return "MISS"
    return "ok" if float(value) <= goal else "MISS"


def valve_lines(report: dict[str, Any]) -> list[str]:
    """The measured valves of a report run with ``--valve-id`` (none otherwise)."""
    vm = report.get("valve_measurement")
    if not vm:
        return []
    c = " ".join(f"{x:.3f}" for x in vm["conductance_dm3_s_bar"])
    return [f"valves measured (supply, exhaust per couple), dm3/(s bar): {c}"]


def render_text(report: dict[str, Any]) -> str:
    """A table: each figure on the true angle and in the sensor frame, beside the paper's
    figure and the goal."""
    res = report["results"]
    lines = [
        f"controller {report['controller']}  patient {report['patient']}  seed {report['seed']}"
        f"  sensor calibration {report['calibration']}  pressure sensors "
        f"{'yes' if report.get('pressure_sensors') else 'no'}",
        "",
        f"{'experiment':18s} {'metric':24s} {'true':>8s} {'sensor':>8s} {'paper':>7s} {'goal':>6s}",
    ]
    for key, metric, _unit in ROWS:
        if key not in res:
            continue
        r = res[key]
        paper = PAPER.get(key, {}).get(metric, "")
        goal = GOALS.get(key, {}).get(metric)
        status = goal_status(key, metric, r.get(metric))
        gtxt = f"<={goal:g}" if goal is not None else ""
        lines.append(
            f"{key:18s} {metric:24s} {_fmt(r.get(metric)):>8s} "
            f"{_fmt(r.get(metric + '_sensor')):>8s} {paper:>7s} {gtxt:>6s} {status}"
        )
    for key in ("step_shoulder", "step_elbow"):
        if key in res and "by_amplitude" in res[key]:
            for amp, s in res[key]["by_amplitude"].items():
                lines.append(
                    f"  {key} {amp:>3s} deg: time {_fmt(s.get('time_to_target_s'))} s, "
                    f"max err {_fmt(s.get('max_abs_error_deg'))} deg "
                    f"(sensor {_fmt(s.get('max_abs_error_deg_sensor'))}), "
                    f"overshoot {_fmt(s.get('overshoot_deg'))} deg"
                )
    if report.get("calibration_table"):
        lines.append("")
        lines.append(
            "sensor calibration residual after the table (true - calibrated), deg: "
            f"{_fmt(report.get('calibration_residual_deg'))}"
        )
    lines.extend(valve_lines(report))
    lines.append(
        f"simulated {report.get('simulated_s', 0.0):.0f} s in "
        f"{report.get('wall_s', 0.0):.1f} s wall clock"
    )
    return "\n".join(lines)
