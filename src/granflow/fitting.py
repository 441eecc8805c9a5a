"""Fitting the model's free parameters to measured critical angles, with honest uncertainties.

Stop angles are compared with theta_sed(R), heap angles with theta_ero(R). The optimizer is
scipy.optimize.least_squares (trust-region reflective, with bounds); standard errors and correlations
come from its Jacobian, a bootstrap over the points gives intervals, and an information criterion
compares models on the same data. Points with a known theta_err are weighted by it; where no error is
known every point has the same weight and the errors are scaled by the residual scatter.

Points where the model has no angle at the best parameters (e.g. a stop point thinner than the
minimum thickness, N_flu <= a) are excluded from the fit and counted in the result
(:attr:`FitResult.n_excluded`); they never enter chi2 as a made-up residual.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import chi2

from granflow.angles import theta_ero, theta_sed
from granflow.cooperativity import n_flu
from granflow.parameters import DEFAULT_PARAMETERS

#: Parameters that can be fitted, with their bounds (the model's physical ranges, kept off the edges).
BOUNDS = {"xi": (1e-3, 1e3), "D": (0.05, 10.0), "phi_sol": (1.0, 60.0), "mu_eff": (1e-3, 5.0), "a": (1e-3, 0.999)}
#: Residual, in degrees, that steers the optimizer away from parameters where a point has no angle
#: (N_flu <= a, or a root beyond 90 deg). It only shapes the search: a point still unsolved at the
#: optimum is excluded and counted, never scored with it.
NO_SOLUTION_PENALTY = 30.0
#: Most bootstrap refits one fit runs.
MAX_BOOTSTRAP = 100_000
#: Most rounds of "fit, exclude the points left without an angle, refit".
MAX_EXCLUSION_ROUNDS = 5


class FitError(ValueError):
    """The data cannot constrain the parameters asked for."""


@dataclasses.dataclass(frozen=True)
class FitResult:
    """Best values, uncertainties and goodness of fit of one fit."""

    names: tuple
    values: dict
    errors: dict
    correlation: np.ndarray
    bootstrap: dict  # name -> (2.5 %, 97.5 %) interval, empty if not asked
    residuals: np.ndarray  # model - data [deg], one per input point; NaN for excluded points
    chi2: float
    dof: int
    reduced_chi2: float
    p_value: float  # NaN when errors were not given (the scatter sets them)
    aic: float
    bic: float
    n_points: int  # points used in the fit (input points less the excluded ones)
    absolute_sigma: bool
    params: object  # the fitted ModelParameters
    at_bound: tuple = ()  # names whose best value sits on a bound of BOUNDS: not a real optimum
    excluded: np.ndarray = None  # bool, one per input point: True where the model has no angle at the optimum

    @property
    def n_excluded(self):
        """Input points left out because the model has no angle there at the best parameters."""
        return 0 if self.excluded is None else int(np.count_nonzero(self.excluded))

    @property
    def rms(self):
        """Root-mean-square residual over the points used. [deg]"""
        used = self.residuals[np.isfinite(self.residuals)]
        return float(np.sqrt(np.mean(used**2))) if used.size else math.nan


def model_angles(data, params):
    """theta_sed for stop points and theta_ero for heap points, in the order of `data`. [deg]"""
    out = np.empty(len(data))
    stop = data.kind == "stop"
    out[stop] = np.atleast_1d(theta_sed(data.R[stop], params)) if stop.any() else []
    out[~stop] = np.atleast_1d(theta_ero(data.R[~stop], params)) if (~stop).any() else []
    return out


def _sigma(data):
    known = np.isfinite(data.theta_err) & (data.theta_err > 0)
    if known.all():
        return data.theta_err.astype(float), True
    if known.any():
        raise FitError("some points have theta_err and some do not: give all or none")
    return np.ones(len(data)), False


def _information(chi2_value, n, k, absolute):
    """AIC and BIC; with unknown errors, from the Gaussian likelihood of the residual sum of squares."""
    base = chi2_value if absolute else n * math.log(max(chi2_value, 1e-300) / n)
    return base + 2 * k, base + k * math.log(n)


def _check_constrained(data, names, params):
    n, k = len(data), len(names)
    if n <= k:
        raise FitError(f"too few points: {n} point(s) for {k} free parameter(s) ({', '.join(names)}); need more than {k}")
    if {"xi", "D"} <= set(names) and np.all(data.kind == "heap"):
        raise FitError(
            "heap angles alone cannot fix xi and D together: with N_sol = xi, theta_ero depends on them only "
            "through the cooperative length xi^(1/D); add stop angles or fix one of them"
        )
    if {"xi", "D"} & set(names):
        saturation = n_flu(data.R, params) / params.xi
        if np.all(saturation > 0.99):
            raise FitError(
                f"every thickness (R >= {data.R.min():.3g}) is in the saturated regime, N_flu > 99 % of xi: "
                "the data cannot constrain xi and D; add thin layers"
            )


def fit(data, names=("xi", "D"), params=DEFAULT_PARAMETERS, *, bootstrap=0, seed=0):
    r"""Fit the named parameters of `params` to `data` (stop and/or heap points).

    Parameters
    ----------
    data : Measurements
    names : sequence of str
        Free parameters, among xi, D, phi_sol, mu_eff, a; the others stay at `params`.
    params : ModelParameters
        Starting point and fixed values.
    bootstrap : int
        Number of bootstrap refits (resampling points with replacement); 0 for none.
    seed : int
        Seed of the bootstrap's random numbers.

    Returns
    -------
    FitResult
        Best values, standard errors, goodness of fit; points without a model angle at the optimum
        are in ``excluded`` and counted by ``n_excluded``.

    Raises
    ------
    FitError
        Too few points, or points that cannot constrain the parameters (all saturated, or a singular
        Jacobian at the optimum).

    Notes
    -----
    Minimises :math:`\chi^2 = \sum_i [(\theta_{model}(R_i) - \theta_i) / \sigma_i]^2` with
    :math:`\theta_{model} = \theta_{sed}` (Eq. (6) of [1]_) for stop points and
    :math:`\theta_{ero}` (Eq. (7)) for heap points, the paper's identifications
    :math:`\theta_{stop} \simeq \theta_{sed}` and :math:`\theta_{heap} \simeq \theta_{ero}`.
    A point without a model angle at the optimum is excluded and the fit is redone on the rest.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows".
    """
    names = tuple(names)
    unknown = [n for n in names if n not in BOUNDS]
    if unknown:
        raise ValueError(f"cannot fit {unknown}: choose among {sorted(BOUNDS)}")
    if isinstance(bootstrap, bool) or not isinstance(bootstrap, numbers.Integral) or not 0 <= bootstrap <= MAX_BOOTSTRAP:
        raise ValueError(f"bootstrap = {bootstrap!r} must be a whole number in [0, MAX_BOOTSTRAP = {MAX_BOOTSTRAP}]")
    excluded = np.zeros(len(data), dtype=bool)
    for _ in range(MAX_EXCLUSION_ROUNDS):
        used = data.subset(~excluded)
        _check_constrained(used, names, params)
        sigma, absolute = _sigma(used)
        best = _least_squares(used, names, params, sigma)
        unsolved = np.isnan(model_angles(used, best))
        if not unsolved.any():
            break
        excluded[np.flatnonzero(~excluded)[unsolved]] = True
    else:
        raise FitError(f"the model still has no angle at {np.count_nonzero(unsolved)} point(s) after "
                       f"{MAX_EXCLUSION_ROUNDS} rounds of excluding them")
    residuals_used = model_angles(used, best) - used.theta
    jac = _jacobian(used, names, best, sigma)
    if np.linalg.matrix_rank(jac, tol=1e-8 * max(1.0, np.abs(jac).max())) < len(names):
        raise FitError(f"the data cannot constrain {', '.join(names)} together (singular Jacobian at the optimum)")
    chi2_value = float(np.sum((residuals_used / sigma) ** 2))
    n = len(used)
    dof = n - len(names)
    cov = np.linalg.pinv(jac.T @ jac)
    if not absolute:
        cov *= chi2_value / dof
    err = np.sqrt(np.diag(cov))
    corr = cov / np.outer(err, err)
    p_value = float(chi2.sf(chi2_value, dof)) if absolute else math.nan
    aic, bic = _information(chi2_value, n, len(names), absolute)
    intervals = _bootstrap(used, names, best, bootstrap, seed) if bootstrap else {}
    residuals = np.full(len(data), np.nan)
    residuals[~excluded] = residuals_used
    return FitResult(
        names=names, values={n: getattr(best, n) for n in names}, errors=dict(zip(names, err.tolist())),
        correlation=corr, bootstrap=intervals, residuals=residuals, chi2=chi2_value, dof=dof,
        reduced_chi2=chi2_value / dof, p_value=p_value, aic=aic, bic=bic, n_points=n,
        absolute_sigma=absolute, params=best,
        at_bound=tuple(n for n in names if any(math.isclose(getattr(best, n), b, rel_tol=1e-6) for b in BOUNDS[n])),
        excluded=excluded,
    )


def _with(params, names, x):
    return params.replace(**{n: float(v) for n, v in zip(names, x)})


def _residual_vector(x, data, names, params, sigma):
    try:
        p = _with(params, names, x)
    except ValueError:
        return np.full(len(data), NO_SOLUTION_PENALTY * 10.0)
    r = model_angles(data, p) - data.theta
    return np.nan_to_num(r, nan=NO_SOLUTION_PENALTY) / sigma


def _least_squares(data, names, params, sigma):
    x0 = np.array([getattr(params, n) for n in names], dtype=float)
    lo = np.array([BOUNDS[n][0] for n in names])
    hi = np.array([BOUNDS[n][1] for n in names])
    x0 = np.clip(x0, lo * 1.001, hi * 0.999)
    sol = least_squares(_residual_vector, x0, bounds=(lo, hi), args=(data, names, params, sigma),
                        x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return _with(params, names, sol.x)


def _jacobian(data, names, params, sigma):
    """Central-difference Jacobian of the weighted residuals at the optimum."""
    x = np.array([getattr(params, n) for n in names], dtype=float)
    cols = []
    for i, name in enumerate(names):
        h = 1e-6 * max(1.0, abs(x[i]))
        up, down = x.copy(), x.copy()
        up[i] += h
        down[i] -= h
        cols.append((_residual_vector(up, data, names, params, sigma)
                     - _residual_vector(down, data, names, params, sigma)) / (2 * h))
    return np.column_stack(cols)


def _bootstrap(data, names, best, count, seed):
    rng = np.random.default_rng(seed)
    samples = []
    for _ in range(count):
        pick = rng.integers(0, len(data), len(data))
        sub = data.subset(pick)
        if len(np.unique(sub.R)) <= len(names):
            continue
        sigma, _ = _sigma(sub)
        try:
            p = _least_squares(sub, names, best, sigma)
        except ValueError:
            continue
        samples.append([getattr(p, n) for n in names])
    if len(samples) < max(10, count // 2):
        return {}
    s = np.array(samples)
    return {n: (float(np.percentile(s[:, i], 2.5)), float(np.percentile(s[:, i], 97.5))) for i, n in enumerate(names)}


def compare_ansatz(data, forms, names=("xi", "D"), params=DEFAULT_PARAMETERS):
    """Fit each N_flu form in turn; returns {form: FitResult} (lowest AIC best)."""
    return {form: fit(data, names, params.replace(ansatz=form)) for form in forms}


@dataclasses.dataclass(frozen=True)
class ConstantAngles:
    """A model of constant angles: one neutral angle for both kinds (BCRE), or one per kind."""

    values: dict  # "all" or "stop"/"heap" -> angle [deg]
    residuals: np.ndarray
    chi2: float
    aic: float
    bic: float
    k: int


def fit_constant_angles(data, *, per_kind=False):
    """Best constant angle(s): BCRE's single neutral angle theta* (per_kind False), or one per kind.

    With the same weighting as :func:`fit`, so their AIC compare with the model's on the same data.
    """
    sigma, absolute = _sigma(data)
    w = 1.0 / sigma**2
    groups = {"stop": data.kind == "stop", "heap": data.kind == "heap"} if per_kind else {"all": np.ones(len(data), bool)}
    groups = {k: m for k, m in groups.items() if m.any()}
    values, model = {}, np.empty(len(data))
    for key, mask in groups.items():
        values[key] = float(np.sum(w[mask] * data.theta[mask]) / np.sum(w[mask]))
        model[mask] = values[key]
    residuals = model - data.theta
    chi2_value = float(np.sum((residuals / sigma) ** 2))
    k = len(groups)
    aic, bic = _information(chi2_value, len(data), k, absolute)
    return ConstantAngles(values=values, residuals=residuals, chi2=chi2_value, aic=aic, bic=bic, k=k)
