"""Closed-form results of the single-angle (BCRE/BRdG) limit, for checking the solver.

Both follow from the equations of :mod:`granflow.continuum.solver` with theta_sed = theta_ero = theta*
and, for the wave, the BRdG linear law Gamma = v_up (tan theta - tan theta*) (Boutreux, Raphael and
de Gennes 1998, where v_up is the speed of the uphill waves).

References: J.-P. Bouchaud, M. E. Cates, J. Ravi Prakash and S. F. Edwards, "A model for the
dynamics of sandpile surfaces", J. Phys. I France 4, 1383 (1994), doi:10.1051/jp1:1994195 (BCRE);
T. Boutreux, E. Raphael and P.-G. de Gennes, "Surface flows of granular materials: a modified
picture for thick avalanches", Phys. Rev. E 58, 4692 (1998), doi:10.1103/PhysRevE.58.4692 (BRdG).
"""

from __future__ import annotations

from granflow.continuum.closures import SINGLE_ANGLE, Closure, steady_thickness


def _single(closure):
    if closure.angles != SINGLE_ANGLE:
        raise ValueError(f"closure.angles = {closure.angles!r}: these results hold for angles='single'")


def open_heap_steady(flux, closure):
    r"""Steady open heap fed at Q: (theta, R) everywhere along it. ([deg], [d])

    Notes
    -----
    In steady state dh/dt = 0 forces Gamma = 0, so with a single threshold the bed lies at
    theta* wherever grains roll, and dq/dx = Gamma = 0 makes the flux uniform, q(R) = Q:
    :math:`R_Q = (Q/u_0)^{1/(n+1)}` (BCRE 1994; BRdG 1998). Independent of the rate law.
    """
    _single(closure)
    return float(closure.theta_star), float(steady_thickness(flux, closure.velocity, closure.exponent))


def uphill_wave(flux, closure):
    r"""Uphill deposition wave filling a closed silo fed at Q: (speed, step height). ([sqrt(g d)], [d])

    Notes
    -----
    With Gamma = v_up (s - s*) (s = -dh/dx = tan theta) the bed obeys
    :math:`\partial_t h = v_{up}(\partial_x h + s^*)` wherever R > 0, so a perturbation of the bed at
    theta* travels uphill at exactly v_up, whatever its amplitude (BRdG 1998). Across the front the
    rolling layer R_Q above is replaced by a raised bed at rest below (R = 0 behind the front); the
    jump condition of the conserved h + R, with flux Q above and 0 below, gives the step
    :math:`\Delta h = R_Q + Q / v_{up}` (BRdG's R v/v_up for v_up << v, plus the layer itself).
    Needs ``deposition="linear"`` with deposition_rate = erosion_rate = v_up and the BRdG scaling.
    """
    _single(closure)
    if closure.deposition != "linear" or closure.scaling != "brdg" or closure.deposition_rate != closure.erosion_rate:
        raise ValueError("uphill_wave needs deposition='linear', scaling='brdg' and deposition_rate == erosion_rate")
    r_q = float(steady_thickness(flux, closure.velocity, closure.exponent))
    v_up = closure.erosion_rate
    return v_up, r_q + flux / v_up


__all__ = ["Closure", "open_heap_steady", "uphill_wave"]
