"""The controller runtime: the fixed-rate loop and state machine (loop.py, states.py), the
safety supervisor (safety.py, rules.py, safety_types.py) and stop policy (stop.py), the
estimator, jobs and therapy modes, clocks and telemetry; docs/safety.md is the policy.

Import from the modules (``from controller.runtime.loop import Runtime``): this package keeps
no re-exports so that importing one part (e.g. the spool) stays light.
"""
