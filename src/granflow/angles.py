"""Critical angles of the model: theta_sed(R) from Eq. (6), theta_ero(R) from Eq. (7), and the regimes.

Both balances have the form kappa(R) Delta E_K(theta, R) = Delta E_B(theta, R') with R cancelling
out of the energies, so each reduces to one equation in the shifted angle
theta' = theta - arctan(mu_eff):

    c sin(theta') + cos(phi_sol - theta') = 1,    c = 2 kappa sin(phi_sol),

that is A sin(theta') + B cos(theta') = 1 with A = c + sin(phi_sol) and B = cos(phi_sol). For c > 0
its left side grows from cos(phi_sol) < 1 at theta' = 0 to 1 + c sin(phi_sol) > 1 at theta' = phi_sol,
monotonically (the gain grows and the barrier shrinks with theta there), so exactly one root lies
in the barrier's domain above arctan(mu_eff). With t = tan(theta'/2) the equation is a quadratic
whose smaller root, written without cancellation, is

    theta' = 2 arctan[(1 - cos phi_sol) / (A + sqrt(c (c + 2 sin phi_sol)))].

For sedimentation kappa = alpha / (1 - alpha) = (N_flu - a) / a; for erosion
kappa = N_flu R / [N_sol (R + 1)], since the barrier is that of the solid grain under R + 1 grains.
"""

from __future__ import annotations

import enum
import math

import numpy as np
from scipy.optimize import brentq

from granflow.cooperativity import n_flu, n_flu_bulk, n_sol
from granflow.checks import check_theta, check_thickness
from granflow.parameters import DEFAULT_PARAMETERS
from granflow.units import as_output, deg, rad

SEDIMENTATION = "sedimentation"
EROSION = "erosion"
KINDS = (SEDIMENTATION, EROSION)


class Regime(enum.IntEnum):
    """Fate of a flowing layer at (theta, R): it thins, stays, or thickens."""

    SEDIMENTATION = -1
    STATIONARY = 0
    EROSION = 1


def _check_kind(kind):
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r} must be one of {KINDS}")


def _thickness_ratio(r):
    """R / (R + 1), equal to 1 at R = inf. [-]"""
    with np.errstate(divide="ignore"):
        return 1.0 / (1.0 + 1.0 / r)


def _kappa(kind, r, nf, params):
    """The factor multiplying Delta E_K in Eq. (6) or Eq. (7). [-]"""
    if kind == SEDIMENTATION:
        return (nf - params.a) / params.a  # alpha / (1 - alpha), Eq. (6)
    return nf / n_sol(params) * _thickness_ratio(r)  # Eq. (7), barrier of R + 1 grains


def _angle_from_kappa(kappa, params):
    """Physical root of c sin(theta') + cos(phi_sol - theta') = 1, as theta in degrees; NaN if none."""
    s = rad(params.phi_sol)
    sin_s = np.sin(s)
    c = 2.0 * sin_s * kappa
    with np.errstate(invalid="ignore"):
        half = 2.0 * np.sin(0.5 * s) ** 2 / (c + sin_s + np.sqrt(c * (c + 2.0 * sin_s)))
        theta = deg(np.arctan(params.mu_eff) + 2.0 * np.arctan(half))
        theta = np.where((c > 0) & (theta <= 90.0), theta, np.nan)
    return theta


def critical_angle(kind, thickness, params=DEFAULT_PARAMETERS):
    """theta_sed(R) or theta_ero(R), in closed form.

    Parameters
    ----------
    kind : {"sedimentation", "erosion"}
        Which balance: Eq. (6) or Eq. (7).
    thickness : array-like
        Fluid-layer thickness R, >= 0; inf gives the large-R limit. NaN propagates. [grain diameters]
    params : ModelParameters

    Returns
    -------
    numeric
        The critical interface angle. [deg] NaN where the model has no solution: see
        :func:`no_solution_reason` and :func:`minimum_thickness`.
    """
    _check_kind(kind)
    check_thickness(thickness)
    r = np.asarray(thickness, dtype=float)
    nf = n_flu(r, params)
    return as_output(_angle_from_kappa(_kappa(kind, r, nf, params), params))


def theta_sed(thickness, params=DEFAULT_PARAMETERS):
    """Sedimentation angle theta_sed(R), root of Eq. (6): below it the lowest fluid layer stops. [deg]"""
    return critical_angle(SEDIMENTATION, thickness, params)


def theta_ero(thickness, params=DEFAULT_PARAMETERS):
    """Erosion angle theta_ero(R), root of Eq. (7): above it the top solid layer starts to flow. [deg]"""
    return critical_angle(EROSION, thickness, params)


def critical_angles(thickness, params=DEFAULT_PARAMETERS):
    """Both angles at once, (theta_sed, theta_ero), sharing one evaluation of N_flu. [deg]"""
    check_thickness(thickness)
    r = np.asarray(thickness, dtype=float)
    nf = n_flu(r, params)
    sed = _angle_from_kappa(_kappa(SEDIMENTATION, r, nf, params), params)
    ero = _angle_from_kappa(_kappa(EROSION, r, nf, params), params)
    return as_output(sed), as_output(ero)


def large_thickness_limits(params=DEFAULT_PARAMETERS):
    """(theta_sed, theta_ero) for R -> inf, where N_flu saturates at its bulk value. [deg]

    Raises ValueError for a custom ansatz that cannot be evaluated at R = inf.
    """
    n_flu_bulk(params)
    return theta_sed(math.inf, params), theta_ero(math.inf, params)


def _kappa_threshold(params):
    """Smallest kappa whose root stays at or below 90 deg (0 when the whole domain fits). [-]"""
    s = math.radians(params.phi_sol)
    room = math.radians(90.0) - math.atan(params.mu_eff)
    if room >= s:
        return 0.0
    # c = (1 - cos(phi_sol - theta')) / sin(theta') puts the root exactly at theta' = room.
    c = (1.0 - math.cos(s - room)) / math.sin(room)
    return c / (2.0 * math.sin(s))


def minimum_thickness(kind, params=DEFAULT_PARAMETERS):
    """Infimum of the thicknesses for which the critical angle exists. [grain diameters]

    For sedimentation the fluid needs N_flu(R) > a (else alpha <= 0); for erosion N_flu(R) > 0. Where
    arctan(mu_eff) + phi_sol > 90 deg, a root above 90 deg also counts as none. Returns inf if no
    thickness is enough. The threshold itself is excluded (the angle is NaN exactly there).
    """
    _check_kind(kind)
    need = _kappa_threshold(params)

    def excess(r):
        return float(_kappa(kind, np.float64(r), n_flu(r, params), params)) - need

    if excess(math.inf) <= 0:
        return math.inf
    if excess(0.0) > 0:
        return 0.0
    hi = 1.0
    while excess(hi) <= 0:
        hi *= 2.0
    return brentq(excess, 0.0, hi, xtol=1e-12, rtol=1e-14)


def no_solution_reason(kind, thickness, params=DEFAULT_PARAMETERS):
    """Why the critical angle is NaN at this thickness, or '' where it exists.

    Returns a str for a scalar thickness, an array of str otherwise.
    """
    _check_kind(kind)
    check_thickness(thickness)
    r = np.asarray(thickness, dtype=float)
    angle = np.asarray(critical_angle(kind, r, params))
    nf = n_flu(r, params)
    r_min = minimum_thickness(kind, params)
    reasons = np.full(r.shape, "", dtype=object)
    if kind == SEDIMENTATION:
        starved = nf <= params.a
        why = (
            f"N_flu(R) <= a = {params.a:g}, so alpha = 1 - a/N_flu <= 0: the collisions take all the "
            f"grain's energy and no flow can last (needs R > {r_min:.6g})"
        )
    else:
        starved = nf <= 0
        why = f"N_flu(R) = 0: there is no fluid layer to carry energy to the solid (needs R > {r_min:.6g})"
    too_steep = f"the balance is met only above 90 deg (needs R > {r_min:.6g})"
    reasons[np.isnan(r)] = "thickness is NaN"
    reasons[~np.isnan(r) & starved] = why
    reasons[~np.isnan(r) & ~starved & np.isnan(angle)] = too_steep
    return reasons.item() if reasons.ndim == 0 else reasons


def regime(theta, thickness, params=DEFAULT_PARAMETERS, *, erodible=True):
    """Which of the three regimes of the phase diagram a layer at (theta, R) is in.

    Parameters
    ----------
    theta : array-like
        Tilt of the solid-fluid interface, in [0, 90]. [deg]
    thickness : array-like
        Fluid-layer thickness R. [grain diameters]
    params : ModelParameters
    erodible : bool
        False for a glued (non-erodible) solid phase, as on an inclined plane: erosion never happens.

    Returns
    -------
    Regime or numpy.ndarray of int
        Regime codes (-1 sedimentation, 0 stationary, 1 erosion).

    Notes
    -----
    Sedimentation (theta < theta_sed, or no theta_sed at all) is tested first: a layer that cannot
    keep its grains moving cannot erode. This matters only just above the minimum thickness, where
    the model gives theta_sed > theta_ero (with the default parameters, R below about 0.6).
    """
    check_theta(theta)
    sed, ero = critical_angles(thickness, params)
    t, sed, ero = np.broadcast_arrays(np.asarray(theta, dtype=float), np.asarray(sed), np.asarray(ero))
    codes = np.full(t.shape, int(Regime.STATIONARY))
    with np.errstate(invalid="ignore"):
        if erodible:
            codes[t > ero] = Regime.EROSION
        codes[np.isnan(sed) | (t < sed)] = Regime.SEDIMENTATION
    return Regime(codes.item()) if codes.ndim == 0 else codes
