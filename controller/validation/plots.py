"""PNG plots like the paper's Figures 10-12 (matplotlib, Agg backend; imported lazily).

- fig10_steps.png: step positioning, elbow (top) and shoulder (bottom): reference, true angle
  and sensor reading vs time, one colour per amplitude;
- fig11_tracking.png: joint trajectory tracking, elbow (top) and shoulder (bottom);
- fig12_cartesian.png: the horizontal line, the vertical line and the circle in the sagittal
  plane (reference and actual hand path, actual = FK of the true angles).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controller.kinematics.planar import fk_batch
from controller.model import units
from controller.model.params import RobotModel
from controller.validation.experiments import Experiment
from controller.validation.loop import Record

__all__ = ["write_plots"]


def write_plots(
    out_dir: Path,
    experiments: list[Experiment],
    records: list[Record],
    model: RobotModel,
    title: str,
) -> list[Path]:
    """Write the three figures into ``out_dir`` (created); returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    pairs = list(zip(experiments, records, strict=True))
    deg = units.to_deg

    def joint_fig(keys: tuple[str, str], fname: str, label: str) -> None:
        fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=False)
        for ax, key, joint in zip(axes, keys, (1, 0), strict=True):
            runs = [(ex, r) for ex, r in pairs if ex.key == key]
            for i, (ex, r) in enumerate(runs):
                c = f"C{i}"
                ax.plot(r.t, deg(r.q_ref[:, joint]), "--", color=c, lw=1.0)
                ax.plot(r.t, deg(r.q_true[:, joint]), "-", color=c, lw=1.4, label=ex.detail)
                ax.plot(r.t, deg(r.q_sensor[:, joint]), ":", color=c, lw=0.8)
            ax.set_ylabel(f"{'elbow' if joint == 1 else 'shoulder'} angle [deg]")
            ax.set_xlabel("time [s]")
            ax.grid(True, alpha=0.3)
            if runs:
                ax.legend(fontsize=7, loc="best")
        fig.suptitle(f"{label} - {title}\n(dashed: reference, solid: true, dotted: sensor)")
        fig.tight_layout()
        p = out_dir / fname
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    joint_fig(("step_elbow", "step_shoulder"), "fig10_steps.png", "Step positioning")
    joint_fig(("track_elbow", "track_shoulder"), "fig11_tracking.png", "Joint trajectory tracking")

    cart = [(ex, r) for ex, r in pairs if ex.kind == "cartesian"]
    fig, axes = plt.subplots(
        len(cart) or 1, 2, figsize=(10, 3.2 * max(1, len(cart))), squeeze=False
    )
    for row, (ex, r) in enumerate(cart):
        assert r.reference.p is not None
        p_true = fk_batch(r.q_true, model.l1, model.l2)
        p_sens = fk_batch(r.q_sensor, model.l1, model.l2)
        w = r.reference.windows[0]
        m = (r.t >= w.t0) & (r.t <= w.t1)
        ax = axes[row][0]
        ax.plot(units.to_mm(r.reference.p[m, 0]), units.to_mm(r.reference.p[m, 1]), "k--", lw=1)
        ax.plot(units.to_mm(p_true[m, 0]), units.to_mm(p_true[m, 1]), "C0-", lw=1.3)
        ax.plot(units.to_mm(p_sens[m, 0]), units.to_mm(p_sens[m, 1]), "C1:", lw=0.9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_title(ex.key, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax2 = axes[row][1]
        err = np.linalg.norm(p_true - r.reference.p, axis=1)
        err_s = np.linalg.norm(p_sens - r.reference.p, axis=1)
        ax2.plot(r.t[m], units.to_mm(err[m]), "C0-", label="true")
        ax2.plot(r.t[m], units.to_mm(err_s[m]), "C1:", label="sensor")
        ax2.set_xlabel("time [s]")
        ax2.set_ylabel("hand error [mm]")
        ax2.grid(True, alpha=0.3)
        ax2.legend(fontsize=7)
    fig.suptitle(f"Cartesian tracking - {title}\n(dashed: reference, solid: true, dotted: sensor)")
    fig.tight_layout()
    p = out_dir / "fig12_cartesian.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths
