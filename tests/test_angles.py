"""Closed-form critical angles against a bracketed root of the paper's balances, and the paper's invariants."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from granflow import (
    DEFAULT_PARAMETERS,
    ModelParameters,
    Regime,
    barrier_energy,
    critical_angles,
    kinetic_gain,
    large_thickness_limits,
    minimum_thickness,
    n_flu,
    no_solution_reason,
    regime,
    theta_ero,
    theta_sed,
)


def balance(kind, theta, r, p):
    """Eq. (6) or Eq. (7) as left minus right, from the energy functions (no shifted variable)."""
    kw = {"mu_eff": p.mu_eff, "phi_sol": p.phi_sol}
    nf = float(n_flu(r, p))
    if kind == "sed":
        alpha = 1 - p.a / nf
        return alpha / (1 - alpha) * kinetic_gain(theta, r, **kw) - barrier_energy(theta, r, **kw)
    return nf / p.xi * kinetic_gain(theta, r, **kw) - barrier_energy(theta, r + 1, **kw)


def bracketed_root(kind, r, p):
    """Lowest root above arctan(mu_eff) by scanning for a sign change, then brentq; NaN if none <= 90."""
    grid = np.linspace(p.friction_angle, 90.0, 400)
    values = np.array([balance(kind, t, r, p) for t in grid])
    change = np.nonzero((values[:-1] < 0) & (values[1:] >= 0))[0]
    if len(change) == 0:
        return math.nan
    i = change[0]
    return brentq(lambda t: balance(kind, t, r, p), grid[i], grid[i + 1], xtol=1e-13)


PARAMETER_SETS = [
    DEFAULT_PARAMETERS,
    DEFAULT_PARAMETERS.replace(phi_sol=30.0),
    ModelParameters(mu_eff=0.3, a=0.2, phi_sol=25.0, xi=10.0, D=1.5),
    ModelParameters(mu_eff=0.6, a=0.8, phi_sol=28.0, xi=2.0, D=0.7, ansatz="tanh"),
    ModelParameters(mu_eff=1.5, a=0.5, phi_sol=40.0, xi=6.0, D=1.0, ansatz="rational"),  # roots near 90 deg
    ModelParameters(mu_eff=0.1, a=0.05, phi_sol=5.0, xi=3.0, D=2.0, ansatz="algebraic"),
]


@pytest.mark.parametrize("p", PARAMETER_SETS, ids=lambda p: f"mu{p.mu_eff:.2f}-phi{p.phi_sol:g}-{p.ansatz}")
def test_closed_form_matches_bracketed_root(p):
    thicknesses = np.concatenate([np.linspace(0.05, 3, 25), np.geomspace(3, 500, 15)])
    sed, ero = critical_angles(thicknesses, p)
    for r, s, e in zip(thicknesses, sed, ero):
        for kind, closed in (("sed", s), ("ero", e)):
            root = bracketed_root(kind, r, p)
            if math.isnan(root):
                assert math.isnan(closed), (kind, r)
            else:
                assert closed == pytest.approx(root, abs=1e-9), (kind, r)


def test_angles_decrease_with_thickness_and_saturate():
    r = np.linspace(1.0, 400.0, 4000)
    for phi in (23.4, 30.0):
        p = DEFAULT_PARAMETERS.replace(phi_sol=phi)
        sed, ero = critical_angles(r, p)
        # strictly decreasing while N_flu still grows; constant to machine precision once saturated
        assert np.all(np.diff(sed[r < 60]) < 0) and np.all(np.diff(ero) < 0)
        assert np.all(np.diff(sed) <= 0)
        sed_inf, ero_inf = large_thickness_limits(p)
        assert sed[-1] - sed_inf < 1e-6 and ero[-1] - ero_inf < 0.02


def test_sedimentation_below_erosion_from_one_grain_up():
    # Paper: theta_sed(R) < theta_ero(R). Just above the minimum thickness (R < ~0.6 with the defaults)
    # the model gives the reverse; the paper's diagram starts at R = 1 and so does this check.
    r = np.linspace(1.0, 100.0, 1000)
    for phi in (23.4, 30.0):
        sed, ero = critical_angles(r, DEFAULT_PARAMETERS.replace(phi_sol=phi))
        assert np.all(sed < ero)


def test_large_thickness_limits_against_the_paper():
    # Paper: at large R, theta_sed is close to arctan(mu_eff) = 20 deg while theta_ero is clearly above.
    sed_inf, ero_inf = large_thickness_limits()
    assert 20.0 < sed_inf < 21.0
    assert ero_inf > sed_inf + 3.0
    assert theta_sed(math.inf) == pytest.approx(theta_sed(1e9), abs=1e-9)


def test_regression_values_at_default_parameters():
    # Values of this implementation (checked against the bracketed root above); a change here is a change
    # of the model, not of numerics.
    sed, ero = critical_angles([1.0, 2.0, 5.0, 10.0, 100.0])
    np.testing.assert_allclose(sed, [25.4355, 22.3901, 21.1188, 20.7885, 20.6671], atol=1e-4)
    np.testing.assert_allclose(ero, [33.1778, 29.6872, 26.2411, 24.8369, 24.0985], atol=1e-4)


def test_scalar_array_and_nan_inputs():
    assert isinstance(theta_sed(2.0), float)
    assert theta_sed(np.array([[1.0, 2.0]])).shape == (1, 2)
    assert math.isnan(theta_ero(float("nan")))
    out = theta_sed([1.0, float("nan"), 3.0])
    assert math.isnan(out[1]) and not math.isnan(out[0])
    assert no_solution_reason("sedimentation", float("nan")) == "thickness is NaN"


def test_no_solution_is_nan_with_a_reason_and_a_minimum_thickness():
    p = DEFAULT_PARAMETERS
    r_min = minimum_thickness("sedimentation", p)
    # N_flu(R) = a in closed form for the exponential ansatz
    assert r_min == pytest.approx(-(p.xi ** (1 / p.D)) * math.log(1 - p.a / p.xi), rel=1e-10)
    assert math.isnan(theta_sed(r_min * 0.999)) and not math.isnan(theta_sed(r_min * 1.001))
    assert "alpha" in no_solution_reason("sedimentation", 0.3)
    assert no_solution_reason("sedimentation", 2.0) == ""
    assert minimum_thickness("erosion") == 0.0 and math.isnan(theta_ero(0.0))
    assert "no fluid layer" in no_solution_reason("erosion", 0.0)
    assert minimum_thickness("sedimentation", p.replace(xi=0.4)) == math.inf


def test_minimum_thickness_for_roots_beyond_ninety_degrees():
    p = ModelParameters(mu_eff=math.tan(math.radians(70.0)), phi_sol=30.0)
    for kind, func in (("sedimentation", theta_sed), ("erosion", theta_ero)):
        r_min = minimum_thickness(kind, p)
        assert math.isnan(func(r_min * 0.99, p)) and func(r_min * 1.01, p) <= 90.0
    assert "above 90 deg" in no_solution_reason("erosion", 0.1, p)


def test_regimes_of_the_phase_diagram():
    sed, ero = critical_angles(5.0)
    thetas = [sed - 0.5, 0.5 * (sed + ero), ero + 0.5]
    assert list(regime(thetas, 5.0)) == [Regime.SEDIMENTATION, Regime.STATIONARY, Regime.EROSION]
    assert list(regime(thetas, 5.0, erodible=False)) == [Regime.SEDIMENTATION, Regime.STATIONARY, Regime.STATIONARY]
    assert regime(40.0, 0.3) == Regime.SEDIMENTATION  # too thin for any flow
    assert regime(25.0, 5.0) is Regime.STATIONARY


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: theta_sed(-1.0), r"thickness R = -1 is outside its allowed range \[0, inf\]"),
        (lambda: regime(95.0, 2.0), r"theta = 95 is outside its allowed range \[0, 90\]"),
        (lambda: regime(-5.0, 2.0), r"theta = -5 is outside"),
        (lambda: minimum_thickness("melting"), r"kind = 'melting' must be one of"),
    ],
)
def test_bad_inputs(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_large_thickness_limits_refuse_an_ansatz_without_a_bulk_value():
    def grows_forever(r, xi, D):
        return np.asarray(r, float) * xi ** (1 - 1 / D)

    with pytest.raises(ValueError, match="must accept R = inf and saturate"):
        large_thickness_limits(ModelParameters(ansatz=grows_forever))
