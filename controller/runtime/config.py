"""Configuration and the small answer / event types of the runtime (controller.runtime.loop)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from controller.control.base import Controller
from controller.model.params import RobotModel
from controller.model.patient import PatientProfile
from controller.runtime.estimator import EstimatorConfig
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import State
from controller.runtime.stop import StopConfig

__all__ = ["Ack", "ControllerFactory", "RuntimeConfig", "RuntimeEvent"]

#: Builds the controller a job names: ``factory(name, model, profile)`` (the profile may be
#: None); raises KeyError / ValueError for an unknown name. ``controller.control.make_controller``
#: has this signature.
ControllerFactory = Callable[[str, RobotModel, PatientProfile | None], Controller]


@dataclass(frozen=True, slots=True)
class RuntimeConfig:
    """rate_hz >= 200; approach_min_time s; job_max_age s (stale jobs); machine_margin rad
    (how far inside the machine limits a reference must stay)."""

    rate_hz: float = 500.0
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    stop: StopConfig = field(default_factory=StopConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    approach_min_time: float = 1.0
    job_max_age: float = 30.0
    machine_margin: float = 0.0

    def __post_init__(self) -> None:
        if not (self.rate_hz >= 200.0 and self.rate_hz <= 10000.0):
            raise ValueError(f"loop rate_hz must be in [200, 10000], got {self.rate_hz!r}")


@dataclass(frozen=True, slots=True)
class Ack:
    """The answer to a command: accepted or not, the state after it, and why."""

    accepted: bool
    command: str
    state: State
    message: str = ""


@dataclass(frozen=True, slots=True)
class RuntimeEvent:
    """Something the console should hear about: a transition, an alarm (new breach), a job."""

    t: float
    kind: str  # "transition" | "alarm" | "job"
    message: str
    state: State
    severity: str = ""
    rule: str = ""
