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


def vertical_thickness(normal, theta):
    """A layer thickness measured normal to its surface, counted vertically instead. [d]

    The model's R is counted vertically (Soulard et al.: "in number of grains and counted
    vertically"); DEM profiles, the inclined plane's settled layer and published stop laws measure
    normal to the surface or plane. This is the one conversion granflow makes, before any comparison
    or fit: R_vertical = h_normal / cos(theta).

    Parameters
    ----------
    normal : array-like
        Thickness normal to the surface. [d]
    theta : array-like
        Inclination of the surface. [deg]

    Returns
    -------
    numeric
        Vertical thickness. [d]
    """
    return as_output(np.asarray(normal, dtype=float) / np.cos(rad(theta)))
