"""The safety supervisor: evaluated EVERY tick after control and before write.

Each rule is a small named function ``rule(ctx, cfg, mem) -> Breach | None``. A breach of
severity ``high`` or ``medium`` (IEC 60601-1-8 alarm priorities) disables motion on the same
tick: the runtime replaces the controller's command by the protective-stop command before it
writes. ``low`` breaches are warnings (alarm only, the command is kept). The thresholds, their
defaults and rationale, and the state each rule leads to are in docs/safety.md, one test each.

Units: rad, rad/s, m/s, Pa, s, V. All per-tick arithmetic is on Python floats (two joints,
four couples): cheaper than numpy for arrays this small.
"""

from __future__ import annotations

from controller.runtime import rules
from controller.runtime.rules import RULES, Rule
from controller.runtime.safety_types import (
    Breach,
    SafetyConfig,
    SafetyContext,
    SafetyLimits,
    SafetyMemory,
    Severity,
    limits_for,
)

__all__ = [
    "ALARM_REPEAT",
    "RULES",
    "AlarmFilter",
    "Breach",
    "Rule",
    "SafetyConfig",
    "SafetyContext",
    "SafetyLimits",
    "SafetyMemory",
    "SafetySupervisor",
    "Severity",
    "limits_for",
    "rule_bit",
]

_BITS = {name: i for i, (name, _) in enumerate(RULES)}


def rule_bit(name: str) -> int:
    """The telemetry flag bit (1 << index) of rule ``name``."""
    return 1 << _BITS[name]


_EMPTY: tuple[Breach, ...] = ()


class SafetySupervisor:
    """Runs every rule on a :class:`SafetyContext`; remembers the last tick's breaches."""

    def __init__(self, config: SafetyConfig, limits: SafetyLimits) -> None:
        self.config = config
        self.limits = limits
        self.memory = SafetyMemory()
        self.breaches: tuple[Breach, ...] = _EMPTY
        self.flags = 0
        self.stop = False

    def set_limits(self, limits: SafetyLimits) -> None:
        """Change the caps in force (a job's patient envelope and speed caps)."""
        self.limits = limits

    def reset_timers(self) -> None:
        """Forget dwell timers (on entering Running), keeping the previous sensor sample."""
        mem = self.memory
        self.memory = SafetyMemory(
            prev_q=mem.prev_q, prev_reading_t=mem.prev_reading_t, fresh_t=mem.fresh_t
        )

    def evaluate(self, ctx: SafetyContext) -> tuple[Breach, ...]:
        """Run every rule; returns the breaches (empty tuple when all is well). Sets
        :attr:`stop` if any breach disables motion and :attr:`flags` (bit per rule)."""
        cfg, lim, mem = self.config, self.limits, self.memory
        found: list[Breach] | None = None
        flags = 0
        bit = 1
        for _name, rule in RULES:
            b = rule(ctx, cfg, lim, mem)
            if b is not None:
                if found is None:
                    found = [b]
                else:
                    found.append(b)
                flags |= bit
            bit <<= 1
        self.flags = flags
        if found is None:
            self.breaches = _EMPTY
            self.stop = False
        else:
            self.breaches = tuple(found)
            self.stop = any(b.stops for b in found)
        return self.breaches

    def limit_supply(self, ctx: SafetyContext) -> None:
        """Re-apply the pressure-cap supply block to ``ctx.duty`` (after a state change
        recomputed the duties on the same tick)."""
        rules.pressure_limit(ctx, self.config, self.limits, self.memory)

    def stopping(self) -> tuple[Breach, ...]:
        """The last tick's breaches that disable motion."""
        return tuple(b for b in self.breaches if b.stops)


#: s: a rule that flickers is reported again only after being clear this long
ALARM_REPEAT = 1.0


class AlarmFilter:
    """Which breaches deserve an alarm event: a rule that becomes active, unless it was active
    less than ALARM_REPEAT s ago at the same or a higher priority (a flickering warning is one
    event). An escalation to a stop is always reported, also while the rule stays active (a
    warning growing into a stop), and :meth:`forget` (the runtime calls it when the robot is
    armed and when a job starts) forgets the past, so the first stop of a job always names its
    cause: the link watchdog, active at start-up until the first heartbeat, used to silence a
    heartbeat stop less than ALARM_REPEAT s after the link came up."""

    def __init__(self) -> None:
        self._active: frozenset[str] = frozenset()
        self._seen: dict[str, tuple[float, bool]] = {}  # rule -> (last active t, stopped)

    def forget(self) -> None:
        """Report every rule anew (a new arm / job: what happened before is not its cause)."""
        self._active = frozenset()
        self._seen.clear()

    def new(self, t: float, breaches: tuple[Breach, ...]) -> list[Breach]:
        names = frozenset(b.rule for b in breaches)
        rising = names - self._active
        self._active = names
        out: list[Breach] = []
        for b in breaches:
            last = self._seen.get(b.rule)
            sticky = last is not None and last[1] and t - last[0] < ALARM_REPEAT
            self._seen[b.rule] = (t, b.stops or sticky)
            escalated = b.stops and last is not None and not last[1]
            if b.rule not in rising and not escalated:
                continue
            if (
                not escalated
                and last is not None
                and t - last[0] <= ALARM_REPEAT
                and (last[1] or not b.stops)
            ):
                continue
            out.append(b)
        return out
