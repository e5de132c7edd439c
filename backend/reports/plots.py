"""Report plots (matplotlib, object API on the Agg canvas: no pyplot global state, safe in
request threads). Each function returns ``[(title, PNG bytes)]``; values are plotted in display
units (deg, mm, mm/s), converted through ``controller.model.units``."""

from __future__ import annotations

import datetime as dt
import io
import warnings
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.dates import AutoDateLocator, ConciseDateFormatter
from matplotlib.figure import Figure

from backend.reports.analysis import FILTER_FC
from backend.reports.definitions import METRIC_BY_KEY
from backend.reports.metrics import lowpass, speed_profile
from backend.telemetry.codec import SampleBlock
from backend.telemetry.lttb import lttb_indices
from controller.kinematics.planar import fk_batch
from controller.model import units
from controller.model.params import RobotModel

__all__ = ["progress_figures", "session_figures"]

Plot = tuple[str, bytes]
MAX_POINTS = 1500
DPI = 100
_REF, _MEAS = "#888888", "#1f5fa8"


def _png(fig: Figure) -> bytes:
    """PNG of ``fig``. Layouts are fixed (``subplots_adjust``): ``tight_layout`` would draw
    every figure twice, the main cost of a report."""
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="AutoDateLocator was unable")
        fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _thin(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    if t.shape[0] <= MAX_POINTS:
        return np.arange(t.shape[0])
    return lttb_indices(t, v, MAX_POINTS)


def session_figures(block: SampleBlock, result: dict[str, Any], model: RobotModel) -> list[Plot]:
    """Joint angles, hand path and speed profile (with the repetitions) of one session."""
    out: list[Plot] = []
    vals = block.values
    if block.n < 10 or "q_shoulder" not in vals or "q_elbow" not in vals:
        return out
    t = block.t
    q = np.column_stack([vals["q_shoulder"], vals["q_elbow"]])
    ok = np.isfinite(q).all(axis=1)
    t, q = t[ok], q[ok]
    q_ref = None
    if "q_ref_shoulder" in vals and "q_ref_elbow" in vals:
        q_ref = np.column_stack([vals["q_ref_shoulder"], vals["q_ref_elbow"]])[ok]
        if not bool(np.isfinite(q_ref).all()):
            q_ref = None
    fig = Figure(figsize=(7.6, 3.6))
    axes = fig.subplots(2, 1, sharex=True)
    for j, (ax, name) in enumerate(zip(axes, ("Shoulder", "Elbow"), strict=True)):
        idx = _thin(t, q[:, j])
        if q_ref is not None:
            ax.plot(t[idx], units.to_deg(q_ref[idx, j]), color=_REF, lw=1.0, label="commanded")
        ax.plot(t[idx], units.to_deg(q[idx, j]), color=_MEAS, lw=1.0, label="measured")
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7)
    axes[1].set_xlabel("time since session start (s)")
    fig.suptitle("Joint angles")
    fig.subplots_adjust(left=0.1, right=0.98, top=0.9, bottom=0.13, hspace=0.15)
    out.append(("Joint angles", _png(fig)))

    fs = float(result.get("info", {}).get("rate_hz") or 0.0) or 500.0
    qf = lowpass(q, fs, FILTER_FC) if fs > 2 * FILTER_FC else q
    p = fk_batch(qf, model.l1, model.l2)
    fig = Figure(figsize=(7.6, 3.4))
    ax_path, ax_speed = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.6]})
    step = max(1, p.shape[0] // 4000)
    if q_ref is not None:
        pr = fk_batch(q_ref, model.l1, model.l2)
        ax_path.plot(units.to_mm(pr[::step, 0]), units.to_mm(pr[::step, 1]), color=_REF, lw=1.0,
                     label="commanded")
    ax_path.plot(units.to_mm(p[::step, 0]), units.to_mm(p[::step, 1]), color=_MEAS, lw=0.8,
                 label="measured")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("x forward (mm)")
    ax_path.set_ylabel("y up (mm)")
    ax_path.set_title("Hand path", fontsize=9)
    ax_path.legend(fontsize=7)
    speed = units.to_mm(speed_profile(p, 1.0 / fs))
    idx = _thin(t, speed)
    ax_speed.plot(t[idx], speed[idx], color=_MEAS, lw=0.8)
    for r in result.get("repetitions", []):
        ax_speed.axvspan(r["t_start"], r["t_end"], color="#2ca02c" if r["complete"] else "#d62728",
                         alpha=0.12, lw=0)
    ax_speed.set_xlabel("time (s)")
    ax_speed.set_ylabel("hand speed (mm/s)")
    ax_speed.set_title("Speed profile (shaded: repetitions)", fontsize=9)
    ax_speed.grid(alpha=0.3)
    fig.subplots_adjust(left=0.1, right=0.98, top=0.9, bottom=0.15, wspace=0.35)
    out.append(("Hand path and speed", _png(fig)))
    return out


def _date_axis(ax: Any) -> None:
    """Concise date ticks (matplotlib warns, harmlessly, for spans of seconds: silenced)."""
    loc = AutoDateLocator(maxticks=5)
    ax.xaxis.set_major_locator(loc)
    ax.xaxis.set_major_formatter(ConciseDateFormatter(loc))


def _dates(points: list[dict[str, Any]]) -> list[dt.datetime]:
    return [dt.datetime.fromisoformat(p["date"].replace("Z", "+00:00")) for p in points]


PROGRESS_PANELS = ("rom_shoulder", "rom_elbow", "rms_error_cartesian", "mean_speed", "sparc",
                   "repetitions_completed")


def progress_figures(report: dict[str, Any]) -> list[Plot]:
    """Metric trends, clinical scales and adherence of a progress report."""
    out: list[Plot] = []
    trends = {tr["key"]: tr for tr in report["trends"]}
    fig = Figure(figsize=(7.6, 4.6))
    axes = fig.subplots(2, 3).ravel()
    for ax, key in zip(axes, PROGRESS_PANELS, strict=True):
        tr = trends.get(key)
        m = METRIC_BY_KEY[key]
        ax.set_title(f"{m.display} ({m.unit})", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
        if tr and tr["points"]:
            ax.plot(_dates(tr["points"]), [p["value"] for p in tr["points"]], "o-",
                    color=_MEAS, ms=2.5, lw=0.8)
            _date_axis(ax)
    fig.suptitle("Robot metrics per session")
    fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.1, hspace=0.55, wspace=0.3)
    out.append(("Robot metrics per session", _png(fig)))

    cl = report["clinical"]
    fig = Figure(figsize=(7.6, 2.6))
    a_fma, a_mas, a_pain = fig.subplots(1, 3)
    if cl["fma_ue"]:
        a_fma.plot(_dates(cl["fma_ue"]), [x["total"] for x in cl["fma_ue"]], "o-", color=_MEAS)
    a_fma.set_ylim(0, 66)
    a_fma.set_title("FMA-UE motor (0-66)", fontsize=8)
    for joint, pts in sorted(cl["ashworth"].items()):
        a_mas.plot(_dates(pts), [x["value"] for x in pts], "o-", drawstyle="steps-post",
                   ms=3, label=joint)
    if cl["ashworth"]:
        a_mas.legend(fontsize=6)
    a_mas.set_ylim(-0.2, 4.2)
    a_mas.set_title("Modified Ashworth (1+ = 1.5)", fontsize=8)
    pain = [x for x in cl["pain"] if x["after"] is not None or x["before"] is not None]
    if pain:
        d = _dates(pain)
        a_pain.plot(d, [x["before"] if x["before"] is not None else np.nan for x in pain], "o",
                    ms=3, label="before")
        a_pain.plot(d, [x["after"] if x["after"] is not None else np.nan for x in pain], "s",
                    ms=3, label="after")
        a_pain.legend(fontsize=6)
    a_pain.set_ylim(-0.5, 10.5)
    a_pain.set_title("Pain (0-10)", fontsize=8)
    for ax in (a_fma, a_mas, a_pain):
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
        if ax.lines:
            _date_axis(ax)
    fig.subplots_adjust(left=0.06, right=0.98, top=0.88, bottom=0.2, wspace=0.3)
    out.append(("Clinical scales", _png(fig)))

    items = [(f"{p['name'][:18]}: {it['exercise'][:18]}", it) for p in report["adherence"]
             for it in p["items"]]
    if items:
        height = 0.9 + 0.35 * len(items)
        fig = Figure(figsize=(7.6, height))
        ax = fig.subplots()
        y = np.arange(len(items))
        ax.barh(y, [it["prescribed"] for _, it in items], color="#dddddd", label="prescribed")
        ax.barh(y, [it["done"] for _, it in items], color=_MEAS, height=0.5, label="done")
        ax.set_yticks(y, [lab for lab, _ in items], fontsize=7)
        ax.set_xlabel("sessions")
        ax.legend(fontsize=7, loc="lower right")
        ax.set_title("Adherence to the therapy plan", fontsize=9)
        fig.subplots_adjust(left=0.3, right=0.97, top=1 - 0.3 / height, bottom=0.45 / height)
        out.append(("Adherence", _png(fig)))
    return out
