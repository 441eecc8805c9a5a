"""mu_eff from a material's own stop angles (granflow.friction): the stop law, its fit, the error it
gives mu_eff, the refusals, and the value on the shipped paper-grain table. No engine runs here."""

import math
import pathlib

import numpy as np
import pytest

from granflow import friction, measurements, report
from granflow.dem.campaign import read_table, summarize
from granflow.fitting import FitError

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "dem"
#: The vertical thicknesses of the shipped plane-20x10 campaign (report.plane_measurements of its table). [d]
PLANE_R = np.array([1.92, 4.09, 6.22, 10.35, 14.46, 20.52])
#: A law like the paper grains' fitted one (theta1, theta2 [deg], L [d]), the truth of the synthetic tests.
TRUTH = (19.3, 32.0, 2.5)
TRUE_MU = math.tan(math.radians(TRUTH[0]))


def synthetic(rng, sigma=0.3, thickness=PLANE_R, truth=TRUTH, given=None):
    """Stop points on the law at `truth` with Gaussian noise of `sigma` [deg]; their theta_err is `given`
    (default: sigma itself)."""
    theta = friction.stop_law(thickness, *truth) + rng.normal(0.0, sigma, len(thickness))
    return measurements.make(theta, thickness, "stop", sigma if given is None else given)


def test_stop_law_limits_and_the_published_form():
    r = np.array([0.0, 1.0, 10.0, 1e9])
    theta = friction.stop_law(r, *TRUTH)
    assert theta[0] == pytest.approx(TRUTH[1], abs=1e-12)  # R = 0: theta2
    assert theta[-1] == pytest.approx(TRUTH[0], abs=1e-6)  # R -> inf: theta1
    assert np.all(np.diff(theta) < 0)
    # the same law as the published one in granflow.measurements (written separately), tan-linear in 1/(1 + R/L)
    assert np.allclose(theta, measurements.stop_angle_law(r, TRUTH[0], TRUTH[1], TRUTH[2]), atol=1e-12)


def test_noise_free_points_give_back_the_law():
    data = measurements.make(friction.stop_law(PLANE_R, *TRUTH), PLANE_R, "stop", 0.3)
    law = friction.fit_stop_law(data)
    assert [law.values[k] for k in ("theta1", "theta2", "L")] == pytest.approx(TRUTH, rel=1e-6)
    assert law.mu_eff == pytest.approx(TRUE_MU, rel=1e-6)
    assert law.chi2 == pytest.approx(0.0, abs=1e-12) and law.dof == 3 and law.scale == 1.0
    assert law.theta(1e9) == pytest.approx(TRUTH[0], abs=1e-6) and law.R_max == PLANE_R.max()


def test_mu_eff_error_is_theta1_s_propagated():
    law = friction.fit_stop_law(synthetic(np.random.default_rng(1)))
    t = math.radians(law.values["theta1"])
    # d tan(t)/dt = sec^2 t, with theta1's error in radians
    assert law.mu_eff_err == pytest.approx(math.radians(law.errors["theta1"]) / math.cos(t) ** 2, rel=1e-12)
    assert law.errors["theta1"] == pytest.approx(math.sqrt(law.covariance[0, 0]), rel=1e-12)


def test_recovered_mu_eff_lies_within_three_sigma_of_the_truth():
    # One seeded draw at the shipped campaign's thicknesses and a 0.3 deg noise: |z| < 3 (a 0.3 % miss for a
    # Gaussian error; the calibration test below checks the error itself).
    law = friction.fit_stop_law(synthetic(np.random.default_rng(7)))
    assert abs(law.mu_eff - TRUE_MU) < 3 * law.mu_eff_err
    assert law.mu_eff_err < 0.02  # and the error is not so wide that any value would pass


def test_mu_eff_error_covers_the_truth_as_a_standard_error_should():
    """Over 300 seeded draws, |mu_eff - truth| < sigma in about 68 % of them if sigma is a standard error.

    Measured: 72 % (one sigma), 96 % (two). Bounds: [0.63, 0.80] for one sigma: 0.683 less two binomial
    standard deviations (0.026 at n = 300) up to the measured value plus three (the errors are scaled up,
    never down, when the points scatter more than theta_err says, so slightly conservative). An error
    off by a factor 1.5 gives ~50 % (too small) or ~87 % (too large), outside; two sigma: >= 0.92.
    """
    rng = np.random.default_rng(2026)
    z = []
    for _ in range(300):
        law = friction.fit_stop_law(synthetic(rng))
        z.append(abs(law.mu_eff - TRUE_MU) / law.mu_eff_err)
    z = np.array(z)
    assert 0.63 <= np.mean(z < 1) <= 0.80
    assert np.mean(z < 2) >= 0.92


def test_scatter_beyond_the_errors_scales_them_up_never_down():
    rng = np.random.default_rng(3)
    tight = friction.fit_stop_law(synthetic(rng, sigma=0.6, given=0.06))  # errors ten times too small
    assert tight.reduced_chi2 > 1 and tight.scale == pytest.approx(math.sqrt(tight.reduced_chi2), rel=1e-12)
    loose = friction.fit_stop_law(synthetic(rng, sigma=0.03, given=0.3))  # errors ten times too large
    assert loose.reduced_chi2 < 1 and loose.scale == 1.0
    # without theta_err the scatter alone sets the errors
    data = synthetic(np.random.default_rng(4))
    bare = measurements.make(data.theta, data.R, "stop")
    law = friction.fit_stop_law(bare)
    assert not law.absolute_sigma and 0 < law.errors["theta1"] < 5


@pytest.mark.parametrize("thickness, theta_err, message", [
    ([2.0, 4.0, 10.0], [0.3] * 3, "at least 4 stop points at 3 or more thicknesses; got 3 point"),
    ([2.0, 2.0, 10.0, 10.0], [0.3] * 4, "got 4 point.* at 2 thickness"),
    ([2.0, 4.0, 6.0, 8.0], [0.3] * 4, "thickest stop point is at R = 8 d, below 10 d"),
    ([2.0, 4.0, 6.0, 12.0], [0.3, 0.3, float("nan"), 0.3], "some stop points have theta_err and some do not"),
])
def test_points_that_cannot_give_the_limit_are_refused(thickness, theta_err, message):
    data = measurements.make(friction.stop_law(thickness, *TRUTH), thickness, "stop", theta_err)
    with pytest.raises(FitError, match=message):
        friction.fit_stop_law(data)


def test_only_stop_points_count():
    stop = measurements.make(friction.stop_law(PLANE_R, *TRUTH), PLANE_R, "stop", 0.3)
    heap = measurements.make([30.0, 31.0], [3.0, 5.0], "heap", 0.5)
    assert friction.fit_stop_law(stop + heap).values == pytest.approx(friction.fit_stop_law(stop).values)


def test_a_limit_the_points_never_reach_is_refused():
    # theta_stop falling linearly with R all the way to 20 d: the law's theta1 runs to its bound
    r = np.array([2.0, 4.0, 6.0, 10.0, 14.0, 20.0])
    law = friction.fit_stop_law(measurements.make(30.0 - 0.3 * r, r, "stop", 0.2))
    assert "theta1" in law.at_bound
    with pytest.raises(FitError, match="ends at a bound of theta1 .* not measured"):
        friction.check_limit(law)
    assert friction.check_limit(friction.fit_stop_law(synthetic(np.random.default_rng(5)))).at_bound == ()


def test_limit_point_is_theta1_with_its_error_where_n_flu_has_saturated():
    law = friction.fit_stop_law(synthetic(np.random.default_rng(6)))
    point = friction.limit_point(law)
    assert len(point) == 1 and point.kind[0] == "stop" and point.R[0] == friction.LIMIT_THICKNESS
    assert point.theta[0] == law.theta_limit and point.theta_err[0] == law.errors["theta1"]


def test_paper_grain_table_gives_the_paper_s_mu_eff():
    """The shipped plane-20x10 campaign (the paper's grains, read only): mu_eff = tan theta_stop(inf).

    Measured: theta1 = 19.31 +- 0.90 deg, mu_eff = 0.350 +- 0.018, chi2/dof = 0.06 (bracket half-widths
    as errors overstate the scatter). The paper fixes tan 20 deg = 0.364 for its glass beads ("mu_eff =
    tan theta_stop(R -> inf)", Supplementary Materials): within two sigma of it, with a sigma small
    enough (< 0.025) that the agreement says something.
    """
    rows = read_table(DATA / "plane-20x10" / "stop_angles.csv")
    data = report.plane_measurements(summarize(rows))
    law = friction.check_limit(friction.fit_stop_law(data))
    assert law.n_points == 6 and law.absolute_sigma and law.at_bound == ()
    assert law.mu_eff == pytest.approx(0.3504, abs=5e-4) and law.mu_eff_err == pytest.approx(0.0176, abs=5e-4)
    assert law.mu_eff_err < 0.025
    assert abs(law.mu_eff - math.tan(math.radians(20.0))) < 2 * law.mu_eff_err
    # the thickest layer is still above the limit: the law's extrapolation carries part of the answer
    assert 0.5 < law.theta(law.R_max) - law.theta_limit < 3.0
