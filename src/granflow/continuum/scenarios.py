"""Ready-made set-ups: a heap fed at Q, a mass released on an erodible slope, the DEM heap box.

All lengths in grain diameters d, times in sqrt(d/g), fluxes in d sqrt(g d) per unit width.
"""

from __future__ import annotations

import math

import numpy as np

from granflow.continuum.closures import Closure, rolling_flux, steady_thickness
from granflow.continuum.solver import simulate


def _cells(length, dx):
    if not (math.isfinite(length) and length > 0):
        raise ValueError(f"length = {length!r} must be a finite number > 0 (grain diameters)")
    if not (math.isfinite(dx) and 0 < dx <= length / 3):
        raise ValueError(f"dx = {dx!r} must be > 0 and at most length / 3 = {length / 3:g}")
    n = int(round(length / dx))
    return n, length / n


def _angle(name, value):
    if not (math.isfinite(value) and 0.0 <= value < 90.0):
        raise ValueError(f"{name} = {value!r} must be an angle in [0, 90) deg")
    return math.tan(math.radians(value))


def fed_heap(flux, *, length=100.0, closure=Closure(), bottom="edge", start_angle=35.0, start_flow=False,
             base=0.0, t_end=2000.0, dx=0.5, saves=101, progress=False, method="auto"):
    """A heap fed at its top with flux Q, started as a straight bed at ``start_angle``.

    Parameters
    ----------
    flux : float
        Q >= 0 entering at x = 0. [d sqrt(g d)]
    length : float
        Horizontal length of the heap. [d]
    closure : Closure
    bottom : {"edge", "open", "wall"}
        See :func:`granflow.continuum.solver.simulate`: "edge" an open heap spilling over a drop
        (the bed meets the floor at the bottom), "wall" a closed silo.
    start_angle : float
        Initial bed angle: above the steady angle the heap is approached from above (erosion), below
        it from below (deposition). [deg]
    start_flow : bool
        Start with the steady rolling layer R_Q everywhere (else R = 0: the feed has to reach down).
    base : float
        Bed height at the bottom end at t = 0, above the floor. [d]
    t_end, dx, saves, progress, method
        As in :func:`~granflow.continuum.solver.simulate`. [sqrt(d/g)], [d]

    Returns
    -------
    FlowResult
    """
    n, dx = _cells(length, dx)
    slope = _angle("start_angle", start_angle)
    x = (np.arange(n) + 0.5) * dx
    h0 = base + slope * (length - x)
    r0 = np.full(n, float(steady_thickness(flux, closure.velocity, closure.exponent)) if start_flow else 0.0)
    return simulate(h0, r0, dx, t_end, closure, inflow=flux, bottom=bottom, floor=0.0, saves=saves, progress=progress,
                    method=method)


def released_mass(*, closure=Closure(), slope=23.0, mass=100.0, width=10.0, position=30.0, length=200.0,
                  t_end=1000.0, dx=0.5, saves=101, progress=False, method="auto"):
    """A mass of rolling grains released on a straight erodible bed at ``slope``; free outflow below.

    Parameters
    ----------
    closure : Closure
    slope : float
        Bed angle. Between theta_sed(inf) and theta_ero(inf) the two angles predict a thick mass
        travelling without exchange, where one neutral angle makes it either grow or die. [deg]
    mass : float
        Released amount, integral of R. [d^2]
    width : float
        Length of the released box-shaped layer; its thickness is mass / width. [d]
    position : float
        Upstream end of the released layer. [d]
    length, t_end, dx, saves, progress, method
        Domain length [d], final time [sqrt(d/g)], cell width [d], as in ``simulate``.

    Returns
    -------
    FlowResult
    """
    n, dx = _cells(length, dx)
    tan_b = _angle("slope", slope)
    for name, value in (("mass", mass), ("width", width)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r} must be a finite number > 0")
    if not 0 <= position < length - width:
        raise ValueError(f"position = {position!r} must lie in [0, length - width) = [0, {length - width:g})")
    x = (np.arange(n) + 0.5) * dx
    h0 = tan_b * (length - x) + 5.0
    r0 = np.where((x >= position) & (x < position + width), mass / width, 0.0)
    return simulate(h0, r0, dx, t_end, closure, bottom="open", bottom_slope=tan_b, saves=saves, progress=progress,
                    method=method)


def front_position(result, threshold=0.1):
    """Downstream-most cell with R > threshold at each saved time (NaN once the layer is gone). [d]"""
    out = np.full(len(result.times), np.nan)
    for k, r in enumerate(result.R):
        idx = np.nonzero(r > threshold)[0]
        if idx.size:
            out[k] = result.x[idx[-1]]
    return out


def rolling_mass(result):
    """Integral of R at each saved time. [d^2]"""
    return result.R.sum(axis=1) * result.dx


def dem_box(flux, *, closure=Closure(), length=45.0, height=20.85, feed_length=10.0, t_end=400.0, dx=0.5, saves=81,
            method="auto"):
    """The DEM heap box of ``granflow dem heap``: a flat fill whose exit wall is removed at t = 0.

    The fill (height ``height``, the settled DEM fill) rests on a floor; grains leave over the edge at
    x = length, and the refill adds Q uniformly over x in [0.5, feed_length] as in the DEM deck.

    Parameters
    ----------
    flux : float
        Refill Q per unit width. [d sqrt(g d)]
    closure : Closure
    length, height, feed_length : float
        Box length, fill height, refill region. [d]
    t_end, dx, saves, method
        As in ``simulate``. [sqrt(d/g)], [d]

    Returns
    -------
    FlowResult
    """
    n, dx = _cells(length, dx)
    x = (np.arange(n) + 0.5) * dx
    feed_cells = (x >= 0.5) & (x <= feed_length)
    feed = np.where(feed_cells, flux / (feed_cells.sum() * dx), 0.0)
    return simulate(np.full(n, float(height)), np.zeros(n), dx, t_end, closure, feed=feed, bottom="edge",
                    floor=0.0, saves=saves, method=method)


__all__ = ["dem_box", "fed_heap", "front_position", "released_mass", "rolling_flux", "rolling_mass"]
