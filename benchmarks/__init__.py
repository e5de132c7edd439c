"""Runnable benchmarks; see docs/benchmarks.md and `pneumarm bench list`."""
