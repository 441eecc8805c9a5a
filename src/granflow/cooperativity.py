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
    """Bulk size of a cooperative region, xi^(1/D). [grain diameters]"""
    return xi ** (1.0 / D)


def n_flu_exponential(thickness, xi=XI, D=FRACTAL_DIM):
    """The paper's ansatz, xi [1 - exp(-R / xi^(1/D))]. [grains]"""
    return -xi * np.expm1(-np.asarray(thickness, dtype=float) / cooperative_length(xi, D))


def n_flu_tanh(thickness, xi=XI, D=FRACTAL_DIM):
    """xi tanh(R / xi^(1/D)): sharper turn-over than the exponential. [grains]"""
    return xi * np.tanh(np.asarray(thickness, dtype=float) / cooperative_length(xi, D))


def n_flu_rational(thickness, xi=XI, D=FRACTAL_DIM):
    """xi R / (R + xi^(1/D)): a slow, algebraic approach to saturation. [grains]"""
    r = np.asarray(thickness, dtype=float)
    with np.errstate(divide="ignore"):
        return xi / (1.0 + cooperative_length(xi, D) / r)


def n_flu_algebraic(thickness, xi=XI, D=FRACTAL_DIM):
    """xi R / sqrt(R^2 + xi^(2/D)): between the exponential and the rational form. [grains]"""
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
        Fluid-layer thickness R, >= 0; inf gives the bulk value. [grain diameters]
    params : ModelParameters

    Returns
    -------
    numpy.ndarray
        N_flu(R). [grains]
    """
    check_thickness(thickness)
    return np.asarray(resolve_ansatz(params.ansatz)(thickness, params.xi, params.D), dtype=float)


def n_sol(params):
    """Grains in a cooperative region of the (deep) solid phase: the bulk value xi. [grains]"""
    return params.xi


def n_flu_bulk(params):
    """N_flu(R -> inf), which must be finite and positive for the large-R limits. [grains]"""
    value = float(n_flu(math.inf, params))
    if not math.isfinite(value) or value <= 0:
        raise ValueError(
            f"the ansatz gives N_flu(inf) = {value}; a custom ansatz must accept R = inf and saturate"
        )
    return value
