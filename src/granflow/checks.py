"""Range checks shared by the parameter set and the model functions; NaN always passes."""

import math

import numpy as np


def check_range(name, value, low, high, *, low_open=True, high_open=True):
    """Raise ValueError unless every entry of `value` lies in the interval between low and high.

    NaN entries are let through: they stand for "no value" and propagate as NaN.
    """
    arr = np.asarray(value, dtype=float)
    above = (arr > low) if low_open else (arr >= low)
    below = (arr < high) if high_open else (arr <= high)
    ok = np.isnan(arr) | (above & below)
    if not np.all(ok):
        bad = arr[~ok].flat[0]
        left = "(" if low_open else "["
        right = ")" if high_open else "]"
        raise ValueError(f"{name} = {bad:g} is outside its allowed range {left}{low:g}, {high:g}{right}")


def check_theta(theta):
    """Angles of the interface must lie in [0, 90] deg."""
    check_range("theta", theta, 0.0, 90.0, low_open=False, high_open=False)


def check_thickness(thickness):
    """Thicknesses R must be non-negative (grain diameters); +inf is allowed as the bulk limit."""
    check_range("thickness R", thickness, 0.0, math.inf, low_open=False, high_open=False)


def check_mu_eff(mu_eff):
    check_range("mu_eff", mu_eff, 0.0, math.inf, high_open=True)


def check_phi_sol(phi_sol):
    check_range("phi_sol", phi_sol, 0.0, 90.0)
