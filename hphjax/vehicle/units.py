"""Unit conversions of rotor speed: revolutions per minute <-> radians per second.

Plain arithmetic, so each works on Python floats, numpy arrays and jax arrays (also traced)
alike and keeps the input's dtype. ``rpm * pi / 30`` is the one form used everywhere: it is
bit for bit ``rpm * 2 pi / 60`` (scaling by 2 is exact), so every caller gets the same float.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, TypeVar

import numpy as np

if TYPE_CHECKING:
    import jax

# a Python float, a numpy array or a jax array (also traced) in, the same kind out
T = TypeVar("T", float, np.ndarray, "jax.Array")

RAD_S_PER_RPM = math.pi / 30.0  # 1 RPM in rad/s (2 pi / 60)


def rpm_to_rad_s(rpm: T) -> T:
    """Rotor speed ``rpm`` (revolutions per minute; any shape) -> angular speed, rad/s."""
    return rpm * math.pi / 30


def rad_s_to_rpm(omega: T) -> T:
    """Angular speed ``omega`` (rad/s; any shape) -> rotor speed, revolutions per minute."""
    return omega * 30 / math.pi
