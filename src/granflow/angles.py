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
    r"""theta_sed(R) or theta_ero(R), in closed form, from Eq. (6) or Eq. (7) of [1]_.

    Parameters
    ----------
    kind : {"sedimentation", "erosion"}
        Which balance: Eq. (6) or Eq. (7).
    thickness : array-like
        Fluid-layer thickness R, >= 0; inf gives the large-R limit. NaN propagates. [grain diameters]
    params : ModelParameters
        The model's parameters.

    Returns
    -------
    numeric
        The critical interface angle. [deg] NaN where the model has no solution: see
        :func:`no_solution_reason` and :func:`minimum_thickness`.

    Notes
    -----
    Both balances read :math:`\kappa(R)\,\Delta E_K(\theta, R) = \Delta E_B(\theta, R')`, with

    .. math::

        \kappa_{sed} = \frac{\alpha}{1 - \alpha} = \frac{N_{flu}(R) - a}{a}, \qquad
        \kappa_{ero} = \frac{N_{flu}(R)}{N_{sol}} \frac{R}{R + 1},

    where the factor :math:`R / (R + 1)` comes from the erosion barrier being that of the solid
    grain under R + 1 grains, Eq. (7). R cancels out of the energies, and with
    :math:`\theta' = \theta - \arctan\mu_{eff}` and :math:`c = 2 \kappa \sin\varphi_{sol}`
    both become :math:`c \sin\theta' + \cos(\varphi_{sol} - \theta') = 1`, whose physical root is

    .. math::

        \theta' = 2 \arctan \frac{1 - \cos\varphi_{sol}}
        {c + \sin\varphi_{sol} + \sqrt{c (c + 2 \sin\varphi_{sol})}}.

    The paper solves Eqs. (6) and (7) numerically; this closed form is the same root (the tests
    check it against a bracketed root finder). Departures from the paper, deliberate:

    - R is counted vertically, in grain diameters, as in the paper's text; no conversion to a
      thickness normal to the interface is made.
    - Where no root lies in (arctan(mu_eff), 90] deg (kappa <= 0, i.e. N_flu <= a for
      sedimentation, or a root beyond 90 deg), the angle is NaN, a case the paper leaves implicit.
    - theta_ero is the angle the model predicts for a heap's free surface: the DEM and report
      compare it with theta_heap, the paper's identification theta_heap ~ theta_ero.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eqs. (1), (3), (6) and (7).
    """
    _check_kind(kind)
    check_thickness(thickness)
    r = np.asarray(thickness, dtype=float)
    nf = n_flu(r, params)
    return as_output(_angle_from_kappa(_kappa(kind, r, nf, params), params))


def theta_sed(thickness, params=DEFAULT_PARAMETERS):
    r"""Sedimentation angle theta_sed(R), root of Eq. (6) of [1]_: below it the lowest fluid layer stops.

    Parameters
    ----------
    thickness : array-like
        Fluid-layer thickness R, >= 0; inf gives the large-R limit; NaN propagates. [grain diameters]
    params : ModelParameters
        The model's parameters.

    Returns
    -------
    numeric
        theta_sed. [deg] NaN where N_flu(R) <= a (no lasting flow) or the root exceeds 90 deg.

    Notes
    -----
    Eq. (6) is :math:`\frac{\alpha}{1-\alpha} \Delta E_K(\theta_{sed}, R) = \Delta E_B(\theta_{sed}, R)`
    with :math:`\alpha = 1 - a / N_{flu}(R)`; see :func:`critical_angle` for the closed form. The
    paper identifies theta_sed with the stop angle theta_stop of an inclined plane.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eq. (6).
    """
    return critical_angle(SEDIMENTATION, thickness, params)


def theta_ero(thickness, params=DEFAULT_PARAMETERS):
    r"""Erosion angle theta_ero(R), root of Eq. (7) of [1]_: above it the top solid layer starts to flow.

    Parameters
    ----------
    thickness : array-like
        Fluid-layer thickness R, >= 0; inf gives the large-R limit; NaN propagates. [grain diameters]
    params : ModelParameters
        The model's parameters.

    Returns
    -------
    numeric
        theta_ero. [deg] NaN where N_flu(R) = 0 or the root exceeds 90 deg.

    Notes
    -----
    Eq. (7) is :math:`\frac{N_{flu}}{N_{sol}} \Delta E_K(\theta_{ero}, R) = \Delta E_B(\theta_{ero}, R + 1)`
    with :math:`N_{sol} = \xi`; see :func:`critical_angle` for the closed form. The paper identifies
    theta_ero with the heap angle theta_heap, and so does granflow's confrontation with DEM heaps.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eq. (7).
    """
    return critical_angle(EROSION, thickness, params)


def critical_angles(thickness, params=DEFAULT_PARAMETERS):
    """Both critical angles at once, (theta_sed, theta_ero), sharing one evaluation of N_flu.

    Parameters
    ----------
    thickness : array-like
        Fluid-layer thickness R, >= 0; inf gives the large-R limit; NaN propagates. [grain diameters]
    params : ModelParameters
        The model's parameters.

    Returns
    -------
    tuple of numeric
        (theta_sed, theta_ero) [deg], each NaN where that balance has no root.

    Notes
    -----
    Eqs. (6) and (7); see :func:`critical_angle`.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eqs. (6) and (7).
    """
    check_thickness(thickness)
    r = np.asarray(thickness, dtype=float)
    nf = n_flu(r, params)
    sed = _angle_from_kappa(_kappa(SEDIMENTATION, r, nf, params), params)
    ero = _angle_from_kappa(_kappa(EROSION, r, nf, params), params)
    return as_output(sed), as_output(ero)


def large_thickness_limits(params=DEFAULT_PARAMETERS):
    """(theta_sed, theta_ero) for R -> inf, where N_flu saturates at its bulk value xi.

    Parameters
    ----------
    params : ModelParameters
        The model's parameters.

    Returns
    -------
    tuple of float
        (theta_sed(inf), theta_ero(inf)). [deg]

    Raises
    ------
    ValueError
        For a custom ansatz that cannot be evaluated at R = inf or does not saturate.

    Notes
    -----
    The paper observes that theta_sed(inf) lies close to arctan(mu_eff) while theta_ero(inf) is
    clearly above it (text after Eq. (7) in [1]_).

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows".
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
    """Infimum of the thicknesses for which the critical angle exists.

    Parameters
    ----------
    kind : {"sedimentation", "erosion"}
        Which balance: Eq. (6) or Eq. (7) of [1]_.
    params : ModelParameters
        The model's parameters.

    Returns
    -------
    float
        The threshold thickness [grain diameters]; inf if no thickness is enough, 0 if every one is.

    Notes
    -----
    For sedimentation the fluid needs N_flu(R) > a (else alpha <= 0); for erosion N_flu(R) > 0. Where
    arctan(mu_eff) + phi_sol > 90 deg, a root above 90 deg also counts as none. The threshold itself
    is excluded (the angle is NaN exactly there). The paper does not discuss this domain; it is the
    edge of validity of Eqs. (6) and (7), found with a bracketed root finder.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows".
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

    Parameters
    ----------
    kind : {"sedimentation", "erosion"}
        Which balance.
    thickness : array-like
        Fluid-layer thickness R, >= 0. [grain diameters]
    params : ModelParameters
        The model's parameters.

    Returns
    -------
    str or numpy.ndarray of str
        A str for a scalar thickness, an array of str otherwise.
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
    r"""Which of the three regimes of the phase diagram of [1]_ a layer at (theta, R) is in.

    Parameters
    ----------
    theta : array-like
        Tilt of the solid-fluid interface, in [0, 90]; NaN propagates. [deg]
    thickness : array-like
        Fluid-layer thickness R, >= 0; NaN propagates. [grain diameters]
    params : ModelParameters
        The model's parameters.
    erodible : bool
        False for a glued (non-erodible) solid phase, as on an inclined plane: erosion never happens.

    Returns
    -------
    Regime, float or numpy.ndarray of float
        For scalar input a :class:`Regime`, or ``nan`` where theta or R is NaN. For array input a
        float array of regime codes (-1.0 sedimentation, 0.0 stationary, 1.0 erosion) with NaN
        where theta or R is NaN (NaN in, NaN out; compare codes with ``Regime`` members).

    Notes
    -----
    Sedimentation where :math:`\theta < \theta_{sed}(R)`, erosion where
    :math:`\theta > \theta_{ero}(R)` on an erodible bed, stationary flow in between (text after
    Eqs. (6) and (7) of [1]_). Sedimentation (theta < theta_sed, or no theta_sed at all) is tested
    first: a layer that cannot keep its grains moving cannot erode. This matters only just above the
    minimum thickness, where the model gives theta_sed > theta_ero (with the default parameters, R
    below about 0.6); the paper's diagram starts at R = 1 and does not meet the case.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eqs. (6) and (7).
    """
    check_theta(theta)
    sed, ero = critical_angles(thickness, params)
    t, r, sed, ero = np.broadcast_arrays(
        np.asarray(theta, dtype=float), np.asarray(thickness, dtype=float), np.asarray(sed), np.asarray(ero)
    )
    codes = np.full(t.shape, float(Regime.STATIONARY))
    with np.errstate(invalid="ignore"):
        if erodible:
            codes[t > ero] = Regime.EROSION
        codes[np.isnan(sed) | (t < sed)] = Regime.SEDIMENTATION
    codes[np.isnan(t) | np.isnan(r)] = np.nan  # no value in, no regime out
    if codes.ndim == 0:
        code = codes.item()
        return math.nan if math.isnan(code) else Regime(int(code))
    return codes
