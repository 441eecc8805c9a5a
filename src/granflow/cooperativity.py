"""Size of the cooperative regions: N_flu(R) in the fluid phase and N_sol in the solid phase.

The paper's ansatz is N_flu(R) = xi [1 - exp(-R / xi^(1/D))] and N_sol = xi (deep solid phase).
Its Supplementary Materials (Fig. S1) show that any form that grows like R xi^(1-1/D) for thin
layers and saturates at xi for thick ones gives similar angles; the alternatives below share both
limits with the exponential, so they differ only in how sharply they turn over.
"""

from __future__ import annotations

import math

import numpy as np

from granflow.checks import check_thickness
from granflow.constants import FRACTAL_DIM, XI


def cooperative_length(xi=XI, D=FRACTAL_DIM):
    """Bulk size of a cooperative region, xi^(1/D). [grain diameters]

    Parameters
    ----------
    xi : float
        Bulk number of grains in a cooperative region, > 0. [grains]
    D : float
        Fractal dimension of a cooperative region, > 0. [-]

    Returns
    -------
    float
        xi^(1/D). [grain diameters]

    Raises
    ------
    ValueError
        If xi^(1/D) overflows a float (e.g. xi = 4.7 with D = 1e-3), naming both values.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows" (text after Eq. (7)).
    """
    try:
        length = math.pow(float(xi), 1.0 / float(D))
    except OverflowError:
        length = math.inf
    if not math.isfinite(length):
        raise ValueError(
            f"xi = {xi:g} and D = {D:g} give a cooperative length xi^(1/D) beyond the float range; "
            "choose a smaller xi or a larger D"
        )
    return length


def n_flu_exponential(thickness, xi=XI, D=FRACTAL_DIM):
    r"""The paper's ansatz of [1]_, xi [1 - exp(-R / xi^(1/D))]. [grains]

    Parameters
    ----------
    thickness : array-like
        Fluid-layer thickness R, >= 0. [grain diameters]
    xi : float
        Bulk number of grains in a cooperative region. [grains]
    D : float
        Fractal dimension of a cooperative region. [-]

    Returns
    -------
    numpy.ndarray
        N_flu(R). [grains]

    Notes
    -----
    .. math::

        N_{flu}(R) = \xi \left[1 - \exp\left(-R / \xi^{1/D}\right)\right],

    which grows like :math:`\xi^{1 - 1/D} R` for thin layers and saturates at :math:`\xi`.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", text after Eq. (7).
    """
    return -xi * np.expm1(-np.asarray(thickness, dtype=float) / cooperative_length(xi, D))


def n_flu_tanh(thickness, xi=XI, D=FRACTAL_DIM):
    """xi tanh(R / xi^(1/D)): sharper turn-over than the exponential. [grains]

    Parameters
    ----------
    thickness : array-like
        Fluid-layer thickness R, >= 0. [grain diameters]
    xi : float
        Bulk number of grains in a cooperative region. [grains]
    D : float
        Fractal dimension of a cooperative region. [-]

    Returns
    -------
    numpy.ndarray
        N_flu(R). [grains]

    Notes
    -----
    An alternative to the paper's exponential with the same thin- and thick-layer limits; the
    paper's Supplementary Materials (Fig. S1) show that such forms give similar angles [1]_.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Supplementary Materials.
    """
    return xi * np.tanh(np.asarray(thickness, dtype=float) / cooperative_length(xi, D))


def n_flu_rational(thickness, xi=XI, D=FRACTAL_DIM):
    """xi R / (R + xi^(1/D)): a slow, algebraic approach to saturation. [grains]

    Parameters
    ----------
    thickness : array-like
        Fluid-layer thickness R, >= 0. [grain diameters]
    xi : float
        Bulk number of grains in a cooperative region. [grains]
    D : float
        Fractal dimension of a cooperative region. [-]

    Returns
    -------
    numpy.ndarray
        N_flu(R). [grains]

    Notes
    -----
    An alternative to the paper's exponential with the same thin- and thick-layer limits; the
    paper's Supplementary Materials (Fig. S1) show that such forms give similar angles [1]_.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Supplementary Materials.
    """
    r = np.asarray(thickness, dtype=float)
    with np.errstate(divide="ignore"):
        return xi / (1.0 + cooperative_length(xi, D) / r)


def n_flu_algebraic(thickness, xi=XI, D=FRACTAL_DIM):
    """xi R / sqrt(R^2 + xi^(2/D)): between the exponential and the rational form. [grains]

    Parameters
    ----------
    thickness : array-like
        Fluid-layer thickness R, >= 0. [grain diameters]
    xi : float
        Bulk number of grains in a cooperative region. [grains]
    D : float
        Fractal dimension of a cooperative region. [-]

    Returns
    -------
    numpy.ndarray
        N_flu(R). [grains]

    Notes
    -----
    An alternative to the paper's exponential with the same thin- and thick-layer limits; the
    paper's Supplementary Materials (Fig. S1) show that such forms give similar angles [1]_.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", Supplementary Materials.
    """
    r = np.asarray(thickness, dtype=float)
    with np.errstate(divide="ignore"):
        return xi / np.sqrt(1.0 + (cooperative_length(xi, D) / r) ** 2)


#: Built-in N_flu(R) forms, by name. All equal R xi^(1-1/D) to first order and saturate at xi.
ANSATZ_FORMS = {
    "exponential": n_flu_exponential,
    "tanh": n_flu_tanh,
    "rational": n_flu_rational,
    "algebraic": n_flu_algebraic,
}


def resolve_ansatz(ansatz):
    """The N_flu callable for a built-in name or a user's callable ``f(R, xi, D)``."""
    if callable(ansatz):
        return ansatz
    try:
        return ANSATZ_FORMS[ansatz]
    except (KeyError, TypeError):
        names = ", ".join(sorted(ANSATZ_FORMS))
        raise ValueError(f"ansatz = {ansatz!r} is not a built-in form ({names}) nor a callable") from None


def n_flu(thickness, params):
    """Grains in a cooperative region of a fluid layer R thick, for a parameter set. [grains]

    Parameters
    ----------
    thickness : array-like
        Fluid-layer thickness R, >= 0; inf gives the bulk value; NaN gives NaN. [grain diameters]
    params : ModelParameters

    Returns
    -------
    numpy.ndarray
        N_flu(R), of the shape of `thickness`. [grains]

    Raises
    ------
    ValueError
        If a custom ansatz returns an array of another shape or non-real values: it must broadcast
        over R, one value per thickness.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows" (the ansatz after Eq. (7)).
    """
    check_thickness(thickness)
    r = np.asarray(thickness, dtype=float)
    ansatz = resolve_ansatz(params.ansatz)
    value = np.asarray(ansatz(r, params.xi, params.D))
    if value.shape != r.shape:
        name = getattr(ansatz, "__name__", repr(ansatz))
        raise ValueError(
            f"ansatz {name} returned shape {value.shape} for thicknesses of shape {r.shape}: "
            "it must return one N_flu per thickness"
        )
    if value.dtype.kind not in "iuf":
        name = getattr(ansatz, "__name__", repr(ansatz))
        raise ValueError(f"ansatz {name} returned values of dtype {value.dtype}: N_flu must be real")
    return value.astype(float, copy=False)


def n_sol(params):
    r"""Grains in a cooperative region of the (deep) solid phase: the bulk value xi. [grains]

    Parameters
    ----------
    params : ModelParameters
        The model's parameters.

    Returns
    -------
    float
        N_sol = xi. [grains]

    Notes
    -----
    In a heap the solid phase is deep enough for its cooperative regions to be those of the bulk,
    :math:`N_{sol} = \xi` [1]_. granflow uses the same value on an inclined plane, where the
    glued bed never erodes and N_sol does not enter.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows", text after Eq. (7).
    """
    return params.xi


def n_flu_bulk(params):
    """N_flu(R -> inf), which must be finite and positive for the large-R limits. [grains]"""
    value = float(n_flu(math.inf, params))
    if not math.isfinite(value) or value <= 0:
        raise ValueError(
            f"the ansatz gives N_flu(inf) = {value}; a custom ansatz must accept R = inf and saturate"
        )
    return value
