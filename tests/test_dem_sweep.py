"""One knob, several plane campaigns side by side (granflow.dem.sweep, `granflow dem sweep`).

The campaigns are made from the recorded campaign data/dem/plane-20x10 (two seeds per thickness) by
changing one set-up column and shifting the stop angles by chosen amounts, so every expected number
follows by hand: a shift moves a thickness's mean and leaves its standard error.
"""

from __future__ import annotations

import csv
import io
import math
import pathlib

import pytest

from granflow.cli import main
from granflow.dem import sweep
from granflow.dem.campaign import CSV_COLUMNS, TABLES, read_table
from granflow.dem.compare import plane_points

DATA = pathlib.Path(__file__).parents[1] / "data" / "dem"
RECORDED = DATA / "plane-20x10" / "stop_angles.csv"


def variant(shift, drop=(), **changes):
    """The recorded rows with every stop angle and bracket moved by `shift` deg and set-up `changes`."""
    return [r | {"theta_stop": r["theta_stop"] + shift, "bracket_low": r["bracket_low"] + shift,
                 "bracket_high": r["bracket_high"] + shift} | changes
            for r in read_table(RECORDED) if r["R_nominal"] not in drop]


def test_dwell_sweep_by_hand():
    # Dwells 2, 0.5, 1 s (given out of order) shifted by +0.5, -0.5, 0: the knob's trend is exactly 0.5 deg
    # per doubling at every R, the last step (1 -> 2 s) 0.5 deg, the spread 1 deg.
    tables = [variant(0.5, dwell=2.0), variant(-0.5, dwell=0.5), variant(0.0, dwell=1.0)]
    got = sweep.sweep_rows(tables, ["d2", "d05", "d1"], against="dwell")
    assert got["varying"] == ["dwell"]
    assert [c["label"] for c in got["campaigns"]] == ["dwell 0.5", "dwell 1", "dwell 2"]
    recorded = plane_points(read_table(RECORDED))
    assert [r["R_nominal"] for r in got["rows"]] == sorted(recorded)
    for row in got["rows"]:
        point = recorded[row["R_nominal"]]
        assert [row[f"theta_{k}"] for k in range(3)] == pytest.approx([point["theta"] + s for s in (-0.5, 0, 0.5)])
        assert row["sigma_0"] == pytest.approx(point["sigma"])
        assert row["spread"] == pytest.approx(1.0)
        assert row["slope"] == pytest.approx(0.5)
        # Equal errors: the slope's error is sigma / sqrt(sum (u - mean u)^2) with u = -1, 0, 1.
        assert row["slope_sigma"] == pytest.approx(point["sigma"] / math.sqrt(2.0))
        assert row["last_change"] == pytest.approx(0.5)
        assert row["last_change_sigma"] == pytest.approx(math.sqrt(2.0) * point["sigma"])
        assert row["n_seeds_1"] == 2 and len(row["seeds_1"].split(" / ")) == 2
        assert row["simulated_0"] is not None


def test_the_cost_is_each_campaigns_own_mean_simulated_time():
    # Given out of dwell order, each campaign with its own times: 10 s more per doubling of the dwell; a
    # run without a simulated time gives no cost for its thickness ("-"), the others keep theirs.
    def timed(dwell, extra):
        return [r | {"simulated_time": r["simulated_time"] + extra} for r in variant(0.0, dwell=dwell)]

    broken = [r | {"simulated_time": None} if (r["R_nominal"], r["seed"]) == (6.0, 2) else r
              for r in timed(4.0, 20.0)]
    got = sweep.sweep_rows([timed(2.0, 10.0), broken, timed(1.0, 0.0)], ["d2", "d4", "d1"], against="dwell")
    recorded = read_table(RECORDED)
    for row in got["rows"]:
        times = [r["simulated_time"] for r in recorded if r["R_nominal"] == row["R_nominal"]]
        mean = sum(times) / len(times)
        assert row["simulated_0"] == pytest.approx(mean) and row["simulated_1"] == pytest.approx(mean + 10.0)
        assert row["simulated_2"] == (None if row["R_nominal"] == 6.0 else pytest.approx(mean + 20.0))
    cost = sweep.to_markdown(got).split("Cost:")[0].split("(granflow.dem.sweep).")[1]
    r14 = sum(r["simulated_time"] for r in recorded if r["R_nominal"] == 14.0) / 2
    assert f"| 14 | {r14:.1f} | {r14 + 10:.1f} | {r14 + 20:.1f} |" in cost
    assert "| 6 | " in cost and cost.split("| 6 | ")[1].split("\n")[0].endswith("| - |")
    written = {(r["label"], float(r["R_nominal"])): r["simulated_time"]
               for r in csv.DictReader(io.StringIO(sweep.to_csv(got)))}
    assert written[("dwell 4", 6.0)] == "" and float(written[("dwell 4", 14.0)]) == pytest.approx(r14 + 20.0)


def test_a_thickness_one_campaign_lacks_is_shown_missing():
    got = sweep.sweep_rows([variant(0.0, dwell=1.0), variant(0.3, drop=(20.0,), dwell=4.0),
                            variant(0.6, drop=(14.0, 20.0), dwell=2.0)], ["a", "b", "c"], against="dwell")
    by_R = {r["R_nominal"]: r for r in got["rows"]}
    # Ordered by dwell: 1, 2, 4 s. At R = 14 only dwells 1 and 4 s: spread 0.3, the last step 1 -> 4 s.
    assert by_R[14.0]["theta_1"] is None and by_R[14.0]["n_seeds_1"] == 0
    assert by_R[14.0]["spread"] == pytest.approx(0.3) and by_R[14.0]["last_change"] == pytest.approx(0.3)
    # At R = 20 only one campaign: no spread, no trend.
    assert by_R[20.0]["spread"] is None and by_R[20.0]["slope"] is None
    angles = sweep.to_markdown(got).split("(granflow.dem.sweep).")[0]
    assert "| 20 | - | 25" not in angles and angles.count(" - |") >= 4


def test_two_knobs_name_the_campaigns_by_both():
    got = sweep.sweep_rows([variant(0.0), variant(-0.4, length=100.0, width=20.0)], ["small", "paper"])
    assert got["varying"] == ["length", "width"]
    assert [c["label"] for c in got["campaigns"]] == ["length 20, width 10", "length 100, width 20"]
    assert all(r["slope"] is None and r["spread"] == pytest.approx(0.4) for r in got["rows"])


@pytest.mark.parametrize("tables, against, message", [
    ([variant(0.0)], None, "at least two"),
    ([variant(0.0), variant(0.5)], None, "do not differ"),
    ([variant(0.0), variant(0.0)[:3] + variant(0.0, dwell=2.0)[3:]], None, "mixes dwell"),
    ([variant(0.0), variant(0.0, dwell=2.0)], "ke_stop", "not a set-up column that varies"),
    ([variant(0.0), variant(0.0, stop_energy="total")], "stop_energy", "not a positive number"),
    ([variant(0.0), variant(0.0, dwell=0.0)], "dwell", "not a positive number"),
    ([variant(0.0), variant(0.0, dwell=-1.0)], "dwell", "not a positive number"),
    ([variant(0.0), variant(0.0, dwell=2.0), variant(0.5, dwell=2.0)], "dwell", "same set-up"),
    ([variant(0.0), variant(0.0, dwell=2.0, dt=2e-5)], "dwell", "dt vary too"),
])
def test_refusals(tables, against, message):
    with pytest.raises(ValueError, match=message):
        sweep.sweep_rows(tables, [f"t{i}" for i in range(len(tables))], against=against)


def test_the_trend_weighs_each_campaign_by_its_error():
    # At R = 6 three dwells, 1, 2 and 4 s: thetas 23, 24 and 23.5 with errors 0.1, 0.2 and 0.4 (brackets
    # widened to give them). By hand with u = 0, 1, 2 and w = 100, 25, 6.25: sum w = 131.25,
    # sum w u = 37.5, sum w u^2 = 50, sum w theta = 3046.875, sum w u theta = 893.75;
    # slope = (131.25 * 893.75 - 37.5 * 3046.875) / (131.25 * 50 - 37.5^2) = 3046.875 / 5156.25 = 0.590909...,
    # its error sqrt(131.25 / 5156.25) = 0.15954... An unweighted fit would give 0.25.
    def one(theta, sigma, dwell):
        # One seed: its standard error is the bracket's width over sqrt(12).
        half = 0.5 * sigma * math.sqrt(12.0)
        row = [r for r in read_table(RECORDED) if r["R_nominal"] == 6.0][0]
        return [row | {"theta_stop": theta, "bracket_low": theta - half, "bracket_high": theta + half, "dwell": dwell}]

    got = sweep.sweep_rows([one(23.0, 0.1, 1.0), one(24.0, 0.2, 2.0), one(23.5, 0.4, 4.0)], "abc", against="dwell")
    (row,) = got["rows"]
    assert [row[f"sigma_{k}"] for k in range(3)] == pytest.approx([0.1, 0.2, 0.4])
    assert row["slope"] == pytest.approx(3046.875 / 5156.25)
    assert row["slope_sigma"] == pytest.approx(math.sqrt(131.25 / 5156.25))
    assert row["last_change"] == pytest.approx(-0.5) and row["last_change_sigma"] == pytest.approx(math.hypot(0.2, 0.4))


def test_rounding_noise_is_not_a_set_up():
    # A descent's precision is rate x check interval: 0.25 x 0.08 gives 0.019999999999999574 on one row and
    # 0.020000000000003126 on another (as the shipped descent-1 table has). One set-up, not two.
    noisy = [r | {"precision": 0.02 + (4e-15 if i % 2 else -4e-16)} for i, r in enumerate(variant(0.0))]
    got = sweep.sweep_rows([noisy, variant(0.1, dwell=2.0, precision=0.02)], ["a", "b"])
    assert got["varying"] == ["dwell"]


def test_a_table_without_engine_reads_as_liggghts():
    old = [r | {"engine": None} for r in variant(0.0)]
    got = sweep.sweep_rows([old, variant(0.2, dwell=2.0)], ["old", "new"])
    assert got["varying"] == ["dwell"]


def test_a_column_that_does_not_apply_still_tells_campaigns_apart():
    # Two descents (their rates) beside a bisection (rate None): three campaigns, the bisection's label
    # without a rate.
    got = sweep.sweep_rows([variant(0.0), variant(-0.3, protocol="descent", rate=1.0),
                            variant(-0.1, protocol="descent", rate=0.25)], ["b", "d1", "d025"])
    assert got["varying"] == ["protocol", "rate"]
    assert [c["label"] for c in got["campaigns"]] == ["protocol bisection", "protocol descent, rate 1",
                                                      "protocol descent, rate 0.25"]


def test_a_jammed_base_is_not_labelled_with_the_coverage_it_does_not_use():
    # The jammed base's rows keep base_coverage's default (0.5), unused; its label says "base jammed"
    # alone, while the rsa campaigns keep their coverage. The coverage still tells 0.3 from 0.5 apart.
    got = sweep.sweep_rows([variant(-1.0, base="rsa", base_coverage=0.3), variant(0.0, base="rsa"),
                            variant(-0.2, base="jammed")], ["0.3", "0.5", "jammed"])
    assert got["varying"] == ["base", "base_coverage"]
    assert [c["label"] for c in got["campaigns"]] == ["base rsa, base_coverage 0.3", "base rsa, base_coverage 0.5",
                                                      "base jammed"]


def test_descents_against_their_rate_give_the_zero_rate_limit_by_hand():
    # Descents at 1, 0.5 and 0.25 deg/s stopping 1, 0.5 and 0.25 deg under the recorded angles (a lag of
    # tau = 1 s), their precision rate x 0.02 s varying with the rate: theta_0 is the recorded angle and
    # tau = 1 s exactly. With equal errors sigma the intercept's error is sigma sqrt(sum r^2 / (n sum r^2 -
    # (sum r)^2)) = sigma sqrt(1.3125 / (3 x 1.3125 - 1.75^2)) = sigma sqrt(1.3125 / 0.875).
    def descent(rate):
        return variant(-rate, protocol="descent", rate=rate, precision=0.02 * rate)

    got = sweep.sweep_rows([descent(1.0), descent(0.25), descent(0.5)], ["d1", "d025", "d05"], against="rate")
    assert [c["rate"] for c in got["campaigns"]] == [0.25, 0.5, 1.0]
    recorded = plane_points(read_table(RECORDED))
    for row in got["rows"]:
        point = recorded[row["R_nominal"]]
        assert row["limit"] == pytest.approx(point["theta"])
        assert row["lag_time"] == pytest.approx(1.0)
        assert row["limit_sigma"] == pytest.approx(point["sigma"] * math.sqrt(1.3125 / 0.875))
    md = sweep.to_markdown(got)
    assert "at rate → 0 [deg] | lag time [s] |" in md and "1.00 ±" in md
    assert "limit" in sweep.to_csv(got).splitlines()[0]
    # a dwell sweep has no such column; descents with another knob varying beside the rate are refused
    assert "limit" not in sweep.sweep_rows([variant(0.0), variant(0.5, dwell=2.0)], "ab", against="dwell")["rows"][0]
    with pytest.raises(ValueError, match="dt vary too"):
        sweep.sweep_rows([descent(1.0), [r | {"dt": 2e-5} for r in descent(0.25)]], "ab", against="rate")


def write_plane(path, rows):
    TABLES["plane"].write(path, [{c: r[c] for c in CSV_COLUMNS} for r in rows])
    return path


def test_cli_prints_markdown_and_writes_csv_and_md(tmp_path, capsys):
    b = write_plane(tmp_path / "d2" / "stop_angles.csv", variant(0.5, dwell=2.0))
    assert main(["dem", "sweep", str(RECORDED.parent), str(b.parent), "--against", "dwell",
                 "--out", str(tmp_path / "dwell")]) == 0
    out = capsys.readouterr().out
    assert "| R [d] | dwell 1 [deg] | dwell 2 [deg] |" in out and "slope per doubling of dwell" in out
    assert (tmp_path / "dwell.md").read_text() == out.split("wrote")[0]
    back = read_table(tmp_path / "dwell.csv")
    assert len(back) == 2 * 6 and {r["label"] for r in back} == {"dwell 1", "dwell 2"}
    assert all(r["slope"] == pytest.approx(0.5) for r in back)


@pytest.mark.parametrize("argv, message", [
    (["dem", "sweep", str(RECORDED), "nowhere"], "does not exist"),
    (["dem", "sweep", str(RECORDED), str(DATA / "heap-rates" / "heap.csv")], "heap table"),
    (["dem", "sweep", str(RECORDED), str(RECORDED)], "do not differ"),
])
def test_cli_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("granflow: error:") and message in err and len(err.strip().splitlines()) == 1
