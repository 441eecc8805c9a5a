"""Type and range checks shared by the parameter set and the model functions.

The rule for missing values: NaN passes every range check and propagates (NaN in, NaN out), so an
array with a hole gives an answer with the same hole. Values that are not real numbers at all (None,
booleans, strings, objects) are refused with a TypeError naming the argument.
"""

import math
import numbers

import numpy as np


def as_real_array(name, value):
    """`value` as a float array, or TypeError if it is not made of real numbers.

    Accepts Python and numpy integers and floats, and sequences/arrays of them. Refuses None, bool,
    str, bytes and anything numpy can only hold as an object, string or boolean array.
    """
    if value is None or isinstance(value, (bool, np.bool_, str, bytes)):
        raise TypeError(f"{name} must be a real number or an array of them, got {value!r}")
    if isinstance(value, numbers.Real):
        return np.asarray(float(value))
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real number or an array of them, got {value!r} ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must hold real numbers, got an array of dtype {arr.dtype} ({_short(value)})")
    return arr.astype(float, copy=False)


def _short(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_range(name, value, low, high, *, low_open=True, high_open=True):
    """Raise ValueError unless every entry of `value` lies in the interval between low and high.

    NaN entries are let through: they stand for "no value" and propagate as NaN. A value that is not
    real raises TypeError (see :func:`as_real_array`).
    """
    arr = as_real_array(name, value)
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
    """mu_eff must be in (0, inf)."""
    check_range("mu_eff", mu_eff, 0.0, math.inf, high_open=True)


def check_phi_sol(phi_sol):
    """phi_sol must be in (0, 90) deg."""
    check_range("phi_sol", phi_sol, 0.0, 90.0)
