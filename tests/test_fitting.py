"""Fits recover known parameters from synthetic data, and refuse data that cannot constrain them."""

import json
import math

import numpy as np
import pytest

from granflow import ModelParameters, theta_ero, theta_sed
from granflow import measurements as m
from granflow.fitting import FitError, compare_ansatz, fit, fit_constant_angles, model_angles

THICKNESSES = np.array([1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 20.0])


def synthetic(true, noise, seed, kinds=("stop", "heap")):
    rng = np.random.default_rng(seed)
    data = None
    for kind in kinds:
        angle = theta_sed if kind == "stop" else theta_ero
        part = m.make(angle(THICKNESSES, true) + rng.normal(0, noise, THICKNESSES.size), THICKNESSES, kind, noise)
        data = part if data is None else data + part
    return data


def test_model_at_the_papers_parameters_is_the_model_exactly():
    data = m.make(np.full(4, 25.0), [1, 2, 5, 10], ["stop", "heap", "stop", "heap"])
    p = ModelParameters()
    expected = [theta_sed(1, p), theta_ero(2, p), theta_sed(5, p), theta_ero(10, p)]
    np.testing.assert_array_equal(model_angles(data, p), expected)


def within(result, true, names, k=3.0):
    """Each fitted value lies within k of its own standard errors of the value that made the data."""
    for name in names:
        pull = (result.values[name] - getattr(true, name)) / result.errors[name]
        assert abs(pull) < k, f"{name}: fitted {result.values[name]:.5g}, true {getattr(true, name)}, pull {pull:.2f}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_joint_fit_recovers_xi_and_d(seed):
    true = ModelParameters(xi=6.0, D=1.2)
    result = fit(synthetic(true, 0.2, seed), params=ModelParameters())
    # Gaussian noise of known sigma: a 3-sigma miss has probability 0.3 % per parameter
    within(result, true, ("xi", "D"))
    assert result.absolute_sigma and 0.0 < result.p_value <= 1.0
    # chi2 with 18 degrees of freedom: reduced chi2 outside [0.3, 2.1] has probability < 0.1 %
    assert 0.3 < result.reduced_chi2 < 2.1


def test_standard_errors_match_the_monte_carlo_spread():
    # 100 noise realisations of the same truth: the spread of the fitted values must match the
    # standard error the fit reports. The sample standard deviation of 100 draws is itself uncertain
    # by 1/sqrt(2 * 99) = 7 %, so [0.8, 1.25] is a 3-sigma band on the ratio.
    true = ModelParameters(xi=6.0, D=1.2)
    runs = [fit(synthetic(true, 0.2, 100 + seed), params=ModelParameters()) for seed in range(100)]
    for name in ("xi", "D"):
        values = np.array([r.values[name] for r in runs])
        errors = np.array([r.errors[name] for r in runs])
        spread = values.std(ddof=1)
        assert 0.8 < spread / errors.mean() < 1.25, (name, spread, errors.mean())
        # and no bias beyond 3 standard errors of the mean
        assert abs(values.mean() - getattr(true, name)) < 3 * spread / np.sqrt(len(values)), name


def test_noise_free_fit_is_exact_and_bootstrap_brackets_it():
    true = ModelParameters(xi=4.7, D=0.94)
    data = synthetic(true, 1e-9, 0)
    result = fit(data, params=ModelParameters(xi=8.0, D=1.5), bootstrap=30, seed=3)
    assert result.values["xi"] == pytest.approx(4.7, rel=1e-6) and result.values["D"] == pytest.approx(0.94, rel=1e-6)
    lo, hi = result.bootstrap["xi"]
    assert lo <= 4.7 + 1e-6 and hi >= 4.7 - 1e-6


def test_stop_only_fit_and_the_heap_only_degeneracy():
    true = ModelParameters(xi=5.0, D=1.0)
    within(fit(synthetic(true, 0.05, 4, ("stop",))), true, ("xi", "D"))
    heap = synthetic(true, 0.05, 4, ("heap",))
    # theta_ero depends on xi and D only through xi^(1/D): both cannot be fitted from heap data alone ...
    with pytest.raises(FitError, match="only through the cooperative length"):
        fit(heap)
    # ... but xi with D fixed can
    within(fit(heap, names=("xi",), params=ModelParameters(D=1.0)), true, ("xi",))


def test_extra_free_parameter_on_request():
    true = ModelParameters(xi=5.0, D=1.0, phi_sol=27.0)
    result = fit(synthetic(true, 0.02, 5), names=("xi", "D", "phi_sol"))
    within(result, true, ("xi", "D", "phi_sol"))
    assert result.correlation.shape == (3, 3)
    np.testing.assert_allclose(np.diag(result.correlation), 1.0)


def test_points_the_model_cannot_solve_are_excluded_and_counted():
    true = ModelParameters(xi=6.0, D=1.2)
    data = synthetic(true, 0.2, 11)
    # R = 0.2 is below the minimum thickness of theta_sed (N_flu <= a) for these parameters
    thin = m.make([40.0], [0.2], "stop", 0.2)
    result = fit(data + thin, params=ModelParameters())
    clean = fit(data, params=ModelParameters())
    assert result.n_excluded == 1 and result.excluded.tolist() == [False] * len(data) + [True]
    assert result.n_points == len(data) and math.isnan(result.residuals[-1])
    # the excluded point carries no hidden penalty: the fit is that of the other points
    assert result.chi2 == pytest.approx(clean.chi2, rel=1e-9)
    assert result.values["xi"] == pytest.approx(clean.values["xi"], rel=1e-9)
    assert clean.n_excluded == 0 and result.rms == pytest.approx(clean.rms, rel=1e-9)


def test_too_few_points_and_saturated_data_are_refused():
    with pytest.raises(FitError, match="too few points: 2 point"):
        fit(m.make([25.0, 24.0], [2.0, 5.0], "stop"))
    thick = m.make(theta_sed(np.array([60.0, 80.0, 100.0, 150.0])), [60.0, 80.0, 100.0, 150.0], "stop")
    with pytest.raises(FitError, match="saturated regime"):
        fit(thick)
    with pytest.raises(ValueError, match="cannot fit"):
        fit(thick, names=("zeta",))
    data = synthetic(ModelParameters(), 0.2, 0)
    for bad in (-5, 2.5, True, 10**6):
        with pytest.raises(ValueError, match=r"bootstrap = .* must be a whole number in \[0, MAX_BOOTSTRAP"):
            fit(data, bootstrap=bad)


def test_mixed_error_information_is_refused():
    data = m.make([25.0, 24.0, 23.0], [2.0, 3.0, 5.0], "stop", [0.2, np.nan, 0.2])
    with pytest.raises(FitError, match="give all or none"):
        fit(data, names=("xi",))


def test_two_angles_beat_one_neutral_angle_on_two_angle_data():
    data = synthetic(ModelParameters(), 0.2, 6)
    model = fit(data)
    bcre = fit_constant_angles(data)
    assert bcre.k == 1 and model.aic < bcre.aic
    two = fit_constant_angles(data, per_kind=True)
    assert set(two.values) == {"stop", "heap"} and two.aic < bcre.aic


def test_ansatz_comparison_prefers_the_generating_form():
    data = synthetic(ModelParameters(ansatz="tanh", xi=6.0, D=1.1), 0.05, 7)
    results = compare_ansatz(data, ["exponential", "tanh", "rational"])
    assert min(results, key=lambda k: results[k].aic) == "tanh"


def test_cli_fit_end_to_end(tmp_path, capsys):
    from granflow.cli import main

    path = tmp_path / "points.csv"
    path.write_text(m.dumps(synthetic(ModelParameters(xi=6.0, D=1.2), 0.1, 8)))
    assert main(["fit", str(path), "--bootstrap", "20", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    # the command's numbers are those of fit() on the same file
    expected = fit(m.load(path), bootstrap=20, seed=0)
    rows = {row["parameter"]: row for row in doc["rows"]}
    assert set(rows) == {"xi", "D"}
    for name in ("xi", "D"):
        assert rows[name]["value"] == pytest.approx(expected.values[name], rel=1e-12)
        assert rows[name]["std_error"] == pytest.approx(expected.errors[name], rel=1e-12)
        assert rows[name]["boot_2.5%"] == pytest.approx(expected.bootstrap[name][0], rel=1e-12)
    assert doc["meta"]["chi2"] == pytest.approx(expected.chi2, rel=1e-12)
    assert doc["meta"]["n_points"] == 20 and doc["meta"]["errors_from"] == "theta_err"
    bad = tmp_path / "bad.csv"
    bad.write_text("theta,R,kind\n25,x,stop\n")
    assert main(["fit", str(bad)]) == 2
    assert "bad.csv line 2: R 'x' is not a number" in capsys.readouterr().err
    assert main(["fit", str(path), "--kind", "heap"]) == 2
    assert "cooperative length" in capsys.readouterr().err


def test_a_value_on_its_bound_is_flagged():
    # data made with D = 50, beyond the fitting bound of 10: the fit ends on the bound and says so
    result = fit(synthetic(ModelParameters(xi=2.5, D=50.0), 0.05, 9))
    assert result.at_bound == ("D",) and result.values["D"] == pytest.approx(10.0)
    assert fit(synthetic(ModelParameters(xi=6.0, D=1.2), 0.1, 9)).at_bound == ()
