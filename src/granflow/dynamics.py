"""What the model implies over time: a grain cycle by cycle (Eq. 5), and a layer layer by layer.

A grain: each cycle it must clear the barrier Delta E_B with the kinetic energy it starts with; if it
cannot, it stops there. Otherwise Eq. (5) gives its energy at the start of the next cycle, and the
sequence converges geometrically, with ratio alpha, to the fixed point alpha Delta E_K / (1 - alpha).

A layer: at a fixed interface angle, below theta_sed(R) the lowest fluid layer stops (R -> R - 1);
above theta_ero(R), on an erodible bed, the top solid layer starts to flow (R -> R + 1); in between the
flow is stationary. On a glued (non-erodible) bed erosion never happens.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from granflow.angles import critical_angles
from granflow.checks import as_real_array, check_range, check_theta
from granflow.cooperativity import n_flu
from granflow.energy import barrier_energy, collision_ratio, cycle_step, fixed_point_energy, kinetic_gain
from granflow.parameters import DEFAULT_PARAMETERS

STOPPED = "stopped"
STATIONARY = "stationary"
ERODING = "eroding"

#: Most cycles :func:`grain_cycles` computes for one grain (each is kept in memory).
MAX_CYCLES = 1_000_000
#: Largest thickness :func:`layer_evolution` follows, in layers (it tabulates both angles up to it).
MAX_LAYERS = 1_000_000


@dataclasses.dataclass(frozen=True)
class GrainTrajectory:
    """Energies of one grain at the start of each cycle, and how the sequence ended.

    Attributes
    ----------
    theta, thickness : float
        Interface tilt [deg] and fluid-layer thickness R [grain diameters].
    energies : numpy.ndarray
        Kinetic energy at the start of cycles 0, 1, ... [m g d]. When the grain stopped, the last
        entry is the energy it could not lift over the barrier.
    stopped : bool
        True if the grain failed to clear the barrier.
    stop_cycle : int or None
        Index of the cycle it could not complete.
    barrier, gain, alpha : float
        Delta E_B [m g d], Delta E_K [m g d] and the collision ratio [-] at (theta, R).
    limit : float
        The fixed point of Eq. (5) [m g d]; NaN where alpha is outside (0, 1).
    """

    theta: float
    thickness: float
    energies: np.ndarray
    stopped: bool
    stop_cycle: int | None
    barrier: float
    gain: float
    alpha: float
    limit: float

    @property
    def cycles(self):
        """Number of cycles completed."""
        return len(self.energies) - 1


def _energy_terms(theta, thickness, params):
    kw = {"mu_eff": params.mu_eff, "phi_sol": params.phi_sol}
    barrier = barrier_energy(theta, thickness, **kw)
    gain = kinetic_gain(theta, thickness, **kw)
    nf = float(n_flu(thickness, params))
    alpha = collision_ratio(nf, a=params.a) if nf > 0 else -math.inf
    return barrier, gain, alpha


def grain_cycles(theta, thickness, initial_energy=None, params=DEFAULT_PARAMETERS, *, max_cycles=200, rtol=1e-10):
    r"""Iterate Eq. (5) of [1]_ for a grain at (theta, R) until it stops, converges, or max_cycles.

    Parameters
    ----------
    theta : float or array-like
        Interface tilt, in [0, 90]. [deg]
    thickness : float or array-like
        Fluid-layer thickness R, in (0, inf): a grain needs a layer above it. [grain diameters]
    initial_energy : float or array-like, optional
        Kinetic energy m d^2 (dphi_0^+)^2 / 2 at the start, finite and >= 0. [m g d] Defaults to the
        fixed point where it exists (else 0).
    params : ModelParameters
        The model's parameters.
    max_cycles : int
        Most cycles computed, in [1, MAX_CYCLES].
    rtol : float
        Iteration ends early once |E_n - E_inf| <= rtol |E_inf|.

    Returns
    -------
    GrainTrajectory or list of GrainTrajectory
        One trajectory for scalar input, a list of them (one per broadcast element) for array input.
        Where theta, R or the initial energy is NaN the trajectory is all NaN (energies ``[nan]``,
        ``stopped`` False, ``stop_cycle`` None): NaN in, NaN out.

    Raises
    ------
    ValueError
        For theta outside [0, 90], R outside (0, inf), a negative or infinite initial energy, or
        max_cycles outside [1, MAX_CYCLES].

    Notes
    -----
    Each cycle the grain must clear the barrier :math:`\Delta E_B` (Eq. (1)) with the energy it
    starts with; then

    .. math::

        E_{n+1} = \alpha \left(E_n + \Delta E_K\right), \qquad \alpha = 1 - a / N_{flu}(R),

    Eq. (5) in energies, with :math:`\Delta E_K` from Eq. (3). Where alpha <= 0 (N_flu <= a) the
    cascade takes all the energy: the grain's energy after its first collision is set to 0 rather
    than the negative value Eq. (5) would give, a case the paper does not discuss.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eqs. (1), (3) and (5).
    """
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, numbers.Integral) or not 1 <= max_cycles <= MAX_CYCLES:
        raise ValueError(f"max_cycles = {max_cycles!r} must be an integer >= 1 and <= MAX_CYCLES = {MAX_CYCLES}")
    check_theta(theta)
    check_range("thickness R", thickness, 0.0, math.inf)
    if initial_energy is not None:
        energy = as_real_array("initial_energy", initial_energy)
        if np.any(energy < 0) or np.any(np.isinf(energy)):
            raise ValueError(
                f"initial_energy = {initial_energy} must be finite and >= 0 (a kinetic energy, in m g d)"
            )
    scalar = np.ndim(theta) == 0 and np.ndim(thickness) == 0 and np.ndim(initial_energy) == 0
    t, r, e0 = (np.asarray(x, dtype=float) for x in (theta, thickness, 0.0 if initial_energy is None else initial_energy))
    t, r, e0 = (a.ravel() for a in np.broadcast_arrays(t, r, e0))
    out = [_one_grain(ti, ri, None if initial_energy is None else ei, params, max_cycles, rtol)
           for ti, ri, ei in zip(t, r, e0)]
    return out[0] if scalar else out


def _one_grain(theta, thickness, start, params, max_cycles, rtol):
    if math.isnan(theta) or math.isnan(thickness) or (start is not None and math.isnan(start)):
        nan = math.nan
        return GrainTrajectory(theta=float(theta), thickness=float(thickness), energies=np.array([nan]),
                               stopped=False, stop_cycle=None, barrier=nan, gain=nan, alpha=nan, limit=nan)
    barrier, gain, alpha = _energy_terms(theta, thickness, params)
    limit = fixed_point_energy(alpha, gain) if math.isfinite(alpha) else math.nan
    if start is None:
        start = limit if limit > 0 else 0.0
    energies = [start]
    stop_cycle = None
    energy = start
    for n in range(max_cycles):
        if energy < barrier:
            stop_cycle = n
            break
        energy = max(cycle_step(energy, alpha, gain), 0.0)  # Eq. (5)
        energies.append(energy)
        if math.isfinite(limit) and abs(energy - limit) <= rtol * abs(limit):
            if energy >= barrier:
                break
    return GrainTrajectory(
        theta=float(theta), thickness=float(thickness), energies=np.array(energies),
        stopped=stop_cycle is not None, stop_cycle=stop_cycle,
        barrier=barrier, gain=gain, alpha=alpha, limit=limit,
    )


@dataclasses.dataclass(frozen=True)
class LayerHistory:
    """Thickness of the flowing layer after each step of the layer rules, and the final state.

    Attributes
    ----------
    theta : float
        Interface angle. [deg]
    erodible : bool
        Whether the solid phase can be eroded (heap) or is glued (inclined plane).
    thicknesses : numpy.ndarray of int
        R after 0, 1, 2, ... steps. [layers of grains]
    state : {"stopped", "stationary", "eroding"}
        "stopped": R reached 0; "stationary": a thickness where theta_sed <= theta <= theta_ero;
        "eroding": still growing when R reached max_thickness.
    """

    theta: float
    erodible: bool
    thicknesses: np.ndarray
    state: str

    @property
    def final_thickness(self):
        return int(self.thicknesses[-1])


def _as_layer_count(name, value):
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, float, np.floating)):
        raise ValueError(f"{name} = {value!r} must be a whole number of layers")
    if isinstance(value, (float, np.floating)) and not float(value).is_integer():  # also NaN and inf
        raise ValueError(f"{name} = {value!r} must be a whole number of layers")
    return int(value)


def layer_evolution(theta, initial_thickness, params=DEFAULT_PARAMETERS, *, erodible=True, max_thickness=1000):
    r"""Apply the layer rules of [1]_ at a fixed angle until the layer stops, settles or hits max_thickness.

    Parameters
    ----------
    theta : float
        Interface angle, in [0, 90]; NaN is refused (a history needs an angle). [deg]
    initial_thickness : int
        Starting number of flowing layers R0, in [0, MAX_LAYERS].
    params : ModelParameters
        The model's parameters.
    erodible : bool
        True for an erodible bed (heap); False for a glued one (inclined plane), where R never grows.
    max_thickness : int
        Largest R followed on an erodible bed, in [1, MAX_LAYERS]; reaching it while still eroding ends
        the history with state "eroding".

    Returns
    -------
    LayerHistory
        The thickness after each step and the final state.

    Raises
    ------
    ValueError
        For theta outside [0, 90] or NaN, or thicknesses that are not whole numbers in range.

    Notes
    -----
    Below :math:`\theta_{sed}(R)` (Eq. (6)) the lowest fluid layer stops, :math:`R \to R - 1`;
    above :math:`\theta_{ero}(R)` (Eq. (7)), on an erodible bed, the top solid layer starts to flow,
    :math:`R \to R + 1`; in between the flow is stationary (text after Eqs. (6) and (7) of [1]_).
    A glued bed makes the right side of Eq. (7) infinite: it never erodes. A step moves R by one
    whole layer, a discretisation the paper implies ("R decreases by one unit") but does not spell out
    for erosion. A thickness met twice (possible only with a non-monotonic custom ansatz) ends the
    history as stationary. The work is linear in the number of steps.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", text after Eqs. (6) and (7).
    """
    check_theta(theta)
    theta = float(as_real_array("theta", theta))
    if math.isnan(theta):
        raise ValueError("theta = nan: a layer's history needs an interface angle")
    r = _as_layer_count("initial_thickness", initial_thickness)
    limit = _as_layer_count("max_thickness", max_thickness)
    if r < 0:
        raise ValueError(f"initial_thickness = {r} must be >= 0")
    if limit <= 0:
        raise ValueError(f"max_thickness = {limit} must be > 0")
    for name, value in (("initial_thickness", r), ("max_thickness", limit)):
        if value > MAX_LAYERS:
            raise ValueError(f"{name} = {value} exceeds MAX_LAYERS = {MAX_LAYERS}")
    if erodible and r > limit:
        raise ValueError(f"initial_thickness = {r} exceeds max_thickness = {limit}")
    grid = np.arange(0, max(limit, r) + 2, dtype=float)
    sed, ero = critical_angles(grid, params)
    history = [r]
    seen = {r}
    while True:
        if r == 0:
            state = STOPPED
            break
        if math.isnan(sed[r]) or theta < sed[r]:
            r -= 1  # the lowest fluid layer stops
        elif erodible and theta > ero[r]:
            if r == limit:
                state = ERODING
                break
            r += 1  # the top solid layer starts to flow
        else:
            state = STATIONARY
            break
        history.append(r)
        if r in seen:  # a non-monotonic custom ansatz could cycle; report where it settles
            state = STATIONARY
            break
        seen.add(r)
    return LayerHistory(theta=theta, erodible=erodible, thicknesses=np.array(history), state=state)
