"""Energies of one cycle of a grain riding over the static layer, and the collision recursion.

All energies are in units of m g d (m the grain mass, g gravity, d the diameter); angles are in
degrees at the interface and radians inside. A cycle is the first step of the paper (the grain
rolls/slides from phi = -phi_sol to +phi_sol over one static grain) followed by the collision with
the next static grain.
"""

from __future__ import annotations

import numpy as np

from granflow.checks import as_real_array, check_mu_eff, check_phi_sol, check_range
from granflow.constants import A_TRANSFER, MU_EFF, PHI_SOL
from granflow.units import as_output, rad


def potential_energy(phi, theta, thickness, *, mu_eff=MU_EFF, phi_sol=PHI_SOL):
    r"""Effective potential E_pot(phi) of the moving grain, origin at phi = -phi_sol (text above Eq. (1) of [1]_).

    Parameters
    ----------
    phi : array-like
        Angular position of the grain on the static grain below it, measured from the interface
        normal; one cycle spans [-phi_sol, +phi_sol]. [deg]
    theta : array-like
        Tilt of the solid-fluid interface. [deg]
    thickness : array-like
        Fluid-layer thickness R, counted vertically. [grain diameters]
    mu_eff : float
        Effective friction coefficient. [-]
    phi_sol : float
        Roughness angle of the interface. [deg]

    Returns
    -------
    numeric
        E_pot in units of m g d. [-]

    Notes
    -----
    The tangential forces on the grain, weight and effective friction under the R grains above it,
    derive from

    .. math::

        E_{pot}(\varphi) = R \left[\cos(\varphi + \theta) - \cos(\varphi_{sol} - \theta)
        + \mu_{eff} \left(\sin(\varphi + \theta) + \sin(\varphi_{sol} - \theta)\right)\right].

    R is the thickness counted vertically, as in the paper; it multiplies the weight.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", text before Eq. (1).
    """
    check_mu_eff(mu_eff)
    check_phi_sol(phi_sol)
    p, t, s = rad(as_real_array("phi", phi)), rad(as_real_array("theta", theta)), rad(phi_sol)
    r = as_real_array("thickness", thickness)
    e = r * (np.cos(p + t) - np.cos(s - t) + mu_eff * (np.sin(p + t) + np.sin(s - t)))
    return as_output(e)


def kinetic_gain(theta, thickness, *, mu_eff=MU_EFF, phi_sol=PHI_SOL):
    r"""Kinetic energy gained over the first step of a cycle, E_pot(-phi_sol) - E_pot(+phi_sol), Eq. (3) of [1]_.

    Parameters
    ----------
    theta : array-like
        Tilt of the solid-fluid interface. [deg]
    thickness : array-like
        Fluid-layer thickness R. [grain diameters]
    mu_eff, phi_sol : float
        Effective friction coefficient [-] and roughness angle [deg].

    Returns
    -------
    numeric
        Delta E_K in units of m g d; negative below arctan(mu_eff). [-]

    Notes
    -----
    .. math::

        \Delta E_K = 2 R \left[\sin\theta - \mu_{eff} \cos\theta\right] \sin\varphi_{sol}.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eq. (3).
    """
    check_mu_eff(mu_eff)
    check_phi_sol(phi_sol)
    t = rad(as_real_array("theta", theta))
    r = as_real_array("thickness", thickness)
    gain = 2.0 * r * (np.sin(t) - mu_eff * np.cos(t)) * np.sin(rad(phi_sol))  # Eq. (3)
    return as_output(gain)


def barrier_energy(theta, thickness, *, mu_eff=MU_EFF, phi_sol=PHI_SOL):
    r"""Energy barrier a moving grain must climb over one cycle: max of E_pot over [-phi_sol, +phi_sol], Eq. (1) of [1]_.

    Parameters
    ----------
    theta : array-like
        Tilt of the solid-fluid interface. [deg]
    thickness : array-like
        Fluid-layer thickness R. [grain diameters]
    mu_eff, phi_sol : float
        Effective friction coefficient [-] and roughness angle [deg].

    Returns
    -------
    numeric
        Delta E_B in units of m g d, >= 0. [-]

    Notes
    -----
    E_pot has a single maximum at phi* = arctan(mu_eff) - theta. The paper's closed form, Eq. (1), is
    its value there and holds only while phi* lies inside the cycle, i.e. for
    arctan(mu_eff) - phi_sol <= theta <= arctan(mu_eff) + phi_sol. On a steeper interface the potential
    falls over the whole cycle, its maximum is the start point and the barrier is 0 (Eq. 1 would go
    negative). On a shallower one it rises over the whole cycle and the barrier is its end value,
    -Delta E_K. Writing :math:`\theta' = \theta - \arctan\mu_{eff}`, Eq. (1),

    .. math::

        \Delta E_B = R \left[\sqrt{1 + \mu_{eff}^2} - \cos(\varphi_{sol} - \theta)
        + \mu_{eff} \sin(\varphi_{sol} - \theta)\right],

    is also :math:`R \sqrt{1 + \mu_{eff}^2} \left[1 - \cos(\varphi_{sol} - \theta')\right]`, the
    form used below. The clipping at the cycle's ends is a deliberate extension of Eq. (1) outside its
    domain, which the paper leaves implicit.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eq. (1).
    """
    check_mu_eff(mu_eff)
    check_phi_sol(phi_sol)
    shifted = rad(as_real_array("theta", theta)) - np.arctan(mu_eff)
    s = rad(phi_sol)
    r = as_real_array("thickness", thickness)
    scale = r * np.hypot(1.0, mu_eff)
    # Eq. (1), clipped at the cycle's ends: phi* = -shifted must lie in [-s, s].
    inside = scale * (1.0 - np.cos(s - np.clip(shifted, -s, s)))
    rising = -2.0 * scale * np.sin(shifted) * np.sin(s)  # -Delta E_K, where the maximum is at +phi_sol
    barrier = np.where(shifted < -s, rising, inside)
    return as_output(barrier)


def collision_ratio(n_flu, *, a=A_TRANSFER):
    r"""Kinetic-energy ratio alpha = 1 - a / N_flu across the collision cascade, after Eq. (4) of [1]_.

    Parameters
    ----------
    n_flu : array-like
        Grains sharing the loss in the fluid phase, > 0. [grains]
    a : float
        Fraction handed to the static grain in the primary collision, in (0, 1). [-]

    Returns
    -------
    numeric
        alpha; alpha <= 0 (N_flu <= a) means the cascade removes all the grain's energy. [-]

    Notes
    -----
    The primary collision hands a fraction a of the grain's energy to the static grain and the
    cascade shares the loss over the N_flu grains of a cooperative region, Eq. (4):
    :math:`\Delta E_0 = a E^- / N_{flu}`, so :math:`\alpha = E_{n+1}^+ / E_n^- = 1 - a / N_{flu}`.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eq. (4) and the text after it.
    """
    check_range("a", a, 0.0, 1.0)
    check_range("N_flu", n_flu, 0.0, np.inf)
    n = as_real_array("N_flu", n_flu)
    return as_output(1.0 - a / n)


def cycle_step(energy, alpha, gain):
    r"""One cycle of Eq. (5) of [1]_ in energies: E_{n+1} = alpha (E_n + Delta E_K).

    Parameters
    ----------
    energy : array-like
        Kinetic energy m d^2 (dphi_n^+)^2 / 2 at the start of cycle n. [m g d]
    alpha : array-like
        Collision ratio. [-]
    gain : array-like
        Kinetic gain Delta E_K of the first step. [m g d]

    Returns
    -------
    numeric
        Kinetic energy at the start of cycle n + 1. [m g d]

    Notes
    -----
    Eq. (5) is written in squared angular velocities,
    :math:`(\dot\varphi_{n+1}^+)^2 = \alpha [(\dot\varphi_n^+)^2 + 2 \Delta E_K / (m d^2)]`;
    multiplied by :math:`m d^2 / 2` it is :math:`E_{n+1} = \alpha (E_n + \Delta E_K)`.
    This step assumes the grain cleared the barrier; checking that belongs to the caller
    (:func:`granflow.dynamics.grain_cycles`).

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Eq. (5).
    """
    e = as_real_array("energy", energy)
    return as_output(as_real_array("alpha", alpha) * (e + as_real_array("gain", gain)))  # Eq. (5)


def fixed_point_energy(alpha, gain):
    r"""Fixed point of Eq. (5) of [1]_: E_inf = alpha Delta E_K / (1 - alpha).

    Parameters
    ----------
    alpha : array-like
        Collision ratio. [-]
    gain : array-like
        Kinetic gain Delta E_K. [m g d]

    Returns
    -------
    numeric
        E_inf [m g d]; NaN where alpha is outside (0, 1) (there the recursion has no positive fixed
        point) or an input is NaN.

    Notes
    -----
    .. math::

        E_K^\infty = \frac{\alpha \, \Delta E_K}{1 - \alpha},

    the homogeneous state of the text after Eq. (5); Eq. (6) sets it equal to the barrier.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", text after Eq. (5).
    """
    alpha = as_real_array("alpha", alpha)
    gain = as_real_array("gain", gain)
    alpha, gain = np.broadcast_arrays(alpha, gain)
    out = np.full(alpha.shape, np.nan)
    ok = (alpha > 0) & (alpha < 1)
    out[ok] = alpha[ok] * gain[ok] / (1.0 - alpha[ok])
    return as_output(out)
