"""The one place where angles are wrapped and differenced."""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def wrap(angle):
    """Wrap an angle (rad, scalar or array) into [-pi, pi)."""
    return (np.asarray(angle, dtype=float) + np.pi) % TWO_PI - np.pi


def diff(a, b):
    """Return the shortest signed angle a - b (rad), in [-pi, pi)."""
    return (np.subtract(a, b, dtype=float) + np.pi) % TWO_PI - np.pi


def wrap_scalar(angle: float) -> float:
    """Wrap one float angle (rad) into [-pi, pi) without numpy overhead."""
    return (angle + np.pi) % TWO_PI - np.pi
