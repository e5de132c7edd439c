"""Assemble one controller process from its options (``pneumarm controller``).

The hardware is chosen by configuration only (``make_hardware("sim" | "nidaq", ...)``); nothing
above the hardware interface knows which one runs. The twin's true angles feed the telemetry
``q_true_*`` channels when the hardware offers ``true_angles`` (duck-typed, never a branch on
the kind).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from controller.control import CONTROLLERS, make_controller
from controller.control.base import Controller
from controller.hardware import make_hardware
from controller.link.agent import Agent
from controller.link.config import LinkConfig
from controller.link.jobs import ControllerCache
from controller.link.telemetry import TruthSource
from controller.model.params import DEFAULT_ROBOT_FILE, RobotModel, load_robot
from controller.model.patient import PatientProfile
from controller.protocol import Capabilities
from controller.runtime.clock import WallClock
from controller.runtime.config import ControllerFactory, RuntimeConfig
from controller.runtime.loop import Runtime
from controller.runtime.spool import Spool

__all__ = ["MODES", "ControllerOptions", "build_agent", "default_spool_path"]

#: Therapy modes on the wire (controller.protocol.Job.mode).
MODES = ("passive", "active-constrained", "active-assistive", "rom-assessment")


def default_spool_path(robot_id: str) -> Path:
    """$PNEUMARM_SPOOL_DIR, else $STATE_DIRECTORY (systemd), else ./var: <robot id>.spool.db."""
    base = os.environ.get("PNEUMARM_SPOOL_DIR") or os.environ.get("STATE_DIRECTORY") or "var"
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in robot_id)
    return Path(base) / f"telemetry-{safe}.spool.db"


@dataclass(frozen=True, slots=True)
class ControllerOptions:
    """Everything ``pneumarm controller`` takes (see its --help). ``hardware`` is "sim" or
    "nidaq"; ``rig_file`` is the nidaq rig file; ``robot_file`` the robot description (default
    the packaged pneumarm-2022.toml). Hello reports the robot file's ``config_version`` unless
    ``link.robot_config_version`` overrides it."""

    link: LinkConfig
    hardware: str = "sim"
    patient: str = "passive-80kg"
    seed: int | None = None
    rig_file: Path | None = None
    rate_hz: float = 500.0
    spool: Path | None = None
    robot_file: Path | None = None


def _factory(valves: tuple[float, ...] | None) -> ControllerFactory:
    """The controller factory of a unit whose measured valves are ``valves`` (or None)."""

    def make(name: str, model: RobotModel, profile: PatientProfile | None) -> Controller:
        return make_controller(name, model, profile, valves=valves)

    return make


def build_agent(opts: ControllerOptions) -> Agent:
    """The model, hardware, runtime (wall clock), spool and agent for ``opts``.

    Raises ValueError / ConfigError / HardwareUnavailable naming what is wrong."""
    model = load_robot(opts.robot_file) if opts.robot_file else load_robot(DEFAULT_ROBOT_FILE)
    link = opts.link
    if link.robot_config_version is None:  # one truth: the file's config_version
        link = replace(link, robot_config_version=model.config_version)
    hw_config: dict[str, Any]
    if opts.hardware == "nidaq":
        if opts.rig_file is None:
            raise ValueError("--hardware nidaq needs --config <rig file>")
        hw_config = {"rig": opts.rig_file}
    else:
        hw_config = {"patient": opts.patient, "seed": opts.seed, "robot": model}
    hw = make_hardware(opts.hardware, **hw_config)
    caps = hw.capabilities
    if opts.rate_hz > caps.max_rate_hz:
        raise ValueError(
            f"--rate {opts.rate_hz:g} Hz is above what the {caps.kind} hardware supports"
            f" ({caps.max_rate_hz:g} Hz)"
        )
    # the rate form's numba kernel is compiled (or loaded from numba's cache: 0.5-1 s holding
    # the GIL) when its module is imported: here, before the control thread runs, not when the
    # first job's controller is built beside a running loop
    import controller.control.rate_kernel  # noqa: F401

    controllers = ControllerCache(_factory(caps.valve_conductance))
    runtime = Runtime(
        hw,
        model,
        controllers,
        config=RuntimeConfig(rate_hz=opts.rate_hz),
        controller_names=CONTROLLERS,
        # the twin needs no sub-0.1 ms tick edge: sleeping, not spinning, the last 0.2 ms of
        # each period saves ~6 % of a core per simulated robot (20 twins share 2 cores)
        clock=WallClock(spin=0.0 if caps.kind == "sim" else WallClock.HARDWARE_SPIN_S),
    )
    spool = Spool(opts.spool or default_spool_path(link.robot_id))
    capabilities = Capabilities(
        hardware="nidaq" if caps.kind == "nidaq" else "sim",
        has_pressure_sensors=caps.has_pressure_sensors,
        control_rate_hz=opts.rate_hz,
        controllers=CONTROLLERS,
        modes=MODES,
    )
    truth: TruthSource | None = getattr(hw, "true_angles", None)
    return Agent(runtime, spool, link, capabilities, truth=truth, prepare=controllers.prepare)
