"""Closures of the depth-averaged model: exchange thresholds, exchange rates, rolling-layer velocity.

Units inside the continuum package: lengths in grain diameters d, times in sqrt(d/g), so speeds are
in sqrt(g d) and the exchange rate Gamma in d per sqrt(d/g). Angles are degrees at the public
boundary; the solver works with slopes s = tan(theta) of the static bed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from granflow.angles import critical_angles
from granflow.cooperativity import n_flu
from granflow.energy import barrier_energy, collision_ratio, fixed_point_energy, kinetic_gain
from granflow.parameters import DEFAULT_PARAMETERS, ModelParameters

TWO_ANGLES = "two"
SINGLE_ANGLE = "single"
ANGLE_MODELS = (TWO_ANGLES, SINGLE_ANGLE)
#: Deposition laws: from the grain's cycles to arrest (the model's own), or linear in the slope deficit.
DEPOSITION_LAWS = ("cycles", "linear")
#: How a linear rate scales with the rolling thickness: BRdG (independent of R) or BCRE (proportional to R).
SCALINGS = ("brdg", "bcre")

#: Thickness grid on which the thresholds are tabulated for the solver. [d]
_TABLE_R = np.linspace(0.0, 60.0, 2401)


def _positive(name, value, *, allow_zero=False):
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if not ok or not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} = {value!r} must be a finite number {bound}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class Closure:
    """Everything the depth-averaged equations need besides the fields: thresholds, rates, velocity.

    Parameters
    ----------
    params : ModelParameters
        The microscopic model giving theta_sed(R) and theta_ero(R) (two-angle closure) and the
        grain-cycle dynamics (``deposition="cycles"``).
    angles : {"two", "single"}
        "two": erosion above theta_ero(R), deposition below theta_sed(R), none in between (this model).
        "single": the BCRE/BRdG neutral angle, theta_sed = theta_ero = ``theta_star``.
    theta_star : float, optional
        Neutral angle of the single-angle closure, in (0, 90). [deg] Required with ``angles="single"``.
    erosion_rate : float
        v_ero > 0: Gamma = v_ero (tan theta - tan theta_ero) above theta_ero (times R for the BCRE
        scaling). [sqrt(g d)] (BCRE scaling: [sqrt(g/d)]) Not given by the model: fitted.
    deposition : {"cycles", "linear"}
        "cycles": one grain layer stops per arrest time of :func:`arrest_time` (the model's grain
        cycles, no free parameter at ``deposition_rate = 1``); "linear": Gamma = v_dep
        (tan theta - tan theta_sed) below theta_sed, like the erosion law.
    deposition_rate : float
        k_dep (cycles law, dimensionless, 1 = the model's value) or v_dep (linear law, same units as
        ``erosion_rate``).
    scaling : {"brdg", "bcre"}
        Linear laws: independent of R (Boutreux, Raphael & de Gennes 1998) or proportional to R
        (Bouchaud, Cates, Ravi Prakash & Edwards 1994).
    velocity : float
        u0 in the depth-averaged velocity u(R) = u0 R^n. [sqrt(g d)]
    exponent : float
        n >= 0: 0 is the BCRE constant velocity, 1 a constant shear rate, 1.5 Bagnold. [-]
    r_floor : float
        Thresholds at R < r_floor are those at r_floor (the model has no theta_sed below R = 0.58 and
        gives theta_sed > theta_ero there); 1 d by default. [d]

    Notes
    -----
    Defaults: the velocity law fitted to this project's DEM heaps (``granflow.continuum.dem``, R counted
    vertically): n = 0.75 (the free fit gives 0.79 +- 0.09; a whole number of quarters keeps the
    compiled solver on its fast power) and u0 = 0.155 fitted at that n (0.155 +- 0.004; R and Q of the
    four steady heaps at L = 45 d); erosion_rate = 2.1 sqrt(g d), fitted to the six DEM heap transients
    (2.14 +- 0.05, the weighted mean's error scaled by sqrt(chi^2/dof) = 1.6; run-to-run spread 0.42,
    Q = 6000/s an outlier at 3.2; ``data/continuum/dem_fit.json``).
    """

    params: ModelParameters = DEFAULT_PARAMETERS
    angles: str = TWO_ANGLES
    theta_star: float | None = None
    erosion_rate: float = 2.1
    deposition: str = "cycles"
    deposition_rate: float = 1.0
    scaling: str = "brdg"
    velocity: float = 0.155
    exponent: float = 0.75
    r_floor: float = 1.0

    def __post_init__(self):
        if self.angles not in ANGLE_MODELS:
            raise ValueError(f"angles = {self.angles!r} must be one of {ANGLE_MODELS}")
        if self.deposition not in DEPOSITION_LAWS:
            raise ValueError(f"deposition = {self.deposition!r} must be one of {DEPOSITION_LAWS}")
        if self.scaling not in SCALINGS:
            raise ValueError(f"scaling = {self.scaling!r} must be one of {SCALINGS}")
        if self.angles == SINGLE_ANGLE:
            if self.theta_star is None or not 0.0 < float(self.theta_star) < 90.0:
                raise ValueError(f"theta_star = {self.theta_star!r} must be an angle in (0, 90) deg for angles='single'")
            if self.deposition == "cycles":
                raise ValueError("deposition = 'cycles' needs the two-angle closure (theta_sed from the model); "
                                 "use deposition='linear' with angles='single'")
        for name in ("erosion_rate", "deposition_rate", "velocity", "r_floor"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        object.__setattr__(self, "exponent", _positive("exponent", self.exponent, allow_zero=True))
        if not isinstance(self.params, ModelParameters):
            raise ValueError(f"params = {self.params!r} must be a ModelParameters")

    def replace(self, **changes):
        """A copy with some values changed, validated again."""
        return dataclasses.replace(self, **changes)

    def label(self):
        """Short description for legends and tables."""
        if self.angles == SINGLE_ANGLE:
            return rf"single angle $\theta^*$ = {self.theta_star:.1f}$^\circ$"
        return "two angles"


def rolling_velocity(thickness, velocity=0.155, exponent=0.75):
    """Depth-averaged velocity of the rolling layer, u(R) = u0 R^n. [sqrt(g d)]

    Parameters
    ----------
    thickness : array-like
        Rolling-layer thickness R >= 0, counted vertically. [d]
    velocity : float
        u0. [sqrt(g d)]
    exponent : float
        n: 0 BCRE (constant), 1 constant shear rate, 1.5 Bagnold (u ~ sqrt(g d) (R/d)^{3/2}). [-]

    Returns
    -------
    numpy.ndarray
        u(R). [sqrt(g d)]
    """
    r = np.asarray(thickness, dtype=float)
    return velocity * np.power(r, exponent)


def rolling_flux(thickness, velocity=0.155, exponent=0.75):
    """Flux of the rolling layer q(R) = u(R) R = u0 R^(n+1) per unit width. [d sqrt(g d)]"""
    r = np.asarray(thickness, dtype=float)
    return velocity * np.power(r, exponent + 1.0)


def steady_thickness(flux, velocity=0.155, exponent=0.75):
    """R that carries a flux q: the inverse of :func:`rolling_flux`. [d]"""
    q = np.asarray(flux, dtype=float)
    return np.power(q / velocity, 1.0 / (exponent + 1.0))


def threshold_angles(thickness, closure):
    """(theta_sed, theta_ero) the closure uses at thickness R, R floored at ``closure.r_floor``. [deg]"""
    r = np.maximum(np.asarray(thickness, dtype=float), closure.r_floor)
    if closure.angles == SINGLE_ANGLE:
        star = np.full(r.shape, float(closure.theta_star))
        return star, star.copy()
    sed, ero = critical_angles(r, closure.params)
    return np.asarray(sed, dtype=float), np.asarray(ero, dtype=float)


def threshold_table(closure):
    """(R grid, tan theta_sed, tan theta_ero) tabulated for fast interpolation in the solver."""
    sed, ero = threshold_angles(_TABLE_R, closure)
    return _TABLE_R, np.tan(np.radians(sed)), np.tan(np.radians(ero))


def _band_energy(r, params):
    """(alpha, E0) at thickness R: the collision ratio and the fixed-point energy at theta_ero(R). [-], [m g d]"""
    alpha = np.asarray(collision_ratio(np.asarray(n_flu(r, params)), a=params.a), dtype=float)
    _, ero = critical_angles(r, params)
    gain = np.asarray(kinetic_gain(np.asarray(ero), r, mu_eff=params.mu_eff, phi_sol=params.phi_sol))
    return alpha, np.asarray(fixed_point_energy(alpha, gain), dtype=float)


def _cycles_from_parts(theta, r, alpha, e0, params):
    """n_c of :func:`arrest_cycles` given alpha(R) and E0(R)."""
    kw = {"mu_eff": params.mu_eff, "phi_sol": params.phi_sol}
    e_inf = np.asarray(fixed_point_energy(alpha, np.asarray(kinetic_gain(theta, r, **kw))), dtype=float)
    barrier = np.asarray(barrier_energy(theta, r, **kw), dtype=float)
    out = np.full(np.shape(theta), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        valid = np.isfinite(e0) & (alpha > 0) & (alpha < 1)
        never = valid & (e_inf >= barrier)
        at_once = valid & ~never & (barrier >= e0)
        relax = valid & ~never & ~at_once
        out[never] = np.inf
        out[at_once] = 0.0
        ratio = (barrier[relax] - e_inf[relax]) / (e0[relax] - e_inf[relax])
        out[relax] = np.log(ratio) / np.log(alpha[relax])  # Eq. (5) iterated, solved for n
    return out


def _cycle_time_from_energy(e0, params):
    with np.errstate(invalid="ignore", divide="ignore"):
        return 2.0 * math.radians(params.phi_sol) / np.sqrt(2.0 * e0)


def arrest_cycles(theta, thickness, params=DEFAULT_PARAMETERS):
    r"""Cycles a grain of a layer leaving the stationary band needs to stop, from Eq. (5) in closed form.

    The grain arrives with the fixed-point energy of a stationary layer at the top of the band,
    E0 = E_inf(theta_ero(R), R); at the angle theta < theta_sed(R) its energy relaxes geometrically
    towards the lower fixed point E_inf(theta, R), and it stops at the first cycle whose barrier
    Delta E_B(theta, R) it cannot climb.

    Parameters
    ----------
    theta : array-like
        Interface angle. Angles below 0 are treated as 0 (the grain stops at once there). [deg]
    thickness : array-like
        Rolling thickness R, > 0. [d]
    params : ModelParameters

    Returns
    -------
    numpy.ndarray
        n_c >= 0, real valued: the first cycle n with E_n < Delta E_B is ceil(n_c) (the index
        :func:`granflow.dynamics.grain_cycles` reports as ``stop_cycle``). inf where the grain never
        stops (theta >= theta_sed), NaN where the model has no angle.

    Notes
    -----
    With E_n = E_inf + (E0 - E_inf) alpha^n (Eq. 5 iterated),

    .. math::
        n_c = \frac{\ln[(\Delta E_B - E_\infty)/(E_0 - E_\infty)]}{\ln\alpha}

    for E_inf < Delta E_B < E0, 0 for Delta E_B >= E0. It diverges logarithmically as theta rises to
    theta_sed: the deposition rate it gives goes continuously to 0 at the threshold.
    """
    t = np.clip(np.asarray(theta, dtype=float), 0.0, 90.0)
    t, r = np.broadcast_arrays(t, np.asarray(thickness, dtype=float))
    alpha, e0 = _band_energy(r, params)
    return _cycles_from_parts(t, r, alpha, e0, params)


def cycle_time(thickness, params=DEFAULT_PARAMETERS):
    """Duration of one cycle (-phi_sol to +phi_sol) at the energy E0 a grain of the band carries. [sqrt(d/g)]

    tau = 2 phi_sol / phi_dot with m d^2 phi_dot^2 / 2 = E0 = E_inf(theta_ero(R), R). The grain's
    speed change within the cycle and between cycles is neglected (a closure, not the model).
    """
    _, e0 = _band_energy(np.asarray(thickness, dtype=float), params)
    return _cycle_time_from_energy(e0, params)


def arrest_time(theta, thickness, params=DEFAULT_PARAMETERS):
    """Time for a grain of the rolling layer to stop below theta_sed: (n_c + 1) cycle times. [sqrt(d/g)]

    inf at and above theta_sed(R) (no deposition). See :func:`arrest_cycles` and :func:`cycle_time`.
    """
    return (arrest_cycles(theta, thickness, params) + 1.0) * cycle_time(thickness, params)


def deposition_rate_cycles(theta, thickness, params=DEFAULT_PARAMETERS, *, k_dep=1.0):
    """Deposition rate of the cycles law: k_dep grain layers per arrest time, >= 0. [d / sqrt(d/g)]

    The paper's layer rule (below theta_sed the lowest fluid layer stops) made a rate with the time
    the grain dynamics of Eq. (5) takes to stop a grain; k_dep = 1 is the model's value.
    """
    with np.errstate(divide="ignore"):
        return k_dep / arrest_time(theta, thickness, params)


class CyclesTable:
    """alpha(R), E0(R) and the cycle time tabulated once, for the solver's deposition step."""

    def __init__(self, params, r_floor, grid=None):
        self.params = params
        self.grid = np.linspace(r_floor, 60.0, 2401) if grid is None else grid
        self.alpha, self.e0 = _band_energy(self.grid, params)
        self.tau = _cycle_time_from_energy(self.e0, params)

    def rate(self, theta, r, k_dep=1.0):
        """Same as :func:`deposition_rate_cycles` with alpha, E0, tau interpolated in R. [d / sqrt(d/g)]"""
        t = np.clip(theta, 0.0, 90.0)
        alpha = np.interp(r, self.grid, self.alpha)
        e0 = np.interp(r, self.grid, self.e0)
        tau = np.interp(r, self.grid, self.tau)
        with np.errstate(divide="ignore", invalid="ignore"):
            return k_dep / ((_cycles_from_parts(t, r, alpha, e0, self.params) + 1.0) * tau)


def exchange_rate(theta, thickness, closure):
    """Gamma(theta, R): > 0 erosion (bed to rolling layer), < 0 deposition, 0 in the stationary band.

    Parameters
    ----------
    theta : array-like
        Local angle of the static bed. [deg]
    thickness : array-like
        Rolling thickness R >= 0. [d]
    closure : Closure

    Returns
    -------
    numpy.ndarray
        Gamma. [d / sqrt(d/g)] Deposition is 0 where R = 0 (nothing to deposit); the solver also
        caps it at the rolling grains present.
    """
    t, r = np.broadcast_arrays(np.asarray(theta, dtype=float), np.asarray(thickness, dtype=float))
    sed, ero = threshold_angles(r, closure)
    s = np.tan(np.radians(t))
    scale = r if closure.scaling == "bcre" else 1.0
    gamma = np.zeros(t.shape)
    up = t > ero
    gamma = np.where(up, closure.erosion_rate * (s - np.tan(np.radians(ero))) * scale, gamma)
    down = (t < sed) & (r > 0)
    if closure.deposition == "linear":
        gamma = np.where(down, closure.deposition_rate * (s - np.tan(np.radians(sed))) * scale, gamma)
    elif np.any(down):
        rate = deposition_rate_cycles(t[down], np.maximum(r[down], closure.r_floor), closure.params,
                                      k_dep=closure.deposition_rate)
        gamma[down] = -np.nan_to_num(rate, nan=0.0, posinf=0.0)
    return gamma
