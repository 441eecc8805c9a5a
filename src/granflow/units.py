"""The one place where angles change units and where array results become scalars again."""

from __future__ import annotations

import numpy as np


def rad(degrees):
    """Degrees (the public convention) to radians (used inside). [rad]"""
    return np.deg2rad(np.asarray(degrees, dtype=float))


def deg(radians):
    """Radians back to degrees. [deg]"""
    return np.rad2deg(radians)


def as_output(value):
    """A Python float for a 0-d result, the array otherwise."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        return arr.item()
    return arr
