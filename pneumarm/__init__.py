"""Pneumarm command-line entry point (``pneumarm``). The packages are controller/ and backend/."""

__version__ = "0.1.0"
