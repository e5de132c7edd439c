"""Unit conversions: the one place where degrees, millimetres and megapascals meet SI.

Inside the code everything is SI (radians, metres, pascals, seconds, newtons, kilograms).
Degrees, millimetres, MPa and mm/s appear only at the edges (config files, UI, reports) and are
converted here and nowhere else.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
import numpy.typing as npt

__all__ = [
    "BAR",
    "DM3_S_BAR",
    "MM",
    "MPA",
    "G",
    "cm3",
    "deg",
    "dm3_s_bar",
    "kpa",
    "mm",
    "mpa",
    "ms",
    "rad",
    "to_deg",
    "to_kpa",
    "to_mm",
    "to_mpa",
]

MM = 1e-3  # metres per millimetre
MPA = 1e6  # pascals per megapascal
BAR = 1e5  # pascals per bar
DM3_S_BAR = 1e-8  # m^3/(s Pa) per dm^3/(s bar): ISO 6358 sonic conductance
G = 9.81  # m/s^2, standard gravity used by the paper's kineto-static model

_DEG = math.pi / 180.0

T = TypeVar("T", float, npt.NDArray[np.float64])


def deg(value: T) -> T:
    """Degrees -> radians."""
    return value * _DEG


def to_deg(value: T) -> T:
    """Radians -> degrees."""
    return value / _DEG


def rad(value: T) -> T:
    """Identity, for symmetry in call sites that read ``rad(x)``."""
    return value


def mm(value: T) -> T:
    """Millimetres -> metres."""
    return value * MM


def to_mm(value: T) -> T:
    """Metres -> millimetres."""
    return value / MM


def mpa(value: T) -> T:
    """Megapascals -> pascals."""
    return value * MPA


def to_mpa(value: T) -> T:
    """Pascals -> megapascals."""
    return value / MPA


def kpa(value: T) -> T:
    """Kilopascals -> pascals."""
    return value * 1e3


def to_kpa(value: T) -> T:
    """Pascals -> kilopascals."""
    return value / 1e3


def ms(value: T) -> T:
    """Milliseconds -> seconds."""
    return value * 1e-3


def cm3(value: T) -> T:
    """Cubic centimetres -> cubic metres."""
    return value * 1e-6


def dm3_s_bar(value: T) -> T:
    """Sonic conductance dm^3/(s bar) (ISO 6358 data sheets) -> m^3/(s Pa)."""
    return value * DM3_S_BAR


def to_dm3_s_bar(value: T) -> T:
    """Sonic conductance m^3/(s Pa) -> dm^3/(s bar) (ISO 6358 data sheets)."""
    return value / DM3_S_BAR
