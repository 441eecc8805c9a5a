import math

import numpy as np
import pytest

from granflow import DEFAULT_PARAMETERS, ModelParameters, n_flu
from granflow.cooperativity import ANSATZ_FORMS, cooperative_length


def test_defaults_are_the_papers_values():
    p = DEFAULT_PARAMETERS
    assert p.mu_eff == pytest.approx(math.tan(math.radians(20.0)))
    assert (p.a, p.phi_sol, p.xi, p.D, p.ansatz) == (0.5, 23.4, 4.7, 0.94, "exponential")
    assert p.friction_angle == pytest.approx(20.0)


def test_parameters_are_immutable_and_replace_revalidates():
    with pytest.raises(AttributeError):
        DEFAULT_PARAMETERS.xi = 3.0
    assert DEFAULT_PARAMETERS.replace(xi=3.0).xi == 3.0
    with pytest.raises(ValueError, match="xi = -3"):
        DEFAULT_PARAMETERS.replace(xi=-3.0)


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"mu_eff": 0.0}, r"mu_eff = 0 is outside its allowed range \(0, inf\)"),
        ({"mu_eff": -0.2}, r"mu_eff = -0.2"),
        ({"a": 0.0}, r"a = 0 is outside its allowed range \(0, 1\)"),
        ({"a": 1.2}, r"a = 1.2 is outside its allowed range \(0, 1\)"),
        ({"phi_sol": 0.0}, r"phi_sol = 0 is outside its allowed range \(0, 90\)"),
        ({"phi_sol": 90.0}, r"phi_sol = 90 is outside"),
        ({"xi": 0.0}, r"xi = 0 is outside its allowed range \(0, inf\)"),
        ({"D": -1.0}, r"D = -1 is outside its allowed range \(0, inf\)"),
        ({"xi": float("nan")}, r"xi = nan must be finite"),
        ({"a": "half"}, r"a must be a real number"),
        ({"ansatz": "cubic"}, r"ansatz = 'cubic' is not a built-in form"),
    ],
)
def test_bad_parameters_raise_naming_parameter_value_and_range(changes, match):
    with pytest.raises(ValueError, match=match):
        ModelParameters(**changes)


@pytest.mark.parametrize("name", sorted(ANSATZ_FORMS))
def test_ansatz_forms_share_both_limits(name):
    p = DEFAULT_PARAMETERS.replace(ansatz=name)
    slope = p.xi ** (1 - 1 / p.D)  # N_flu ~ R xi^(1 - 1/D) for thin layers (paper, Supplementary)
    assert n_flu(1e-6, p) / 1e-6 == pytest.approx(slope, rel=1e-5)
    assert n_flu(math.inf, p) == pytest.approx(p.xi, rel=1e-12)
    r = np.linspace(0, 50, 500)
    assert np.all(np.diff(n_flu(r, p)) > 0)


def test_paper_ansatz_closed_form():
    r = np.array([0.0, 1.0, 5.0])
    expected = 4.7 * (1 - np.exp(-r / 4.7 ** (1 / 0.94)))
    np.testing.assert_allclose(n_flu(r, DEFAULT_PARAMETERS), expected, rtol=1e-13)
    assert cooperative_length() == pytest.approx(4.7 ** (1 / 0.94))


def test_user_ansatz_callable():
    def linear_capped(r, xi, D):
        return np.minimum(np.asarray(r, float) * xi ** (1 - 1 / D), xi)

    p = ModelParameters(ansatz=linear_capped)
    assert n_flu(100.0, p) == pytest.approx(4.7)
    assert p.to_dict()["ansatz"] == "linear_capped"


def test_thickness_must_be_non_negative():
    with pytest.raises(ValueError, match=r"thickness R = -1 is outside its allowed range \[0, inf\]"):
        n_flu(-1.0, DEFAULT_PARAMETERS)
