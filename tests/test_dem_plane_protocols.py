"""Stop-angle protocols of the inclined plane (issue 11): the bracket logic of the converged bisection,
the jammed base, the descent's read-out, the tables' protocol columns, the CLI's options, and tiny real
runs of a descent and a converged measurement on both engines.

The bracket logic runs on a fake probe whose outcome is known: it stops below a threshold angle, which
may depend on the dwell as a creeping layer's would.
"""

import json
import math
import pathlib

import numpy as np
import pytest

from granflow.cli import main
from granflow.dem.campaign import CSV_NAME, TABLES, Campaign, plane_defaults, read_table, summarize
from granflow.dem.deck import SATURATION_SPACING, saturated_monolayer
from granflow.dem.engine import EngineProfile
from granflow.dem.errors import ConfigError
from granflow.dem.plane import (PROTOCOLS, PlaneSetup, _bisect, _converge, _rebracket, converged_stop_angle,
                                descend_at_rate, descent_stop)

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "dem"
NEVER_RUN = EngineProfile(binary="true")  # found on PATH, so the checks before the lock pass; never started


class FakeProbe:
    """A probe function: stops below `threshold` (deg); records every angle it was asked."""

    def __init__(self, threshold):
        self.threshold, self.angles = threshold, []

    def __call__(self, theta):
        self.angles.append(theta)
        return theta < self.threshold


# --------------------------------------------------------------------------------------------------
# Bisection and re-bracketing


@pytest.mark.parametrize("threshold", [15.2, 22.345, 29.9])
def test_bisection_brackets_a_known_threshold(threshold):
    fake = FakeProbe(threshold)
    lo, hi = _bisect(fake, 15.0, 30.0, 0.25)
    assert lo < threshold <= hi and hi - lo <= 0.25
    assert len(fake.angles) == math.ceil(math.log2(15.0 / 0.25))  # each probe halves the bracket


def test_rebracket_keeps_a_bracket_that_still_holds_with_two_probes():
    fake = FakeProbe(22.3)  # inside [22 - 0.25, 22.5 + 0.25]
    assert _rebracket(fake, 22.0, 22.5, 0.25, 15.0, 30.0) == (21.75, 22.75)
    assert fake.angles == [22.75, 21.75]  # the high end first: the low probe starts from a flow above it


def test_rebracket_moves_up_by_doubling_steps_when_the_high_end_stops():
    fake = FakeProbe(24.0)  # the longer dwell raised theta_stop by about 2 deg
    lo, hi = _rebracket(fake, 22.0, 22.5, 0.25, 15.0, 30.0)
    assert fake.angles == [22.75, 23.25, 24.25]  # steps 0.5, 1.0
    assert (lo, hi) == (23.25, 24.25) and lo < 24.0 <= hi


def test_rebracket_moves_down_by_doubling_steps_when_the_low_end_flows():
    fake = FakeProbe(20.0)
    lo, hi = _rebracket(fake, 22.0, 22.5, 0.25, 15.0, 30.0)
    assert fake.angles == [22.75, 21.75, 21.25, 20.25, 18.25]  # high end flows; low end down by 0.5, 1, 2
    assert (lo, hi) == (18.25, 20.25) and lo < 20.0 <= hi


def test_rebracket_stops_at_the_flow_angle_and_at_low():
    fake = FakeProbe(29.9)
    assert _rebracket(fake, 28.0, 28.5, 0.5, 15.0, 30.0) == (29.0, 30.0)  # the flow angle counts as flowing
    assert fake.angles == [29.0]
    fake = FakeProbe(14.0)  # flows down to low: refused with the remedy
    with pytest.raises(ConfigError, match="still flows at low = 15 deg; lower it"):
        _rebracket(fake, 16.0, 16.5, 0.25, 15.0, 30.0)
    assert fake.angles[-1] == 15.0


def converge(threshold_of_dwell, *, dwell=0.5, longest=8.0, precision=0.25, margin=0.25):
    """Run the observation-time loop on fake probes whose threshold depends on the dwell."""
    asked = []

    def pass_prober(d, factor):
        asked.append((d, factor))
        return FakeProbe(threshold_of_dwell(d))

    out = _converge(pass_prober, dwell, low=15.0, flow_angle=30.0, precision=precision, longest_dwell=longest,
                    margin=margin, log=lambda line: None)
    return out, asked


def test_convergence_ends_when_theta_stop_moves_less_than_the_precision():
    out, asked = converge(lambda d: 22.0 + 1.0 / d)  # saturates: moves 1, 0.5, 0.25, 0.125 deg per doubling
    changes = np.abs(np.diff([p["theta_stop"] for p in out["passes"]]))
    assert out["converged"] is True and out["systematic_error"] == changes[-1] < 0.25
    assert np.all(changes[:-1] >= 0.25)  # it did not stop earlier than the rule says
    assert asked == [(0.5, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 16.0)][:len(asked)]
    assert out["dwell_final"] == asked[-1][0]
    for p in out["passes"]:  # every pass brackets its own threshold
        assert p["bracket_low"] < 22.0 + 1.0 / p["dwell"] <= p["bracket_high"]
        assert p["bracket_high"] - p["bracket_low"] <= 0.25


def test_a_creep_law_does_not_converge_and_reports_its_last_change():
    out, asked = converge(lambda d: 24.0 - math.log2(d / 0.5))  # 1 deg lower per doubling, for ever
    assert [d for d, _ in asked] == [0.5, 1.0, 2.0, 4.0, 8.0]  # up to longest_dwell, not past it
    assert out["converged"] is False and out["dwell_final"] == 8.0
    assert out["systematic_error"] == pytest.approx(1.0, abs=0.25)  # 1 deg, within one bracket width
    assert out["bracket_low"] < 20.0 <= out["bracket_high"]


def test_one_pass_leaves_the_systematic_part_unknown():
    out, asked = converge(lambda d: 22.0, dwell=1.0, longest=1.5)
    assert len(asked) == 1 and out["systematic_error"] is None and out["converged"] is False


def test_a_first_pass_that_flows_at_low_is_refused():
    with pytest.raises(ConfigError, match="still flows at low"):
        converge(lambda d: 10.0)


# --------------------------------------------------------------------------------------------------
# The jammed base


def _min_image_distances(centres, box):
    delta = centres[:, None, :] - centres[None, :, :]
    delta -= box * np.round(delta / box)
    dist = np.sqrt((delta ** 2).sum(-1))
    return dist[np.triu_indices(len(centres), 1)]


@pytest.mark.parametrize("length, width, seed", [(20.0, 10.0, 1), (20.0, 10.0, 2), (40.0, 20.0, 3), (12.0, 7.5, 4)])
def test_saturated_monolayer_is_jammed_and_has_no_overlap(length, width, seed):
    """Random sequential adsorption of discs saturates at the jamming coverage 0.547 (Hinrichsen, Feder and
    Jossang, J. Stat. Phys. 44, 793 (1986)). Tolerance [0.52, 0.56]: a 20 d x 10 d box holds about 140
    discs and scatters by about one percent of coverage from seed to seed; the candidate grid lowers
    the mean by about 0.005."""
    centres = saturated_monolayer(length, width, seed)
    box = np.array([length, width])
    coverage = len(centres) * math.pi / 4.0 / (length * width)
    assert 0.52 <= coverage <= 0.56
    assert np.all((centres >= 0.0) & (centres < box))
    assert _min_image_distances(centres, box).min() >= 1.0 - 1e-12  # unit discs do not overlap
    # Saturated: no room for one more disc. Every point of the plane lies within one diameter of a kept
    # centre, up to the candidate grid's half-diagonal (a gap smaller than the grid can stay empty).
    points = np.random.default_rng(0).uniform((0.0, 0.0), box, size=(4000, 2))
    delta = points[:, None, :] - centres[None, :, :]
    delta -= box * np.round(delta / box)
    nearest = np.sqrt((delta ** 2).sum(-1)).min(axis=1)
    assert nearest.max() < 1.0 + SATURATION_SPACING * math.sqrt(0.5)


def test_saturated_monolayer_coverage_averages_to_the_jamming_limit():
    """Mean over 8 seeds on 20 d x 10 d: 0.547 (Hinrichsen et al. 1986) within 0.01, that is the candidate
    grid's bias (about 0.005) and 2.5 standard errors of the mean (each seed scatters by about 0.013)."""
    coverage = [len(saturated_monolayer(20.0, 10.0, seed)) * math.pi / 4.0 / 200.0 for seed in range(1, 9)]
    assert np.mean(coverage) == pytest.approx(0.547, abs=0.01)


def test_saturated_monolayer_follows_its_seed_and_refuses_a_tiny_box():
    a, b = saturated_monolayer(10.0, 6.0, 1), saturated_monolayer(10.0, 6.0, 1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, saturated_monolayer(10.0, 6.0, 2))
    with pytest.raises(ConfigError, match="too small for a saturated base"):
        saturated_monolayer(1.5, 6.0, 1)


def test_the_base_is_a_recorded_choice():
    jammed = PlaneSetup(length=10.0, width=6.0, base="jammed")
    assert len(jammed.base_centres()) == len(saturated_monolayer(10.0, 6.0, 1))
    assert jammed.to_dict()["base"] == "jammed"
    with pytest.raises(ConfigError, match="base = 'hex' must be one of"):
        PlaneSetup(base="hex")


# --------------------------------------------------------------------------------------------------
# The descent's read-out


def test_descent_stop_brackets_the_check_where_the_layer_went_calm():
    theta = 30.0 - 0.4 * np.arange(1, 13)
    ke = np.array([1e-1, 5e-2, 1e-2, 3e-3, 8e-4, 2e-4, 5e-5, 1e-5, 2e-6, 5e-7, 1e-7, 1e-8])
    assert descent_stop(theta, ke, 1e-4, 5, 30.0) == (theta[6], theta[5])  # calm from the 7th check on
    assert descent_stop(theta[:9], ke[:9], 1e-4, 5, 30.0) is None  # only 3 calm checks: not ended calm
    assert descent_stop(theta[:5], np.full(5, 1e-6), 1e-4, 5, 30.0) == (theta[0], 30.0)  # calm at once


# --------------------------------------------------------------------------------------------------
# Tables and summaries


def test_the_shipped_table_reads_with_the_documented_defaults():
    rows = read_table(DATA / "plane-20x10" / CSV_NAME)
    assert rows and all(r["protocol"] == "bisection" and r["base"] == "rsa" for r in rows)
    for r in rows:
        assert r["systematic_error"] is None and r["converged"] is None and r["thickness_std"] is None
        assert r["statistical_error"] == pytest.approx(0.5 * (r["bracket_high"] - r["bracket_low"]))
        assert r["R_vertical"] == pytest.approx(r["R_measured"] / math.cos(math.radians(r["theta_stop"])))
        assert r["base_fraction"] == pytest.approx(r["n_base"] * math.pi / 4 / (r["length"] * r["width"]))
        assert r["dwell_final"] == r["dwell"]
    for line in summarize(rows):
        assert line["protocol"] == "bisection" and line["systematic_error"] is None and line["converged"] is None
        assert line["statistical_error"] == pytest.approx(math.hypot(line["error"], line["seed_std"]))


def _converged_result(seed, theta, systematic, converged=True):
    setup = PlaneSetup(thickness=6.0, seed=seed, base="jammed").to_dict()
    return {"setup": setup, "protocol": "converged", "theta_stop": theta, "bracket_low": theta - 0.125,
            "bracket_high": theta + 0.125, "precision": 0.25, "statistical_error": 0.125,
            "systematic_error": systematic, "converged": converged, "dwell_final": 4.0, "longest_dwell": 4.0,
            "measured_thickness": 5.7, "thickness_std": 0.4, "R_vertical": 5.7 / math.cos(math.radians(theta)),
            "base": "jammed", "base_fraction": 0.545, "probes": [], "n_grains": 700, "n_base": 140,
            "simulated_time_probes": 10.0, "simulated_time_prepare": 0.9, "wall_time": 100.0,
            "engine_version": "LIGGGHTS-PUBLIC 3.8.0"}


def test_rows_of_new_results_are_typed_and_summarized_with_both_error_parts(tmp_path):
    table = TABLES["plane"]
    path = tmp_path / CSV_NAME
    table.write(path, table.rows([_converged_result(1, 23.0, 0.1), _converged_result(2, 23.5, 0.2, False)]))
    rows = read_table(path)
    assert [r["converged"] for r in rows] == [True, False]  # bools, not text
    assert rows[0]["protocol"] == "converged" and rows[0]["base"] == "jammed" and rows[0]["rate"] is None
    (line,) = summarize(rows)
    assert line["systematic_error"] == 0.2 and line["converged"] is False  # the worst seed's
    assert line["theta_stop"] == 23.25 and line["error"] == pytest.approx(0.375)
    assert line["statistical_error"] == pytest.approx(math.hypot(0.375, math.sqrt(0.125)))
    assert line["protocol"] == "converged" and line["base"] == "jammed" and line["thickness_std"] == 0.4


def test_an_old_result_file_gets_the_defaults_too():
    result = _converged_result(1, 23.0, 0.1)
    for name in ("protocol", "statistical_error", "systematic_error", "converged", "dwell_final",
                 "longest_dwell", "thickness_std", "R_vertical", "base", "base_fraction"):
        del result[name]
    del result["setup"]["base"]
    row = TABLES["plane"].row(result)
    assert row["protocol"] == "bisection" and row["base"] == "rsa" and row["systematic_error"] is None
    assert row["statistical_error"] == 0.125 and plane_defaults(result)["setup"]["base"] == "rsa"


# --------------------------------------------------------------------------------------------------
# Campaign and CLI options


def test_campaign_defaults_to_the_converged_protocol_and_records_it():
    campaign = Campaign("unused", (2.0,), (1,), profile=NEVER_RUN)
    assert campaign.protocol == PROTOCOLS[0] == "converged"
    assert campaign.options()["protocol"] == "converged" and campaign.describe()["longest_dwell"] == 4.0
    descent = Campaign("unused", (2.0,), (1,), profile=NEVER_RUN, protocol="descent", rate=0.25)
    assert descent.options() | {} == {"low": 15.0, "precision": 0.5, "protocol": "descent", "rate": 0.25}
    with pytest.raises(ConfigError, match="protocol = 'slow' must be one of"):
        Campaign("unused", (2.0,), (1,), protocol="slow")
    with pytest.raises(ConfigError, match="longest_dwell = 0.5 s must be >= dwell = 1 s"):
        Campaign("unused", (2.0,), (1,), longest_dwell=0.5)
    with pytest.raises(ConfigError, match="rate = 0 is outside"):
        Campaign("unused", (2.0,), (1,), protocol="descent", rate=0)


@pytest.mark.parametrize("recorded, argv, message", [
    ({}, [], "holds bisection runs, not converged: give --protocol bisection to resume it"),
    ({"protocol": "descent", "rate": 1.0}, ["--protocol", "descent", "--rate", "0.25"],
     "was run with rate = 1.0, not 0.25"),
])
def test_a_folder_keeps_its_protocol(tmp_path, capsys, recorded, argv, message):
    """A shipped folder (campaign.json without a protocol) holds bisections: it is not resumed as another."""
    out = tmp_path / "c"
    out.mkdir()
    (out / "campaign.json").write_text(json.dumps({"kind": "plane", "profile": {"engine": "liggghts"}} | recorded))
    assert main(["dem", "plane", "--R", "2", "--out", str(out), "--binary", "true", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (out / "results").exists()


@pytest.mark.parametrize("option, message", [
    (["--protocol", "slow"], "argument --protocol: invalid choice: 'slow'"),
    (["--rate", "0"], "argument --rate: 0 is outside (0, 100] deg/s"),
    (["--rate", "200"], "argument --rate: 200 is outside"),
    (["--rate", "nan"], "argument --rate: invalid number"),
    (["--longest-dwell", "-1"], "argument --longest-dwell: -1 must be > 0"),
    (["--longest-dwell", "0"], "argument --longest-dwell: 0 must be > 0"),
    (["--longest-dwell", "0.5"], "longest_dwell = 0.5 s must be >= dwell = 1 s"),
    # an option the protocol does not use is refused, not silently dropped
    (["--rate", "0.5"], "--rate applies to --protocol descent, not converged"),
    (["--protocol", "bisection", "--longest-dwell", "4"], "--longest-dwell applies to --protocol converged, not bisection"),
    (["--protocol", "descent", "--precision", "0.2"], "--precision applies to --protocol converged or bisection, not descent"),
    (["--base", "hex"], "argument --base: invalid choice: 'hex'"),
    (["--base-coverage", "0.6"], "argument --base-coverage: 0.6 is outside (0, 0.54]"),
    (["--ke-stop", "0"], "argument --ke-stop: 0 must be > 0"),
])
def test_protocol_options_are_checked_as_parsed(tmp_path, capsys, option, message):
    assert main(["dem", "plane", "--R", "2", "--out", str(tmp_path / "c"), "--binary", "true", *option]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("granflow: error:") and message in err[0], err
    assert not (tmp_path / "c").exists()


# --------------------------------------------------------------------------------------------------
# Tiny real runs (R = 2 on a 6 d x 6 d footprint, a fraction of a simulated second each)

TINY = PlaneSetup(thickness=2.0, length=6.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=0.05,
                  dwell=0.25, max_dwell=0.5)


def test_descent_lowers_the_angle_at_its_rate_and_counts_rotation(tmp_path, engine_profile):
    rate, low = 20.0, 10.0
    result = descend_at_rate(TINY, tmp_path, engine_profile, rate=rate, low=low)
    theta = np.array(result["descent_theta"])
    # One check every check_interval: the angle at check k is flow_angle - rate * k * dt_check, to the
    # thermo output's printed digits (1e-6 deg).
    expected = TINY.flow_angle - rate * TINY.check_interval * np.arange(1, len(theta) + 1)
    np.testing.assert_allclose(theta, expected, atol=1e-6)
    assert low <= result["bracket_low"] < result["theta_stop"] < result["bracket_high"] <= TINY.flow_angle
    assert result["bracket_high"] - result["bracket_low"] == pytest.approx(rate * TINY.check_interval, abs=1e-6)
    assert result["statistical_error"] == pytest.approx(0.5 * rate * TINY.check_interval, abs=1e-6)
    # kpg, the criterion, is translational plus rotational energy per grain in m g d (8 printed digits).
    kef, ker, kpg = (np.array(result[f"descent_{k}"]) for k in ("kef", "ker", "ke"))
    mgd = TINY.density * math.pi / 6 * TINY.diameter ** 3 * TINY.gravity * TINY.diameter
    np.testing.assert_allclose(kpg, (kef + ker) / (result["n_grains"] * mgd), rtol=1e-6, atol=1e-14)
    assert ker[0] > 0.05 * (kef[0] + ker[0])  # a flowing layer spins: leaving rotation out would matter
    assert np.all(kpg[-TINY.calm_checks:] < TINY.ke_stop) and kpg[-TINY.calm_checks - 1] >= TINY.ke_stop
    assert result["protocol"] == "descent" and result["rate"] == rate and result["systematic_error"] is None
    assert 0.45 < result["base_fraction"] < 0.55 and result["thickness_std"] > 0.0
    assert (tmp_path / "stop_angle.json").exists()


def test_converged_measurement_doubles_the_dwell_on_a_jammed_base(tmp_path, engine_profile):
    setup = PlaneSetup(**{**TINY.to_dict(), "base": "jammed"})
    result = converged_stop_angle(setup, tmp_path, engine_profile, low=12.0, precision=4.0, longest_dwell=0.5)
    passes = result["passes"]
    assert [p["dwell"] for p in passes] == [0.25, 0.5][:len(passes)] and len(passes) == 2
    assert [p["max_dwell"] for p in passes] == [0.5, 1.0]
    assert result["dwell_final"] == 0.5 and result["protocol"] == "converged"
    change = abs(passes[1]["theta_stop"] - passes[0]["theta_stop"])
    assert result["systematic_error"] == change and result["converged"] is (change < 4.0)
    lo, hi = result["bracket_low"], result["bracket_high"]
    assert 12.0 <= lo < result["theta_stop"] < hi <= 30.0 and hi - lo <= 4.0
    assert (lo, hi) == (passes[1]["bracket_low"], passes[1]["bracket_high"])
    dwells = [p["dwell"] for p in result["probes"]]
    assert dwells == [0.25] * passes[0]["n_probes"] + [0.5] * passes[1]["n_probes"]
    assert all((tmp_path / "dwell-0.5" / pathlib.Path(p["run_dir"]).name).is_dir()
               for p in result["probes"][passes[0]["n_probes"]:])
    assert 0.52 <= result["base_fraction"] <= 0.56 and result["base"] == "jammed"


@pytest.mark.liggghts
def test_descent_campaign_through_the_cli(tmp_path, capsys):
    out = tmp_path / "c"
    status = main(["dem", "plane", "--protocol", "descent", "--rate", "20", "--low", "10", "--R", "2",
                   "--length", "6", "--width", "6", "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    (row,) = read_table(out / CSV_NAME)
    assert row["protocol"] == "descent" and row["rate"] == 20.0 and row["n_probes"] == 0
    assert 10.0 <= row["bracket_low"] < row["theta_stop"] < row["bracket_high"] <= 30.0
    assert json.loads((out / "campaign.json").read_text())["protocol"] == "descent"


def test_a_descent_row_has_no_dwell():
    # a descent lowers the angle continuously: its row carries its rate, not the set-up's probe dwell
    result = _converged_result(1, 23.0, None) | {"protocol": "descent", "rate": 0.25, "dwell_final": None,
                                                 "longest_dwell": None, "converged": None}
    row = TABLES["plane"].row(result)
    assert row["protocol"] == "descent" and row["rate"] == 0.25
    assert row["dwell_final"] is None and row["longest_dwell"] is None
    assert TABLES["plane"].row(result | {"protocol": "bisection"})["dwell_final"] == result["setup"]["dwell"]
