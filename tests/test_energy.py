"""Closed-form energies against brute force on the potential itself."""

import math

import numpy as np
import pytest

from granflow.energy import (
    barrier_energy,
    collision_ratio,
    cycle_step,
    fixed_point_energy,
    kinetic_gain,
    potential_energy,
)

MU = math.tan(math.radians(20.0))


def brute_barrier(theta, r, mu, phi_sol, n=20001):
    phi = np.linspace(-phi_sol, phi_sol, n)
    return potential_energy(phi, theta, r, mu_eff=mu, phi_sol=phi_sol).max()


@pytest.mark.parametrize("phi_sol", [10.0, 23.4, 30.0, 45.0])
@pytest.mark.parametrize("mu", [0.1, MU, 0.8])
def test_barrier_is_the_maximum_of_the_potential(mu, phi_sol):
    for theta in np.linspace(0.0, 90.0, 61):
        for r in (0.5, 1.0, 7.0):
            exact = barrier_energy(theta, r, mu_eff=mu, phi_sol=phi_sol)
            # grid of 20001 points on a smooth curve: error ~ R (dphi)^2, far below 1e-6 here
            assert exact == pytest.approx(brute_barrier(theta, r, mu, phi_sol), abs=1e-6 * r)


def test_barrier_follows_eq1_inside_its_domain_and_vanishes_on_steep_interfaces():
    r, phi_sol = 3.0, 23.4
    for theta in (5.0, 20.0, 40.0):  # arctan(mu) - phi_sol < theta < arctan(mu) + phi_sol
        t, s = math.radians(theta), math.radians(phi_sol)
        eq1 = r * (math.sqrt(1 + MU**2) - math.cos(s - t) + MU * math.sin(s - t))
        assert barrier_energy(theta, r, mu_eff=MU, phi_sol=phi_sol) == pytest.approx(eq1, rel=1e-12)
    for theta in (43.5, 60.0, 90.0):  # beyond arctan(mu) + phi_sol = 43.4 deg, Eq. (1) would be < 0
        assert barrier_energy(theta, r, mu_eff=MU, phi_sol=phi_sol) == 0.0


def test_kinetic_gain_is_the_potential_drop_over_a_cycle():
    theta = np.linspace(0.0, 90.0, 37)[:, None]
    r = np.array([0.5, 2.0, 10.0])
    for phi_sol in (23.4, 30.0):
        drop = potential_energy(-phi_sol, theta, r, mu_eff=MU, phi_sol=phi_sol) - potential_energy(
            phi_sol, theta, r, mu_eff=MU, phi_sol=phi_sol
        )
        np.testing.assert_allclose(kinetic_gain(theta, r, mu_eff=MU, phi_sol=phi_sol), drop, atol=1e-13)


def test_potential_origin_is_at_the_start_of_the_cycle():
    assert potential_energy(-23.4, np.linspace(0, 90, 10), 4.0) == pytest.approx(np.zeros(10), abs=1e-14)


def test_gain_changes_sign_at_the_friction_angle():
    assert kinetic_gain(20.0, 5.0, mu_eff=MU) == pytest.approx(0.0, abs=1e-14)
    assert kinetic_gain(19.0, 5.0, mu_eff=MU) < 0 < kinetic_gain(21.0, 5.0, mu_eff=MU)


def test_fixed_point_equals_iterated_recursion():
    alpha = collision_ratio(np.array([0.8, 2.0, 4.7]), a=0.5)
    gain = kinetic_gain(25.0, np.array([1.0, 2.0, 5.0]))
    energy = np.zeros(3)
    for _ in range(2000):
        energy = cycle_step(energy, alpha, gain)
    np.testing.assert_allclose(fixed_point_energy(alpha, gain), energy, rtol=1e-12)


def test_collision_ratio_and_fixed_point_edge_cases():
    assert collision_ratio(4.7, a=0.5) == pytest.approx(1 - 0.5 / 4.7)
    assert collision_ratio(0.25, a=0.5) == pytest.approx(-1.0)
    assert math.isnan(fixed_point_energy(-1.0, 0.3))
    assert isinstance(barrier_energy(25.0, 1.0), float)
    assert math.isnan(barrier_energy(float("nan"), 1.0))


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: barrier_energy(25.0, 1.0, mu_eff=0.0), r"mu_eff = 0 is outside its allowed range \(0, inf\)"),
        (lambda: kinetic_gain(25.0, 1.0, phi_sol=95.0), r"phi_sol = 95 is outside its allowed range \(0, 90\)"),
        (lambda: collision_ratio(2.0, a=1.0), r"a = 1 is outside its allowed range \(0, 1\)"),
        (lambda: collision_ratio(0.0), r"N_flu = 0 is outside"),
    ],
)
def test_bad_inputs_name_parameter_value_and_range(call, match):
    with pytest.raises(ValueError, match=match):
        call()
