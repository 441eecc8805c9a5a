"""The effective friction coefficient mu_eff of a material, from its own stop angles.

The paper fixes mu_eff = tan 20 deg for its glass beads and obtains it "by considering that
mu_eff = tan[theta_stop(R -> inf)]" (Supplementary Materials, DEM section [1]_). For grains of one's own,
that limit is read off the material's inclined-plane points: :func:`fit_stop_law` fits the
Pouliquen-type law [2]_

    tan theta_stop(R) = tan theta1 + (tan theta2 - tan theta1) / (1 + R / L)

to them, and ``mu_eff = tan theta1`` with its standard error (:attr:`StopLawFit.mu_eff`). The fit of
xi and D is then made at that mu_eff, instead of silently at the glass beads' value.

:func:`limit_point` turns the same limit into one pseudo-measurement at a thickness where N_flu has
saturated, so that a fit of (xi, D, mu_eff) together, otherwise singular on stop angles alone, is
pinned by the material's own large-R limit (see :func:`granflow.fitting.fit`).

Why this choice: it is the paper's own rule, so xi and D fitted at it are comparable with the paper's
(xi = 4.7, D = 0.94 at tan 20 deg); it uses only the material's stop angles, which a study measures
anyway; and it gives mu_eff an uncertainty of its own, which the study carries into xi and D by
refitting them at mu_eff -+ one sigma. A free mu_eff in the (xi, D) fit is singular on stop angles
alone (the thick points fix theta_sed(inf), which mu_eff, xi and phi_sol move together); the limit
point removes that degeneracy instead of fixing mu_eff by hand.

Limits of the method:

- The law's form carries the extrapolation. The data need points thick enough that theta_stop is
  close to its limit: at least one at R >= :data:`MIN_LIMIT_THICKNESS`, and a fitted L well below the
  thickest R (for the paper's grains on the 20 d x 10 d plane, L = 2.5 d and theta_stop(20.5 d) is
  still 1.5 deg above theta1). theta1 and L are strongly correlated (-0.92 there), and theta1's error
  grows fast when the thickest point is below a few L. A fit that ends at a bound of theta1, or at L's upper bound (a
  limit the points never approach), measures no limit: :func:`check_limit` refuses it.
- A material whose theta_stop(R) does not follow the Pouliquen form (a plateau at small R, a
  non-monotonic curve) gets a theta1 that is the law's, not the data's limit; read chi2/dof.
- The errors are the points' own when given (bracket half-widths and seed spread, which for
  bisection brackets overstate a Gaussian sigma); they are scaled up by sqrt(chi2/dof) when the
  points scatter more, never down, so mu_eff_err is conservative when chi2/dof < 1. On synthetic data
  drawn from the law with Gaussian errors, the recovered mu_eff lies within one sigma of the truth in
  ~72 % of draws and within two in ~97 % (tests/test_friction.py).
- The model's own theta_sed(inf) lies ~0.7 deg above arctan(mu_eff) at the paper's parameters (it
  depends on phi_sol, a and xi), so "mu_eff = tan theta_stop(inf)" is the paper's rule, not an
  identity of the model; the joint fit (mode "joint" of a study) makes the model's theta_sed(inf)
  itself match the limit instead. It is well-posed only where the model can meet the limit and the
  thin layers at once: on the paper-grain table (phi_sol = 23.4 deg, a = 0.5) it runs xi to its
  bound and is refused as singular, one reason the stop limit is the default.

References
----------
.. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of erosion
   and sedimentation processes in dense granular flows", Supplementary Materials.
.. [2] O. Pouliquen, "Scaling laws in granular flows down rough inclined planes", Phys. Fluids 11,
   542 (1999).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares

from granflow import measurements
from granflow.fitting import FitError

#: Thinnest "thick" point the limit needs: at least one stop point at or above it. [d]
MIN_LIMIT_THICKNESS = 10.0
#: Thickness at which :func:`limit_point` places theta_stop(inf): N_flu has saturated there. [d]
LIMIT_THICKNESS = 1.0e6
#: Bounds of the law's parameters: theta1, theta2 [deg], L [d].
LAW_BOUNDS = {"theta1": (0.1, 89.0), "theta2": (0.1, 89.9), "L": (1e-3, 1e4)}


def stop_law(thickness, theta1, theta2, length):
    r"""The Pouliquen-type stop law, theta_stop(R). [deg]

    Parameters
    ----------
    thickness : array-like
        Layer thickness R. [grain diameters]
    theta1, theta2 : float
        Large- and small-thickness limits. [deg]
    length : float
        The law's length L. [grain diameters]

    Notes
    -----
    .. math:: \tan\theta_{stop}(R) = \tan\theta_1 + \frac{\tan\theta_2 - \tan\theta_1}{1 + R/L}
    """
    t1, t2 = math.tan(math.radians(theta1)), math.tan(math.radians(theta2))
    r = np.asarray(thickness, dtype=float)
    return np.degrees(np.arctan(t1 + (t2 - t1) / (1.0 + r / length)))


@dataclasses.dataclass(frozen=True)
class StopLawFit:
    """The stop law fitted to a material's stop angles, and the mu_eff it gives."""

    values: dict  # theta1, theta2 [deg], L [d]
    errors: dict  # one-sigma standard errors, same keys
    covariance: np.ndarray  # over (theta1, theta2, L)
    chi2: float
    dof: int
    n_points: int
    absolute_sigma: bool  # True: the points' theta_err set the weights
    scale: float  # factor applied to the errors: sqrt(chi2/dof) when above 1 (scatter beyond the errors), else 1
    R_max: float  # thickest point [d]
    at_bound: tuple = ()

    @property
    def reduced_chi2(self):
        return self.chi2 / self.dof

    @property
    def theta_limit(self):
        """theta_stop(R -> inf) = theta1. [deg]"""
        return self.values["theta1"]

    @property
    def mu_eff(self):
        """tan theta1, the paper's rule for mu_eff. [-]"""
        return math.tan(math.radians(self.values["theta1"]))

    @property
    def mu_eff_err(self):
        """Standard error of mu_eff, propagated from theta1's: sec^2(theta1) * sigma(theta1) [rad]. [-]"""
        t = math.radians(self.values["theta1"])
        return math.radians(self.errors["theta1"]) / math.cos(t) ** 2

    def theta(self, thickness):
        """The fitted law at `thickness`. [deg]"""
        return stop_law(thickness, self.values["theta1"], self.values["theta2"], self.values["L"])


def fit_stop_law(data, *, min_thickness=MIN_LIMIT_THICKNESS):
    """Fit the stop law to the stop points of `data`; its theta1 gives mu_eff.

    Parameters
    ----------
    data : Measurements
        Only the "stop" points are used; all with theta_err, or none (then the scatter sets them).
    min_thickness : float
        At least one point must be this thick, or the limit is not measured but guessed. [d]

    Returns
    -------
    StopLawFit

    Raises
    ------
    FitError
        Fewer than 4 stop points or 3 distinct thicknesses, no point at R >= min_thickness, some
        points with errors and some without, or a singular fit.

    Notes
    -----
    Least squares in the angle (degrees), weighted by theta_err, with the law's parameters bounded by
    :data:`LAW_BOUNDS`. Standard errors from the Jacobian at the optimum (linearised, so read them as
    such when theta1 and L are strongly correlated); when the points scatter more than their errors say
    (chi2/dof > 1) the errors are scaled up by sqrt(chi2/dof), never down. Without theta_err the scatter
    alone sets them (errors scaled by sqrt(chi2/dof) either way). See the module's notes for the choice
    of the method and its limits, and :func:`check_limit` for a fit that ends at a bound.
    """
    stop = data.select("stop")
    n = len(stop)
    if n < 4 or len(np.unique(stop.R)) < 3:
        raise FitError(f"the stop law needs at least 4 stop points at 3 or more thicknesses; got {n} point(s) "
                       f"at {len(np.unique(stop.R))} thickness(es)")
    if stop.R.max() < min_thickness:
        raise FitError(f"the thickest stop point is at R = {stop.R.max():.3g} d, below {min_thickness:g} d: "
                       "theta_stop(R -> inf) would be extrapolated, not measured; add thicker layers")
    known = np.isfinite(stop.theta_err) & (stop.theta_err > 0)
    if known.any() and not known.all():
        raise FitError("some stop points have theta_err and some do not: give all or none")
    absolute = bool(known.all())
    sigma = stop.theta_err.astype(float) if absolute else np.ones(n)
    names = ("theta1", "theta2", "L")
    lo = np.array([LAW_BOUNDS[k][0] for k in names])
    hi = np.array([LAW_BOUNDS[k][1] for k in names])
    x0 = np.clip([stop.theta.min() - 0.5, stop.theta.max() + 2.0, 2.0], lo * 1.001, hi * 0.999)

    def residuals(x):
        return (stop_law(stop.R, *x) - stop.theta) / sigma

    sol = least_squares(residuals, x0, bounds=(lo, hi), x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    jac = sol.jac
    if np.linalg.matrix_rank(jac, tol=1e-8 * max(1.0, np.abs(jac).max())) < 3:
        raise FitError("the stop points cannot constrain theta1, theta2 and L together (singular Jacobian)")
    chi2_value = float(np.sum(sol.fun**2))
    dof = n - 3
    cov = np.linalg.inv(jac.T @ jac)
    if absolute:
        scale = max(1.0, math.sqrt(chi2_value / dof))
    else:
        scale = math.sqrt(chi2_value / dof)
    cov = cov * scale**2
    err = np.sqrt(np.diag(cov))
    at_bound = tuple(k for k, v in zip(names, sol.x) if any(math.isclose(v, b, rel_tol=1e-6) for b in LAW_BOUNDS[k]))
    return StopLawFit(values=dict(zip(names, map(float, sol.x))), errors=dict(zip(names, map(float, err))),
                      covariance=cov, chi2=chi2_value, dof=dof, n_points=n, absolute_sigma=absolute,
                      scale=scale if absolute else 1.0, R_max=float(stop.R.max()), at_bound=at_bound)


def check_limit(law):
    """Raise FitError unless `law` measures theta_stop(R -> inf): theta1 free of its bounds, and L not at
    its upper bound (a limit the points never approach). L at its lower bound (a flat law: the points
    are at their plateau already) is accepted."""
    bad = [k for k in law.at_bound if k == "theta1" or
           (k == "L" and math.isclose(law.values["L"], LAW_BOUNDS["L"][1], rel_tol=1e-6))]
    if bad:
        raise FitError(f"the stop law's fit ends at a bound of {', '.join(bad)} "
                       f"({', '.join(f'{k} = {law.values[k]:.4g}' for k in bad)}): theta_stop(R -> inf) is not "
                       "measured by these points; add thicker layers")
    return law


def limit_point(law, thickness=LIMIT_THICKNESS):
    """theta_stop(inf) = theta1 +- its error, as one stop point at a thickness where N_flu has saturated.

    Added to a material's stop points, it makes a fit of (xi, D, mu_eff) well-posed: the thin layers
    fix xi and D, the limit fixes mu_eff (through the model's theta_sed(inf)). The point is derived
    from the same data, so the fit's chi2 counts the thick points twice; read its errors as indicative.
    """
    return measurements.make(law.theta_limit, thickness, "stop", law.errors["theta1"],
                             source="theta_stop(R -> inf) from the fitted stop law")
