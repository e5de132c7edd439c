"""``paper-fuzzy``: exactly the controller of Durante et al. 2022 (section 2.2.2, Table 3).

Per joint, the angular error e = q_ref - q (rad, the sensor frame: the controller knows nothing
else) is fuzzified into the seven sets NL .. PL of the rule file (default: the shipped
``controller/fuzzy/paper.toml``; the paper's Figure 8 is not in its text, so universes and
shapes are the rule file's documented choice). The Table 3 rules give the flexion-couple
command (NL -> NL ... PL -> PL) and the extension-couple command, the mirrored output
(NL -> PL ... PL -> NL). Each command in [-1, 1] drives its couple's supply valve (positive) or
exhaust valve (negative) at that duty. No feed-forward, no integrator, no rate term: nothing
the paper does not describe.

``error_scale`` (per joint, default 1) multiplies the error before fuzzification, i.e. shrinks
the input universe and every set of Figure 8 by that factor: the figure is not in the paper's
text, so its scale is a free design choice (docs/controllers.md shows its effect).

When the rule file defines only the flexion output, the extension command is its mirror,
-u_flex (identical to Table 3's mirrored sets on a symmetric output universe).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput, Controller, clip_commands

__all__ = ["PaperFuzzyController", "joint_evaluators"]

FloatArray = npt.NDArray[np.float64]
JointEval = Callable[[float], tuple[float, float]]

_JOINTS = ("shoulder", "elbow")


def joint_evaluators(rule_file: str | Path = "paper") -> tuple[JointEval, JointEval]:
    """Per joint, ``f(e) -> (u_flex, u_ext)`` from a one-input rule file (compiled tables)."""
    from controller.fuzzy.config import load_compiled

    systems = load_compiled(rule_file)
    out: list[JointEval] = []
    for joint in _JOINTS:
        if joint not in systems:
            raise ValueError(f"rule file {rule_file!s} has no system for the {joint}")
        c = systems[joint]
        if len(c.input_names) != 1:
            raise ValueError(
                f"paper-fuzzy needs one input (the angular error) per joint; the {joint} "
                f"system of {rule_file!s} has {len(c.input_names)}"
            )
        names = c.output_names
        flex = _pick(names, ("u_flex", "flexion", "flex"))
        ext = _pick(names, ("u_ext", "extension", "ext"))
        if flex < 0:
            flex = 0
        if ext < 0 and len(names) >= 2:
            ext = 1 if flex == 0 else 0
        out.append(_evaluator(c.scalar(flex), None if ext < 0 else c.scalar(ext)))
    return out[0], out[1]


def _pick(names: tuple[str, ...], wanted: tuple[str, ...]) -> int:
    """Index of the first of ``wanted`` among the output names, or -1."""
    for w in wanted:
        if w in names:
            return names.index(w)
    return -1


def _evaluator(flex: Callable[..., float], ext: Callable[..., float] | None) -> JointEval:
    if ext is None:

        def mirrored(e: float) -> tuple[float, float]:
            u = flex(e)
            return u, -u

        return mirrored

    def both(e: float) -> tuple[float, float]:
        return flex(e), ext(e)

    return both


class PaperFuzzyController(Controller):
    """The paper's fuzzy position controller (no options besides the rule file)."""

    name = "paper-fuzzy"

    def __init__(
        self, rule_file: str | Path = "paper", error_scale: tuple[float, float] = (1.0, 1.0)
    ) -> None:
        for v in error_scale:
            if not (np.isfinite(v) and v > 0.0):
                raise ValueError(f"error_scale must be two positive numbers, got {error_scale}")
        self._eval = joint_evaluators(rule_file)
        self.error_scale = error_scale
        self._u = np.zeros(4)

    def reset(self, q: FloatArray) -> None:
        self._u = np.zeros(4)

    def update(self, inp: ControlInput) -> FloatArray:
        u = self._u
        for j in (0, 1):
            uf, ue = self._eval[j](self.error_scale[j] * float(inp.q_ref[j] - inp.q[j]))
            u[2 * j] = uf
            u[2 * j + 1] = ue
        return clip_commands(u.copy())
