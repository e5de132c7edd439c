"""AlarmFilter: which breaches become alarm events (controller.runtime.safety)."""

from __future__ import annotations

from controller.runtime.safety import ALARM_REPEAT, AlarmFilter
from controller.runtime.safety_types import Breach, Severity


def _b(rule: str, sev: Severity) -> Breach:
    return Breach(rule, f"{rule} {sev.value}", 1.0, 0.5, sev)


def test_a_flickering_rule_is_one_alarm() -> None:
    f = AlarmFilter()
    hb = _b("heartbeat", Severity.HIGH)
    assert f.new(0.0, (hb,)) == [hb]
    assert f.new(0.1, ()) == []
    assert f.new(0.2, (hb,)) == []  # back within ALARM_REPEAT: no second alarm
    assert f.new(0.3, ()) == []
    assert f.new(0.3 + ALARM_REPEAT + 0.1, (hb,)) == [hb]


def test_after_forget_the_next_stop_is_reported_at_once() -> None:
    f = AlarmFilter()
    hb = _b("heartbeat", Severity.HIGH)
    assert f.new(0.0, (hb,)) == [hb]  # the start-up watchdog, before the first heartbeat
    assert f.new(0.5, ()) == []
    f.forget()  # armed / job started
    assert f.new(0.9, (hb,)) == [hb]  # the link lost 0.4 s later: the stop names its cause


def test_a_warning_growing_into_a_stop_is_reported_again() -> None:
    f = AlarmFilter()
    warn, stop = _b("ee_speed", Severity.LOW), _b("ee_speed", Severity.MEDIUM)
    assert f.new(0.0, (warn,)) == [warn]
    assert f.new(0.01, (warn,)) == []
    assert f.new(0.02, (stop,)) == [stop]  # still active, now stopping
    assert f.new(0.03, (stop,)) == []
