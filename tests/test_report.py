"""The confrontation of the model with data: adapters, the result object, and its Markdown."""

import math

import numpy as np
import pytest

from granflow import ModelParameters, measurements, theta_ero, theta_sed
from granflow.fitting import FitError, fit, model_angles
from granflow.report import (JOINT, Confrontation, confront, heap_measurements, paper_differences,
                             plane_measurements, render_markdown, width_verdict)


def heap_row(length, rate, seed, theta, r, theta_std=0.2, r_std=0.1, steady=True, intermittent=False,
             parallel=True, guard_ok=True):
    """A row of a heap table as read_table gives it: theta_heap is the interface angle, R_vertical the
    thickness in the model's convention."""
    return {"length": length, "rate": rate, "seed": seed, "theta_heap": theta, "theta_interface": theta,
            "theta_interface_err": theta_std, "theta_surface": theta, "theta_surface_std": 0.1, "R": r,
            "R_vertical": r, "theta_heap_std": theta_std, "R_std": r_std, "steady": steady,
            "intermittent": intermittent, "parallel": parallel, "guard_ok": guard_ok}


def model_made(p, plane_r=(1.5, 3.0, 5.0, 8.0, 12.0, 20.0), heap_r=(4.0, 6.0, 9.0)):
    # the plane's measured thickness is normal to the plane: r vertical is r cos(theta) normal
    summary = [{"R_nominal": r, "R_measured": r * math.cos(math.radians(theta_sed(r, p))),
                "theta_stop": theta_sed(r, p), "error": 0.2, "seed_std": 0.0, "low": 0, "high": 0} for r in plane_r]
    heap = measurements.make([theta_ero(r, p) for r in heap_r], list(heap_r), "heap", 0.2)
    return {"DEM plane": plane_measurements(summary), "DEM heap": heap}


def test_heap_points_average_seeds_and_drop_unsteady_or_intermittent_runs():
    rows = [heap_row(45, 2000, 1, 24.0, 5.0), heap_row(45, 2000, 2, 25.0, 6.0),
            heap_row(45, 4000, 1, 23.0, 8.0, theta_std=math.nan),
            heap_row(45, 1000, 1, 26.0, 3.0, intermittent=True), heap_row(45, 500, 1, 27.0, 2.0, steady=False)]
    data = heap_measurements(rows)
    assert len(data) == 2
    assert data.theta[0] == pytest.approx(24.5) and data.R[0] == pytest.approx(5.5)
    assert data.theta_err[0] == pytest.approx(math.hypot(0.2, math.sqrt(0.5)))  # blocks with seeds
    assert data.theta_err[1] == pytest.approx(0.5)  # the stated floor where no block spread exists
    assert heap_measurements([heap_row(45, 500, 1, 27.0, 2.0, steady=False)]) is None


def test_heap_points_need_a_parallel_interface_and_a_guarded_flow():
    good = heap_row(240, 2000, 1, 23.5, 6.0)
    assert len(heap_measurements([good])) == 1
    assert heap_measurements([heap_row(240, 2000, 1, 23.5, 6.0, parallel=False)]) is None
    assert heap_measurements([heap_row(240, 2000, 1, 23.5, 6.0, guard_ok=False)]) is None
    # a table from before the interface became theta_heap: its theta_heap is the surface angle, its
    # interface angle 29.4 +- 1.4 against a surface at 24.1: not parallel, no point
    legacy = {"length": 45, "rate": 2000, "seed": 1, "theta_heap": 24.1, "theta_surface": 24.1,
              "theta_surface_std": 0.07, "theta_interface": 29.4, "theta_interface_err": 1.4, "R": 5.2,
              "R_std": 0.4, "steady": True, "intermittent": False}
    assert heap_measurements([legacy]) is None
    # where its interface is parallel, the point is the interface angle and R counted vertically
    legacy |= {"theta_interface": 24.6, "theta_interface_err": 0.4}
    data = heap_measurements([legacy])
    assert data.theta[0] == pytest.approx(24.6)
    assert data.R[0] == pytest.approx(5.2 / math.cos(math.radians(24.1)))


def test_report_names_the_seeds_behind_each_heap_point():
    rows = [heap_row(240, 5000, 1, 21.5, 13.8), heap_row(240, 5000, 2, 21.4, 13.8),
            heap_row(240, 2500, 1, 21.8, 8.3), heap_row(240, 2500, 2, 21.0, 8.0, steady=False)]
    data = heap_measurements(rows)
    # per point: the seeds averaged and every run at the point, the unsteady one included
    assert data.meta["points"] == [{"length": 240.0, "rate": 5000.0, "runs": 2, "seeds": [1, 2]},
                                   {"length": 240.0, "rate": 2500.0, "runs": 2, "seeds": [1]}]
    p = ModelParameters()
    text = confront(model_made(p) | {"DEM heap": data}, p, bootstrap=0).markdown()
    section = text.split("## DEM heap points")[1].split("\n## ")[0]  # theta_err: hypot(0.2, 0.0707)
    assert "| 240 | 5000 | 13.80 ± 0.10 | 21.45 ± 0.21 | 2 (1, 2) | 2 |" in section
    assert "| 240 | 2500 | 8.30 ± 0.10 | 21.80 ± 0.20 | 1 (1) | 2 |" in section
    assert "1 of 2 point(s) rest on one seed" in section
    # the error is named for what it is: one run's scatter, not the standard error of the seeds' mean
    assert "one run's scatter about the point" in section
    assert "Runs that give no point: L = 240 d, Q = 2500, seed 2 (never steady)." in section
    # points of one seed each have no seeds' mean: the sentence setting the error beside it is left out
    lone = confront(model_made(p) | {"DEM heap": heap_measurements(rows[2:])}, p, bootstrap=0).markdown()
    lone = lone.split("## DEM heap points")[1].split("\n## ")[0]
    assert "1 of 1 point(s) rest on one seed" in lone and "seeds' mean" not in lone
    # a table without seeds (made by hand) still gives its points, with no seeds to name
    bare = [{k: v for k, v in r.items() if k != "seed"} for r in rows]
    assert [p["seeds"] for p in heap_measurements(bare).meta["points"]] == [[], []]
    assert heap_measurements(bare).meta["left_out"][0]["seed"] is None
    # heap points made by hand carry no such record: no section, rather than one that guesses
    assert "## DEM heap points" not in confront(model_made(p), p, bootstrap=0).markdown()


def test_plane_points_are_counted_vertically():
    summary = [{"R_nominal": 10, "R_measured": 9.6, "theta_stop": 22.0, "error": 0.25, "seed_std": 0.3}]
    assert plane_measurements(summary).R[0] == pytest.approx(9.6 / math.cos(math.radians(22.0)))


def test_plane_error_bars_add_the_systematic_part_where_it_is_known():
    """theta_err = sqrt(error^2 + seed_std^2 + systematic^2); an unknown systematic part adds nothing."""
    from granflow.dem.campaign import summarize

    def row(r, seed, theta, low, high, systematic, protocol="converged"):
        return {"R_nominal": r, "seed": seed, "R_measured": 0.9 * r, "theta_stop": theta, "bracket_low": low,
                "bracket_high": high, "protocol": protocol, "systematic_error": systematic,
                "converged": None if systematic is None else systematic < 0.5}

    rows = [row(4, 1, 25.0, 24.75, 25.25, 0.2), row(4, 2, 25.5, 25.25, 25.75, 0.6),  # converged, both known
            row(8, 1, 23.0, 22.75, 23.25, 0.3), row(8, 2, 23.2, 22.95, 23.45, None, "bisection"),  # one unknown
            row(12, 1, 22.0, 21.75, 22.25, None, "bisection")]
    summary = summarize(rows)
    data = plane_measurements(summary)
    statistical = [math.hypot(s["error"], s["seed_std"]) for s in summary]
    assert [s["systematic_error"] for s in summary] == [0.6, None, None]  # the largest of the seeds'; None if any unknown
    assert data.theta_err[0] == pytest.approx(math.hypot(statistical[0], 0.6))
    assert data.theta_err[0] == pytest.approx(math.sqrt(0.5 ** 2 + 0.5 * 0.5 ** 2 + 0.6 ** 2))  # by hand
    assert list(data.theta_err[1:]) == pytest.approx(statistical[1:])
    # the study's stop points are the same points (one path for Fig. 3, the report and the study)
    from granflow.study import plane_points

    study = plane_points(summary, source="s")
    np.testing.assert_array_equal(study.theta_err, data.theta_err)
    np.testing.assert_array_equal(study.R, data.R)
    np.testing.assert_array_equal(study.theta, data.theta)
    # a summary without the key at all (hand-made, or from before it) is the statistical part alone
    bare = [{k: v for k, v in s.items() if k != "systematic_error"} for s in summary]
    assert list(plane_measurements(bare).theta_err) == pytest.approx(statistical)


def test_heap_adapter_takes_typed_rows_and_refuses_text_flags():
    # read_table types the table: a text "True" means an untyped table, refused by name
    with pytest.raises(ValueError, match="steady = 'True' must be True, False or None"):
        heap_measurements([heap_row(45, 2000, 1, 24.0, 5.0, steady="True")])
    # an unknown intermittency (None: too few frames to tell) gives no point
    assert heap_measurements([heap_row(45, 2000, 1, 24.0, 5.0, intermittent=None)]) is None
    # an empty cell (None) of theta_heap_std takes the floor, like NaN
    assert heap_measurements([heap_row(45, 2000, 1, 24.0, 5.0, theta_std=None)]).theta_err[0] == pytest.approx(0.5)


def test_confront_returns_a_result_that_holds_fits_residuals_and_parameters():
    p = ModelParameters()
    data = model_made(p)
    res = confront(data, p, bootstrap=0)
    assert isinstance(res, Confrontation) and res.params is p and res.uses_paper_parameters
    # the joint fit recovers the parameters the data were made with (noise-free data: to 1e-4)
    assert res.joint.values["xi"] == pytest.approx(4.7, rel=1e-4) and res.joint.values["D"] == pytest.approx(0.94, rel=1e-4)
    assert len(res.fit_data[JOINT]) == 9 and res.fit_free[JOINT] == ("xi", "D")
    # residuals at the parameters used are model - data, exactly
    np.testing.assert_allclose(res.at_params["DEM plane"].residuals,
                               model_angles(data["DEM plane"], p) - data["DEM plane"].theta, atol=0)
    assert res.at_params["DEM plane"].rms < 1e-9
    # heap points alone cannot fix xi and D: the refusal is kept as the fit's result
    assert isinstance(res.fits["DEM heap"], FitError)
    assert set(res.ansatz) == {"exponential", "tanh", "rational", "algebraic"}
    assert [c.supported for c in res.claims] == [True] * 6
    # the rendering is a function of the result alone
    assert res.markdown() == render_markdown(res)


def test_report_on_model_made_data_supports_the_claims():
    p = ModelParameters()
    text = confront(model_made(p), p, bootstrap=0).markdown()
    assert "**θ_stop decreases with R (θ_sed does)**: 5 of 5" in text
    assert "**θ_stop ≃ θ_sed with the paper's ξ = 4.7, D = 0.94**: RMS residual 0.00° on the DEM plane. Supported." in text
    assert "yes, two angles are decisively preferred (ΔAICc above 10)." in text
    assert "## The paper's parameters on this data" in text


def test_two_angles_the_wrong_way_round_are_not_the_papers():
    """Heap angles under the stop angles: one angle per process still beats BCRE's one, but it is the
    reverse of the paper's order, and the claim says so rather than support it."""
    p = ModelParameters()
    data = model_made(p)
    low = measurements.make([theta_sed(r, p) - 3.0 for r in (4.0, 6.0, 9.0)], [4.0, 6.0, 9.0], "heap", 0.2)
    res = confront(data | {"DEM heap": low}, p, bootstrap=0)
    claim = next(c for c in res.claims if c.statement == "Does the data need two angles?")
    assert not claim.supported
    assert "yes, two angles are decisively preferred" in claim.verdict
    assert "the reverse of the paper's order" in claim.verdict
    assert f"heap {res.two_constants.values['heap']:.2f}°" in claim.evidence
    # the paper's order, from the model itself: supported, with no such remark
    claim = next(c for c in confront(data, p, bootstrap=0).claims if c.statement == "Does the data need two angles?")
    assert claim.supported and "reverse" not in claim.verdict


def test_the_aic_verdict_is_graded_and_corrected_for_few_points():
    from types import SimpleNamespace

    from granflow.report import _aic_verdict, aicc

    assert _aic_verdict(7.0).startswith("two angles are preferred, not decisively (ΔAICc between 4 and 10")
    assert _aic_verdict(12.0).startswith("yes, two angles are decisively preferred")
    assert _aic_verdict(1.5) == _aic_verdict(-3.9) == "the difference is not decisive on this data."
    assert _aic_verdict(-4.5) == "no: one neutral angle is preferred, not decisively."
    assert _aic_verdict(-10.5).startswith("no: one neutral angle is decisively preferred")
    assert _aic_verdict(math.inf) == "too few points to compare the two."
    # AICc = AIC + 2k(k+1)/(n-k-1): on the shipped 8 points (6 stop angles, 2 heap angles) the plain
    # AIC difference 4.6 (63.8 - 59.2) shrinks by 12/5 - 4/6 to 2.87, no longer a preference
    one = SimpleNamespace(aic=63.8, k=1, residuals=np.zeros(8))
    two = SimpleNamespace(aic=59.2, k=2, residuals=np.zeros(8))
    assert aicc(one) == pytest.approx(63.8 + 4 / 6) and aicc(two) == pytest.approx(59.2 + 12 / 5)
    assert aicc(one) - aicc(two) == pytest.approx(2.8667, abs=1e-4)
    assert aicc(SimpleNamespace(aic=1.0, k=2, residuals=np.zeros(3))) == math.inf


def test_report_states_the_parameters_it_used_and_calls_them_the_paper_s_only_when_they_are():
    paper = ModelParameters()
    data = model_made(paper)
    other = paper.replace(xi=1e6)
    assert paper_differences(other) == ("xi",) and paper_differences(paper) == ()
    res = confront(data, other, bootstrap=0)
    text = res.markdown()
    assert not res.uses_paper_parameters
    assert "the paper's ξ" not in text and "The paper's best fit: xi = 4.7" not in text
    assert "## The paper's parameters on this data" not in text
    assert "Model parameters used: mu_eff = 0.364 (tan 20°), a = 0.5, phi_sol = 23.4°, xi = 1e+06, D = 0.94" in text
    assert "Not the paper's parameters: the paper has xi = 4.7" in text
    # the claim's number is the model at xi = 1e6, computed here independently of the report
    r = model_angles(data["DEM plane"], other) - data["DEM plane"].theta
    rms = float(np.sqrt(np.mean(r**2)))
    assert rms > 0.5  # xi = 1e6 is far from the data's 4.7: the number must differ from the paper's 0.00
    assert (f"**θ_stop ≃ θ_sed with ξ = 1e+06, D = 0.94 (not the paper's parameters)**: "
            f"RMS residual {rms:.2f}° on the DEM plane.") in text
    # another parameter changed: named in the claim
    phrase = confront(data, paper.replace(phi_sol=30.0), bootstrap=0).parameters_phrase()
    assert phrase == "ξ = 4.7, D = 0.94 with phi_sol = 30 (not the paper's parameters)"


def test_report_fit_numbers_equal_a_fit_run_here():
    p = ModelParameters()
    rng = np.random.default_rng(3)
    data = model_made(p)
    plane = data["DEM plane"]
    noisy = measurements.make(plane.theta + rng.normal(0.0, 0.3, len(plane)), plane.R, "stop", 0.3)
    res = confront({"DEM plane": noisy}, p, bootstrap=0)
    mine = fit(noisy, ("xi", "D"), p)
    text = res.markdown()
    row = next(line for line in text.splitlines() if line.startswith("| DEM plane | xi, D |"))
    assert f"xi = {mine.values['xi']:.3g}, D = {mine.values['D']:.3g}" in row
    assert f"| {mine.reduced_chi2:.2f} | {mine.rms:.2f} | {mine.n_excluded} (left out) |" in row


def test_the_hysteresis_test_is_a_claim_and_a_section_with_its_verdict():
    from granflow.dem.compare import hysteresis_rows

    p = ModelParameters()

    def side(start, thetas):
        return [heap_row(120, 2000, seed, t, 6.0) | {"geometry": "wedge", "width": 5.0, "initial_angle": start,
                                                     "usable": True} for seed, t in enumerate(thetas, 1)]

    # Both approaches meeting (BCRE): the gap is within 2 sigma, and the claim is not supported.
    meet = hysteresis_rows(side(28.0, [24.0, 24.2]), side(19.0, [24.1, 24.0]), params=p)
    result = confront(model_made(p), p, bootstrap=0, hysteresis=[r | {"source": "a + b"} for r in meet])
    (claim,) = [c for c in result.claims if c.statement.startswith("A heap settles at θ_ero from above")]
    assert not claim.supported and "one angle at every point" in claim.evidence and "BCRE" in claim.verdict
    assert "L = 120 d, Q = 2000: gap +0.05° ±" in claim.evidence
    text = result.markdown()
    assert "## The hysteresis test" in text and "| wedge, 120, 5, 2000 |" in text and "Campaigns (above + below): a + b" in text
    # Two angles: from below settles 3 deg lower, 15 sigma.
    two = hysteresis_rows(side(28.0, [25.0, 25.2]), side(19.0, [22.0, 22.2]), params=p)
    (claim,) = [c for c in confront(model_made(p), p, bootstrap=0, hysteresis=two).claims
                if c.statement.startswith("A heap settles")]
    assert claim.supported and "two angles at every point" in claim.evidence
    # From below settling higher by far more than 2 sigma: neither picture, said so, and not called BCRE.
    turned = hysteresis_rows(side(28.0, [22.0, 22.2]), side(19.0, [25.0, 25.2]), params=p)
    (claim,) = [c for c in confront(model_made(p), p, bootstrap=0, hysteresis=turned).claims
                if c.statement.startswith("A heap settles")]
    assert not claim.supported and "reversed (below settles higher) at 1 of 1 points" in claim.evidence
    assert "one angle" not in claim.evidence and "BCRE" not in claim.verdict
    # No test given (or only points missing a side): no claim, no section.
    lone = hysteresis_rows(side(28.0, [25.0]), [r | {"steady": False} for r in side(19.0, [22.0])], params=p)
    bare = confront(model_made(p), p, bootstrap=0, hysteresis=lone)
    assert bare.hysteresis == () and "hysteresis test" not in bare.markdown()


def test_box_length_saturation_takes_the_two_longest_usable_reduced_heaps():
    from granflow.report import SATURATION_TOLERANCE, box_length_saturation

    def point(length, theta, surface, usable=True, geometry="wedge"):
        return {"geometry": geometry, "length": length, "n_seeds": 2, "usable": usable, "theta": theta,
                "theta_err": 0.4, "surface": surface, "surface_err": 0.06}

    points = [point(45, 24.5, 24.0, geometry="box"), point(60, 23.9, 23.65), point(120, 22.9, 22.48),
              point(240, 22.75, 22.40), point(480, 21.0, 21.0, usable=False)]
    sat = box_length_saturation(points)
    # L = 120 -> 240 d (the 480 d box is not usable, the box is another geometry)
    assert sat["lengths"] == (120, 240) and sat["saturated"] is True and SATURATION_TOLERANCE == 0.3
    assert sat["theta_change"] == pytest.approx(-0.15) and sat["surface_change"] == pytest.approx(-0.08)
    assert sat["theta_change_err"] == pytest.approx(0.4 * 2 ** 0.5)
    # the surface still falling by 0.5 deg: not saturated, whatever theta_heap does
    falling = points[:3] + [point(240, 22.9, 21.98)]
    assert box_length_saturation(falling)["saturated"] is False
    assert box_length_saturation(points[:2]) is None  # one usable reduced-heap length
    p = ModelParameters()
    text = confront(model_made(p), p, bootstrap=0, box_length=points).markdown()
    assert "## Box length (Fig. S2)" in text and "| wedge | 240 | 2 | 22.75 ± 0.40 | 22.40 ± 0.06 | yes |" in text
    assert ("Saturation, reduced heap, L = 120 → 240 d: θ_heap changes by -0.15 ± 0.57°, the surface by "
            "-0.08 ± 0.08°: saturated (both changes under 0.3° in size); not resolved, twice the θ_heap "
            "change's error (1.13°) is not under 0.3°.") in text
    assert sat["resolved"] is False and sat["provisional"] is False
    # one seed at the longest box and errors small enough to tell 0.3 deg from none at 2 sigma
    # (hypot(0.1, 0.08) = 0.128): resolved, but provisional; 0.15 and 0.1 (0.18) would not be
    sharp = points[:3] + [point(240, 22.75, 22.40) | {"n_seeds": 1, "theta_err": 0.08}]
    sharp[2] = sharp[2] | {"theta_err": 0.1}
    assert box_length_saturation(sharp[:2] + [sharp[2] | {"theta_err": 0.15}, sharp[3] | {"theta_err": 0.1}])[
        "resolved"] is False
    tight = box_length_saturation(sharp)
    assert tight["resolved"] is True and tight["provisional"] is True and tight["saturated"] is True
    sharp_text = confront(model_made(p), p, bootstrap=0, box_length=sharp).markdown()
    assert ("-0.08 ± 0.08°: saturated (both changes under 0.3° in size); provisional, seeds: 1 at L = 240 d "
            "(the test asks 2 at each).") in sharp_text
    falls = confront(model_made(p), p, bootstrap=0, box_length=falling).markdown()
    assert "the surface by -0.50 ± 0.08°: not saturated (a change of 0.3° or more); not resolved" in falls
    assert "## Box length" not in confront(model_made(p), p, bootstrap=0).markdown()


def test_box_length_extrapolation_fits_theta_inf_plus_a_over_l():
    from granflow.report import box_length_extrapolation

    def point(length, theta, err=0.2, usable=True, geometry="wedge"):
        return {"geometry": geometry, "length": length, "n_seeds": 2, "usable": usable, "theta": theta,
                "theta_err": err, "surface": theta + 0.5, "surface_err": 0.1}

    form = [point(L, 20.5 + 300.0 / L) for L in (60.0, 120.0, 240.0)]
    others = [point(45.0, 30.0, geometry="box"), point(480.0, 25.0, usable=False)]  # neither is fitted
    fit = box_length_extrapolation(form + others)
    assert fit["lengths"] == (60.0, 120.0, 240.0)
    assert fit["theta_inf"] == pytest.approx(20.5, abs=1e-9) and fit["A"] == pytest.approx(300.0, rel=1e-9)
    assert fit["chi2_dof"] == pytest.approx(0.0, abs=1e-12)
    assert fit["step_change"] == pytest.approx(300.0 / 240.0 - 300.0 / 120.0)
    # the errors: the weighted least squares' (chi^2 < 1 does not shrink them); the surface on its own key
    inv = np.array([1 / 60.0, 1 / 120.0, 1 / 240.0])
    cov = np.linalg.inv(np.column_stack([np.ones(3), inv]).T @ np.column_stack([np.ones(3), inv]) / 0.2 ** 2)
    assert fit["theta_inf_err"] == pytest.approx(math.sqrt(cov[0, 0])) and fit["A_err"] == pytest.approx(math.sqrt(cov[1, 1]))
    assert box_length_extrapolation(form, key="surface")["theta_inf"] == pytest.approx(21.0, abs=1e-9)
    # points off the form by 1 deg at 0.2 deg errors: chi^2/dof far above 1, errors scaled up by its root
    off = form[:2] + [point(240.0, 20.5 + 300.0 / 240.0 + 1.0)] + [point(360.0, 20.5 + 300.0 / 360.0)]
    bad = box_length_extrapolation(off)
    inv4 = np.array([1 / 60.0, 1 / 120.0, 1 / 240.0, 1 / 360.0])
    design = np.column_stack([np.ones(4), inv4]) / 0.2
    theta4 = np.array([q["theta"] for q in off])
    coef = np.linalg.solve(design.T @ design, design.T @ (theta4 / 0.2))
    chi2_dof = float(np.sum(((theta4 - design @ coef * 0.2) / 0.2) ** 2)) / (4 - 2)  # two parameters
    assert bad["dof"] == 2 and bad["chi2_dof"] == pytest.approx(chi2_dof) and chi2_dof > 4.0 and bad["scaled"]
    assert bad["theta_inf_err"] == pytest.approx(math.sqrt(np.linalg.inv(design.T @ design)[0, 0] * chi2_dof))
    assert bad["step_change_err"] == pytest.approx(bad["A_err"] * (1 / 240.0 - 1 / 360.0))
    # an error of 0 or NaN (one seed, no spread) is floored, not given all the weight; a NaN angle is left out
    floored = box_length_extrapolation([form[0] | {"theta_err": 0.0}, form[1] | {"theta_err": math.nan}, form[2],
                                        point(360.0, math.nan)])
    assert floored["lengths"] == (60.0, 120.0, 240.0) and floored["theta_inf"] == pytest.approx(20.5, abs=1e-9)
    assert floored["A_err"] > fit["A_err"]  # two of the three errors now HEAP_THETA_FLOOR, 0.5 deg
    assert box_length_extrapolation(form[:2] + others) is None  # two usable lengths: nothing to test the form
    p = ModelParameters()
    text = confront(model_made(p), p, bootstrap=0, box_length=form).markdown()
    assert "| θ_heap (interface) | 20.50 ± " in text and "| 300 ± " in text
    assert "at each length: 60 d +5.0 ± 0.4°, 120 d +2.5 ± 0.2°, 240 d +1.3 ± 0.1°." in text


def test_the_width_test_is_a_section_with_its_verdict_and_its_seeds():
    from granflow.dem.compare import compare_rows

    p = ModelParameters()

    def side(width, thetas, r=8.3):
        return [heap_row(240, 500.0 * width, seed, t, r) | {"geometry": "wedge", "width": width,
                                                           "rate_per_width": 500.0, "usable": True}
                for seed, t in enumerate(thetas, 1)]

    # Two seeds a side, 0.1 deg apart against errors of 0.2 deg a run: they agree.
    same = compare_rows(side(5.0, [21.8, 21.9]), side(15.0, [21.9, 22.0]), across_width=True)
    result = confront(model_made(p), p, bootstrap=0, width=[r | {"source": "narrow + wide"} for r in same])
    text = result.markdown()
    assert "## Box width" in text and "| wedge, 240, 500 |" in text and "W = 5 d" in text and "W = 15 d" in text
    assert "agree between the widths (within 2σ) at the 1 point(s) compared" in text
    assert "Provisional" not in text and "Not compared" not in text and "not a test" not in text
    assert "Campaigns (narrow + wide): narrow + wide." in text
    # The wide heap 2 deg steeper, ten of its sigma: said so, naming the point; one seed a side: provisional.
    apart = compare_rows(side(5.0, [21.8]), side(15.0, [23.8]), across_width=True)
    text = confront(model_made(p), p, bootstrap=0, width=apart).markdown()
    assert "depends on the width here, by more than 2σ: θ_heap at L = 240 d, Q/W = 500 grains/(s d)" in text
    assert "Provisional: fewer than 2 usable seeds a side at L = 240 d, Q/W = 500 grains/(s d) (1 and 1)." in text
    assert "agree between the widths" not in text
    # A wide side whose runs are steady but not usable stands in, flagged: no agreement is claimed, and
    # its usable seeds (none) make the verdict provisional too.
    stand_in = compare_rows(side(5.0, [21.8, 21.9]), [r | {"usable": False} for r in side(15.0, [21.9, 22.0])],
                            across_width=True)
    verdict = width_verdict(stand_in)
    assert "No usable run on one side" in verdict and "(W = 15 d)" in verdict
    assert "agree between the widths" not in verdict and "(2 and 0)" in verdict
    # R unknown on the wide side: R is not compared there, and not said to agree.
    no_r = compare_rows(side(5.0, [21.8, 21.9]), [r | {"R_vertical": math.nan} for r in side(15.0, [21.9, 22.0])],
                        across_width=True)
    verdict = width_verdict(no_r)
    assert "Not compared (no value on one side): R at L = 240 d" in verdict and "agree between" not in verdict
    # A table from before the rate-per-width column is matched by rate / width.
    old = [{k: v for k, v in r.items() if k != "rate_per_width"} for r in side(15.0, [21.9, 22.0])]
    (row,) = compare_rows(side(5.0, [21.8, 21.9]), old, across_width=True)
    assert row["rate_per_width"] == 500.0 and row["agree"] is True
    # A point only one width has is no test: no rows, no section.
    lone = compare_rows(side(5.0, [21.8]), [r | {"rate_per_width": 300.0} for r in side(15.0, [21.9])],
                        across_width=True)
    bare = confront(model_made(p), p, bootstrap=0, width=lone)
    assert bare.width == () and "Box width" not in bare.markdown()
    # a pair with one side only says so in place of a verdict (granflow.reproduce.width_pending)
    pending = ("The width test has not run: dem/heap-width-15 has no finished run yet, "
               "dem/heap-width-5 has 2 finished runs.",)
    text = confront(model_made(p), p, bootstrap=0, width=lone, width_pending=pending).markdown()
    section = text.split("## Box width")[1].split("\n## ")[0]
    assert pending[0] in section and "agree between" not in section and "|" not in section
