"""Cross-engine comparison of campaign tables (granflow.dem.compare, `granflow dem compare`).

Side A is the recorded LIGGGHTS campaign data/dem/plane-20x10 (two seeds per thickness, brackets
0.46875 deg wide); side B is made from it here (engine "lammps", angles shifted by chosen amounts), so
every expected number follows by hand from the recorded rows.
"""

from __future__ import annotations

import math
import pathlib

import pytest

from granflow.cli import main
from granflow.dem import compare
from granflow.dem.campaign import CSV_COLUMNS, HEAP_COLUMNS, TABLES, read_table

DATA = pathlib.Path(__file__).parents[1] / "data" / "dem"
RECORDED = DATA / "plane-20x10" / "stop_angles.csv"
WIDTH = 0.46875  # every recorded bracket


def shifted(rows, shifts, drop=(), **changes):
    """Rows of another engine: each thickness's stop angle and bracket moved by shifts[R] deg."""
    out = []
    for r in rows:
        if r["R_nominal"] in drop:
            continue
        s = shifts.get(r["R_nominal"], 0.0)
        out.append(r | {"theta_stop": r["theta_stop"] + s, "bracket_low": r["bracket_low"] + s,
                        "bracket_high": r["bracket_high"] + s, "engine": "lammps",
                        "engine_version": "22 Jul 2025 - Update 4"} | changes)
    return out


def write_plane(path, rows):
    TABLES["plane"].write(path, [{c: r[c] for c in CSV_COLUMNS} for r in rows])
    return path


def test_plane_comparison_by_hand(tmp_path):
    a = read_table(RECORDED)
    b = read_table(write_plane(tmp_path / "stop_angles.csv", shifted(a, {2.0: 0.3, 6.0: 3.0}, drop=(20.0,))))
    rows = {r["R_nominal"]: r for r in compare.compare_rows(a, b)}
    assert sorted(rows) == [2.0, 4.0, 6.0, 10.0, 14.0, 20.0]
    assert rows[2.0]["engine_a"] == "liggghts" and rows[2.0]["engine_b"] == "lammps"
    # R = 14: both seeds in the same bracket, 21.328125 its centre, so the error is that one bracket's,
    # w / sqrt(12): two seeds in one bracket share its rounding, which does not average down
    r14 = rows[14.0]
    assert r14["theta_a"] == pytest.approx(21.328125) and r14["seed_std_a"] == 0.0
    assert r14["sigma_a"] == pytest.approx(WIDTH / math.sqrt(12.0), rel=1e-12)
    assert r14["delta"] == pytest.approx(0.0, abs=1e-12) and r14["agree"] is True
    assert r14["sigma"] == pytest.approx(math.sqrt(2.0) * WIDTH / math.sqrt(12.0), rel=1e-12)
    # R = 2: seeds 26.015625 and 27.890625: s = 1.875 / sqrt(2); sigma^2 = s^2 / 2 + w^2 / 12
    r2 = rows[2.0]
    s = 1.875 / math.sqrt(2.0)
    assert r2["seed_std_a"] == pytest.approx(s, rel=1e-12)
    assert r2["sigma_a"] == pytest.approx(math.sqrt(s ** 2 / 2 + WIDTH ** 2 / 12), rel=1e-12)
    assert r2["delta"] == pytest.approx(0.3, abs=1e-12)
    assert r2["tolerance"] == pytest.approx(2.0 * math.sqrt(2.0) * r2["sigma_a"], rel=1e-12)  # 2 sigma > 0.5
    assert r2["low_a"] == 25.78125 and r2["high_a"] == 28.125  # the union of the brackets
    assert r2["agree"] is True
    # R = 6: shifted 3 deg, far beyond max(0.5, 2 sigma) (sigma about 0.5 deg there)
    assert rows[6.0]["delta"] == pytest.approx(3.0) and rows[6.0]["agree"] is False
    assert rows[6.0]["tolerance"] < 3.0
    # R = 20: only on A
    assert rows[20.0]["agree"] is None and math.isnan(rows[20.0]["delta"]) and rows[20.0]["n_seeds_b"] == 0


def test_the_half_degree_floor_holds_where_two_sigma_is_smaller():
    a = read_table(RECORDED)
    for shift, agree in ((0.49, True), (0.51, False)):
        rows = {r["R_nominal"]: r for r in compare.compare_rows(a, shifted(a, {14.0: shift}))}
        assert 2.0 * rows[14.0]["sigma"] < 0.5 and rows[14.0]["tolerance"] == 0.5
        assert rows[14.0]["agree"] is agree


def test_one_seed_has_only_its_bracket_for_error():
    a = [r for r in read_table(RECORDED) if r["seed"] == 1]
    row = compare.compare_rows(a, shifted(a, {}))[0]
    assert row["n_seeds_a"] == 1 and row["sigma_a"] == pytest.approx(WIDTH / math.sqrt(12.0))


def test_rounding_noise_in_a_set_up_float_is_not_a_difference():
    # A descent's precision is rate x check interval, which carries rounding noise (0.1 * 0.05 gives
    # 0.005000000000000001): values within 1e-12 relative are one set-up (setup_differs, as resuming and
    # sweep read them), 1e-10 apart are two.
    a = read_table(RECORDED)
    noisy = shifted(a, {}, width=10.0 + 1e-14)
    assert compare.compare_rows(a, noisy)
    with pytest.raises(ValueError, match="differ in their set-up"):
        compare.compare_rows(a, shifted(a, {}, width=10.0 + 1e-9))


def test_tables_of_different_set_ups_kinds_or_mixed_engines_are_refused(tmp_path):
    a = read_table(RECORDED)
    with pytest.raises(ValueError, match=r"differ in their set-up \(width: \[10.0\] vs \[5.0\]\)"):
        compare.compare_rows(a, shifted(a, {}, width=5.0))
    assert compare.compare_rows(a, shifted(a, {}, width=5.0), check_setup=False)
    with pytest.raises(ValueError, match="mixes engines"):
        compare.compare_rows(a, a[:2] + shifted(a[2:], {}))
    with pytest.raises(ValueError, match="no rows"):
        compare.compare_rows(a, [])
    heap = read_table(DATA / "heap-rates" / "heap.csv")
    with pytest.raises(ValueError, match="plane table and .* is not"):
        compare.compare_rows(a, heap)
    with pytest.raises(ValueError, match="does not exist"):
        compare.compare_tables(tmp_path / "nothing.csv", RECORDED)
    with pytest.raises(ValueError, match="holds no campaign table"):
        compare.compare_tables(tmp_path, RECORDED)


def heap_row(length, rate, seed, theta, err, steady=True, usable=True, engine="liggghts"):
    row = dict.fromkeys(HEAP_COLUMNS) | {"length": length, "width": 5.0, "rate": rate, "seed": seed,
                                         "steady": steady, "usable": usable, "theta_heap": theta,
                                         "theta_heap_std": err, "geometry": "wedge", "engine": engine}
    return row


def test_heap_points_use_the_steady_seeds_and_their_own_errors():
    a = [heap_row(60.0, 2000.0, 1, 24.0, 0.3), heap_row(60.0, 2000.0, 2, 24.4, 0.4, usable=False),
         heap_row(60.0, 2000.0, 3, math.nan, math.nan, steady=False)]
    b = [heap_row(60.0, 2000.0, 1, 23.5, 0.2, engine="lammps")]
    (row,) = compare.compare_rows(a, b)
    assert (row["geometry"], row["length"], row["width"], row["rate"]) == ("wedge", 60.0, 5.0, 2000.0)
    # Only the usable run counts (as in the figures and fits): seed 1; seed 3 never became steady.
    assert row["n_seeds_a"] == 1 and row["n_usable_a"] == 1 and row["usable_a"] is True
    assert row["theta_a"] == pytest.approx(24.0) and row["sigma_a"] == pytest.approx(0.3)
    assert row["sigma_b"] == pytest.approx(0.2)
    assert row["delta"] == pytest.approx(-0.5)
    assert row["tolerance"] == pytest.approx(max(0.5, 2.0 * math.hypot(0.3, 0.2)), rel=1e-12) and row["agree"] is True
    # Where no run is usable, the steady ones stand in, flagged: their mean and spread, usable False.
    none_usable = [r | {"usable": False} for r in a]
    (flagged,) = compare.compare_rows(none_usable, b)
    assert flagged["n_seeds_a"] == 2 and flagged["n_usable_a"] == 0 and flagged["usable_a"] is False
    assert flagged["theta_a"] == pytest.approx(24.2)
    s = 0.4 / math.sqrt(2.0)
    assert flagged["sigma_a"] == pytest.approx(math.sqrt(s ** 2 / 2 + (0.3 ** 2 + 0.4 ** 2) / 4), rel=1e-12)
    assert "(2 seeds, none usable)" in compare.to_markdown([flagged])
    # One seed is named in the singular.
    assert "(1 seed)" in compare.to_markdown([row]) and "1 seeds" not in compare.to_markdown([row])


def test_heap_set_ups_are_checked_at_the_points_both_tables_have():
    # A filled box's pile height goes with its length: LIGGGHTS at 45 and 60 d against LAMMPS at 45 d
    # alone is one point compared, not a set-up difference (it was refused: pile_height [26.5, 34] vs [26.5]).
    def box(length, seed, engine="liggghts", **change):
        return heap_row(length, 2000.0, seed, 24.0, 0.3, engine=engine) | {
            "geometry": "box", "pile_height": 0.5 * length + 4.0, "friction": 0.5} | change

    a = [box(45.0, 1), box(45.0, 2), box(60.0, 1)]
    rows = compare.compare_rows(a, [box(45.0, 1, "lammps")])
    assert [(r["length"], r["agree"]) for r in rows] == [(45.0, True), (60.0, None)]
    # A difference at the shared point is still refused, and one at a point only A has is not looked at.
    with pytest.raises(ValueError, match="friction"):
        compare.compare_rows(a, [box(45.0, 1, "lammps", friction=0.3)])
    assert len(compare.compare_rows(a[:2] + [box(60.0, 1, friction=0.3)], [box(45.0, 1, "lammps")])) == 2


def test_across_geometry_matches_box_and_wedge_points_and_compares_R(tmp_path, capsys):
    # Issue 10's equivalence: a filled box (A) against the reduced heap (B) at the same L, W, Q.
    box = [heap_row(45.0, 2000.0, s, t, 0.3) | {"geometry": "box", "pile_height": 26.5, "R": r, "R_std": 0.2,
                                                "R_vertical": r / math.cos(math.radians(t)),
                                                "theta_surface": 23.5, "theta_surface_std": 0.1}
           for s, t, r in ((1, 24.0, 5.0), (2, 24.6, 5.4))]
    wedge = [heap_row(45.0, 2000.0, s, t, 0.2) | {"bed_depth": 14.0, "wedge_angle": 20.0, "initial_angle": 28.0,
                                                  "exit_height": 5.0, "R": r, "R_std": 0.1,
                                                  "R_vertical": r / math.cos(math.radians(t)),
                                                  "theta_surface": u, "theta_surface_std": 0.05}
             for s, t, r, u in ((1, 24.5, 5.1, 23.95), (2, 24.9, 5.5, 24.05))]
    # Matched by geometry (the default), the two are different points, each missing on the other side.
    with pytest.raises(ValueError, match="bed_depth"):  # the geometries differ in their set-up columns
        compare.compare_rows(box, wedge)
    by_geometry = compare.compare_rows(box, wedge, check_setup=False)
    assert [r["geometry"] for r in by_geometry] == ["box", "wedge"] and all(r["agree"] is None for r in by_geometry)
    (row,) = compare.compare_rows(box, wedge, across_geometry=True)
    assert (row["geometry_a"], row["geometry_b"]) == ("box", "wedge") and "geometry" not in row
    assert row["theta_a"] == pytest.approx(24.3) and row["theta_b"] == pytest.approx(24.7)
    assert row["delta"] == pytest.approx(0.4)
    # No 0.5 deg floor across geometries: the tolerance is 2 sigma alone.
    assert row["tolerance"] == pytest.approx(2.0 * row["sigma"], rel=1e-12)
    assert row["agree"] is (0.4 <= 2.0 * row["sigma"])
    # R is compared vertically: means of R / cos(theta), errors R_std scaled the same way.
    r_a = [5.0 / math.cos(math.radians(24.0)), 5.4 / math.cos(math.radians(24.6))]
    r_b = [5.1 / math.cos(math.radians(24.5)), 5.5 / math.cos(math.radians(24.9))]
    assert row["R_a"] == pytest.approx(sum(r_a) / 2) and row["R_b"] == pytest.approx(sum(r_b) / 2)
    spread_b = abs(r_b[1] - r_b[0]) / math.sqrt(2.0)
    errors_b = [0.1 * r_b[0] / 5.1, 0.1 * r_b[1] / 5.5]
    assert row["R_sigma_b"] == pytest.approx(math.sqrt(spread_b ** 2 / 2 + sum(e * e for e in errors_b) / 4), rel=1e-12)
    assert row["delta_R"] == pytest.approx(row["R_b"] - row["R_a"]) and row["agree_R"] is True
    # The surface angle, the check: means and errors like theta's, from theta_surface and its spread.
    assert row["surface_a"] == pytest.approx(23.5) and row["surface_b"] == pytest.approx(24.0)
    assert row["surface_sigma_b"] == pytest.approx(math.sqrt((0.1 / math.sqrt(2)) ** 2 / 2 + 2 * 0.05 ** 2 / 4), rel=1e-12)
    assert row["delta_surface"] == pytest.approx(0.5) and row["agree_surface"] is (0.5 <= 2 * row["sigma_surface"])
    # The grains must still be the same: a friction difference is refused, geometry columns are not.
    with pytest.raises(ValueError, match="friction"):
        compare.compare_rows(box, [w | {"friction": 0.3} for w in wedge], across_geometry=True)
    with pytest.raises(ValueError, match="heap tables"):
        compare.compare_rows(read_table(RECORDED), read_table(RECORDED), across_geometry=True)
    # The CLI renders it with the geometries as the sides and R columns.
    for name, rows in (("box", box), ("wedge", wedge)):
        TABLES["heap"].write(tmp_path / name / "heap.csv", [{c: r.get(c) for c in HEAP_COLUMNS} for r in rows])
    assert main(["dem", "compare", str(tmp_path / "box"), str(tmp_path / "wedge"), "--across-geometry",
                 "--out", str(tmp_path / "eq")]) == 0
    out = capsys.readouterr().out
    assert "θ_heap box [deg]" in out and "θ_heap wedge [deg]" in out and "R wedge [d]" in out
    assert "| 45, 5, 2000 |" in out and "within 2σ" in out
    (back,) = read_table(tmp_path / "eq.csv")
    assert back["delta"] == pytest.approx(0.4) and back["geometry_b"] == "wedge"
    # A length only the box has comes first and is missing on the wedge's side: the sides are still
    # named by the geometries of a point both have, not "-".
    longer = [r | {"length": 30.0} for r in box]
    text = compare.to_markdown(compare.compare_rows(longer + box, wedge, across_geometry=True))
    assert text.index("| 30, 5, 2000 |") < text.index("| 45, 5, 2000 |")
    assert "θ_heap wedge [deg]" in text and "θ_heap - [deg]" not in text
    # Points sorted with numbers as numbers: 45 d before 240 d (as text, "240" came first).
    rows = compare.compare_rows(box + [r | {"length": 240.0} for r in box], wedge, across_geometry=True)
    assert [r["length"] for r in rows] == [45.0, 240.0]


def test_cli_prints_markdown_and_writes_csv_and_md_that_read_back(tmp_path, capsys):
    b = write_plane(tmp_path / "lammps" / "stop_angles.csv",
                    shifted(read_table(RECORDED), {6.0: 3.0}, drop=(20.0,)))
    status = main(["dem", "compare", str(RECORDED.parent), str(b.parent), "--out", str(tmp_path / "cmp")])
    out = capsys.readouterr().out
    assert status == 0
    assert "| 6 |" in out and "**no**" in out and "missing" in out
    assert "4 of 5 compared points agree" in out
    table = read_table(tmp_path / "cmp.csv")
    assert [r["R_nominal"] for r in table] == [2.0, 4.0, 6.0, 10.0, 14.0, 20.0]
    assert [r["agree"] for r in table] == [True, True, False, True, True, None]
    assert (tmp_path / "cmp.md").read_text() == out.split("wrote")[0]


@pytest.mark.parametrize("argv, message", [
    (["dem", "compare", "nowhere.csv", str(RECORDED)], "does not exist"),
    (["dem", "compare", str(RECORDED), str(DATA / "heap-rates" / "heap.csv")], "is not"),
])
def test_cli_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("granflow: error:") and message in err and len(err.strip().splitlines()) == 1


def approach(start, values, rate=2000.0, surface_offset=1.0):
    """A wedge heap table started at `start` deg: (seed, theta, theta error, R normal) per run; the
    surface lies `surface_offset` deg under the interface, +- 0.05 deg."""
    return [heap_row(60.0, rate, s, t, e) | {"initial_angle": start, "bed_depth": 14.0, "R": r, "R_std": 0.0,
                                             "R_vertical": r / math.cos(math.radians(t)),
                                             "theta_surface": t - surface_offset, "theta_surface_std": 0.05}
            for s, t, e, r in values]


def test_hysteresis_gap_its_error_and_verdict_by_hand(tmp_path, capsys):
    from granflow.angles import critical_angles
    from granflow.parameters import DEFAULT_PARAMETERS

    above = approach(28.0, [(1, 25.0, 0.2, 5.0), (2, 25.4, 0.2, 5.0)])
    below = approach(19.0, [(1, 23.0, 0.1, 5.0), (2, 23.2, 0.1, 5.0)], surface_offset=0.5)
    (row,) = compare.hysteresis_rows(above, below, params=DEFAULT_PARAMETERS)
    # The surfaces' gap, the check: 24.2 - 22.6, each side's error combined as theta's above (seed spread
    # and the runs' own 0.05 deg).
    assert row["surface_gap"] == pytest.approx(24.2 - 22.6)
    s_a = math.sqrt((0.4 / math.sqrt(2)) ** 2 / 2 + 2 * 0.05**2 / 4)
    s_b = math.sqrt((0.2 / math.sqrt(2)) ** 2 / 2 + 2 * 0.05**2 / 4)
    assert row["surface_sigma"] == pytest.approx(math.hypot(s_a, s_b), rel=1e-12)
    assert row["surface_significance"] == pytest.approx(1.6 / row["surface_sigma"])
    assert (row["initial_angle_above"], row["initial_angle_below"]) == (28.0, 19.0)
    assert row["gap"] == pytest.approx(25.2 - 23.1)
    s_a = math.sqrt((0.4 / math.sqrt(2)) ** 2 / 2 + 0.08 / 4)
    s_b = math.sqrt((0.2 / math.sqrt(2)) ** 2 / 2 + 0.02 / 4)
    assert row["sigma"] == pytest.approx(math.hypot(s_a, s_b), rel=1e-12)
    assert row["significance"] == pytest.approx(2.1 / math.hypot(s_a, s_b)) and row["two_angles"] is True
    radius = 0.5 * (row["R_above"] + row["R_below"])
    sed, ero = critical_angles(radius, DEFAULT_PARAMETERS)
    assert row["theta_sed"] == pytest.approx(float(sed)) and row["theta_ero"] == pytest.approx(float(ero))
    # Both approaches meeting: a gap within 2 sigma is the one-angle picture.
    (meet,) = compare.hysteresis_rows(above, approach(19.0, [(1, 25.1, 0.2, 5.0), (2, 25.3, 0.2, 5.0)]))
    assert abs(meet["gap"]) < 2 * meet["sigma"] and meet["two_angles"] is False and "theta_sed" not in meet
    # A point with no steady run on one side is missing, not a verdict.
    never_steady = [r | {"steady": False} for r in approach(19.0, [(1, 23.0, 0.1, 5.0)])]
    (lone,) = compare.hysteresis_rows(above, never_steady)
    assert lone["two_angles"] is None and math.isnan(lone["gap"])
    # Refusals: swapped starts, a set-up that differs in more than the start, a stop-angle table.
    with pytest.raises(ValueError, match="not steeper"):
        compare.hysteresis_rows(below, above)
    with pytest.raises(ValueError, match="bed_depth"):
        compare.hysteresis_rows(above, [r | {"bed_depth": 18.0} for r in below])
    with pytest.raises(ValueError, match="stop-angle table"):
        compare.hysteresis_rows(read_table(RECORDED), below)
    # The CLI.
    for name, rows in (("above", above), ("below", below)):
        TABLES["heap"].write(tmp_path / name / "heap.csv", [{c: r.get(c) for c in HEAP_COLUMNS} for r in rows])
    assert main(["dem", "hysteresis", str(tmp_path / "above"), str(tmp_path / "below"), "--out", str(tmp_path / "h")]) == 0
    out = capsys.readouterr().out
    assert "| wedge, 60, 5, 2000 |" in out and "two angles" in out and "2.10 ±" in out
    assert "| 24.20, 22.60, 1.60 ± " in out
    assert (tmp_path / "h.md").read_text() == out.split("wrote")[0]
    assert main(["dem", "hysteresis", str(tmp_path / "below"), str(tmp_path / "above")]) == 2
    assert "not steeper" in capsys.readouterr().err


def test_tables_from_before_the_interface_angle_compare_their_interface_angle():
    # data/dem/heap-rates was analysed when its theta_heap column held the surface angle: the comparison
    # takes theta_interface there (as the report does), with its error.
    legacy = read_table(DATA / "heap-rates" / "heap.csv")
    assert "parallel" not in legacy[0]
    rows = {r["rate"]: r for r in compare.compare_rows(legacy, legacy)}
    for r in legacy:
        assert rows[r["rate"]]["theta_a"] == pytest.approx(r["theta_interface"])
        assert rows[r["rate"]]["sigma_a"] == pytest.approx(r["theta_interface_err"])
        assert rows[r["rate"]]["surface_a"] == pytest.approx(r["theta_surface"])


@pytest.mark.parametrize("changes", [{"protocol": "converged", "longest_dwell": 4.0},
                                     {"protocol": "descent", "rate": 1.0}])
def test_plane_tables_of_another_measurement_are_refused(tmp_path, changes):
    # the shipped table is one bisection per run (its rows from before the protocol columns read as such);
    # a converged or descent table of the same set-up measures another theta_stop and is not compared
    a = read_table(RECORDED)
    b = read_table(write_plane(tmp_path / "stop_angles.csv", shifted(a, {}, **changes)))
    with pytest.raises(ValueError, match=f"differ in their set-up .*protocol: \\['bisection'\\] vs "
                                         f"\\['{changes['protocol']}'\\]"):
        compare.compare_rows(a, b)
    assert compare.compare_rows(a, b, check_setup=False)[0]["agree"] is True


def test_a_hysteresis_gap_without_an_error_or_the_wrong_way_round_is_no_verdict_for_two_angles():
    # One seed a side whose interface fit left no error: sigma = 0, and a gap of any size would pass
    # "gap > 2 sigma". Unknown is not evidence: no verdict.
    above = [r | {"theta_heap_std": None} for r in approach(28.0, [(1, 25.0, 0.2, 5.0)])]
    below = [r | {"theta_heap_std": None} for r in approach(19.0, [(1, 24.99, 0.1, 5.0)])]
    (row,) = compare.hysteresis_rows(above, below)
    assert row["sigma"] == 0.0 and row["gap"] == pytest.approx(0.01)
    assert row["two_angles"] is None and math.isnan(row["significance"])
    assert "no error known" in compare.hysteresis_markdown([row])
    # From below settling higher than from above, by more than 2 sigma: neither picture, said so.
    (turned,) = compare.hysteresis_rows(approach(28.0, [(1, 23.0, 0.1, 5.0), (2, 23.2, 0.1, 5.0)]),
                                        approach(19.0, [(1, 25.0, 0.2, 5.0), (2, 25.4, 0.2, 5.0)]))
    assert turned["gap"] < -2 * turned["sigma"] and turned["two_angles"] is False
    text = compare.hysteresis_markdown([turned])
    assert "reversed" in text and "one angle" not in text.splitlines()[2]


def test_one_engine_at_two_time_steps_names_each_side_by_its_time_step(tmp_path, capsys):
    # The time-step check (data/dem/dt-convergence-*.md): the same engine and set-up but dt, compared with
    # --any-setup; the sides are named by what differs, in the table, the Markdown and the CSV.
    a = read_table(RECORDED)
    b = read_table(write_plane(tmp_path / "b" / "stop_angles.csv", [r | {"dt": 2e-5} for r in a]))
    rows = compare.compare_rows(a, b, check_setup=False)
    assert {(r["setup_a"], r["setup_b"]) for r in rows} == {("dt = 1e-05", "dt = 2e-05")}
    assert all(r["agree"] and r["delta"] == 0.0 for r in rows)
    text = compare.to_markdown(rows)
    assert "| θ_stop dt = 1e-05 [deg] | θ_stop dt = 2e-05 [deg] |" in text
    assert compare.to_csv(rows).splitlines()[0].startswith("R_nominal,engine_a,engine_b,setup_a,setup_b,")
    # Without --any-setup the same tables are refused, naming dt; an equal set-up carries no setup columns.
    assert main(["dem", "compare", str(RECORDED), str(tmp_path / "b")]) == 2
    assert "dt: [1e-05] vs [2e-05]" in capsys.readouterr().err
    assert "setup_a" not in compare.compare_rows(a, a)[0]


def test_hysteresis_gap_at_equal_thickness_moves_each_side_along_its_own_theta_of_r():
    # Two rates a side; R (vertical) set by hand. Above: 25.0 deg at R = 5, 24.0 at 7 (slope -0.5 deg/d);
    # below: 24.0 at 6, 23.5 at 8 (slope -0.25). At Q = 2000 the mean R is 5.5: above 25.0 - 0.5 x 0.5 =
    # 24.75, below 24.0 + 0.25 x 0.5 = 24.125, gap 0.625 (against 1.0 at equal Q).
    def side(start, points):
        rows = []
        for rate, theta, radius in points:
            rows += [r | {"R_vertical": radius, "R_std": 0.0} for r in
                     approach(start, [(1, theta, 0.2, radius), (2, theta, 0.2, radius)], rate=rate, surface_offset=1.0)]
        return rows

    above = side(28.0, [(2000.0, 25.0, 5.0), (4000.0, 24.0, 7.0)])
    below = side(19.0, [(2000.0, 24.0, 6.0), (4000.0, 23.5, 8.0)])
    rows = {r["rate"]: r for r in compare.hysteresis_rows(above, below)}
    low = rows[2000.0]
    assert low["gap"] == pytest.approx(1.0) and low["R_equal"] == pytest.approx(5.5)
    assert (low["slope_above"], low["slope_below"]) == (pytest.approx(-0.5), pytest.approx(-0.25))
    assert low["gap_equal_R"] == pytest.approx(0.625)
    assert low["surface_gap_equal_R"] == pytest.approx(0.625)  # the surfaces lie 1 deg under, both sides
    assert rows[4000.0]["gap_equal_R"] == pytest.approx((24.0 - 0.5 * 0.5) - (23.5 + 0.25 * 0.5))
    text = compare.hysteresis_markdown(list(rows.values()))
    assert "at equal R: R, gap, surfaces' gap" in text and "| 5.50, 0.62, 0.62 |" in text
    # One rate a side: no slope, no gap at equal R, and no such column.
    (one,) = compare.hysteresis_rows([r for r in above if r["rate"] == 2000.0], [r for r in below if r["rate"] == 2000.0])
    assert math.isnan(one["gap_equal_R"]) and "at equal R" not in compare.hysteresis_markdown([one])


def test_across_width_matches_points_at_one_rate_per_width(tmp_path, capsys):
    # Issue 10's width study: W = 5 d at Q = 2000 grains/s against W = 15 d at 6000 (both 400 grains/(s d)).
    def runs(width, rate, values):
        return [heap_row(120.0, rate, s, t, 0.2) | {"width": width, "rate_per_width": rate / width, "R": 7.0,
                                                    "R_std": 0.1, "R_vertical": 7.5, "theta_surface": u,
                                                    "theta_surface_std": 0.05, "bed_depth": 18.0}
                for s, t, u in values]

    narrow = runs(5.0, 2000.0, ((1, 22.8, 22.4), (2, 23.0, 22.6)))
    wide = runs(15.0, 6000.0, ((1, 22.2, 22.1), (2, 22.4, 22.3)))
    # By width and rate (the default) they are two different points.
    assert all(r["agree"] is None for r in compare.compare_rows(narrow, wide))
    (row,) = compare.compare_rows(narrow, wide, across_width=True)
    assert (row["geometry"], row["length"], row["rate_per_width"]) == ("wedge", 120.0, 400.0)
    assert (row["width_a"], row["width_b"]) == ("5", "15")
    assert row["delta"] == pytest.approx(-0.6) and row["delta_surface"] == pytest.approx(-0.3)
    # A set-up question: within 2 sigma, no 0.5 deg floor. sigma per side: the seeds' spread 0.1414 over
    # sqrt(2), with each run's 0.2 deg: sqrt(0.01 + 2 * 0.04 / 4).
    side = math.sqrt(0.1 ** 2 + 0.08 / 4)
    assert row["tolerance"] == pytest.approx(2.0 * math.hypot(side, side)) and row["agree"] is False
    with pytest.raises(ValueError, match="not both"):
        compare.compare_rows(narrow, wide, across_width=True, across_geometry=True)
    # One wide seed lengthened from 5 to 8 s of flow (the shipped 15 d seed 2): how long the steady state
    # was watched, not the set-up; compared, and the table names the difference. A time step is refused.
    narrow5 = [r | {"flow_time": 5.0} for r in narrow]
    wide58 = [wide[0] | {"flow_time": 5.0}, wide[1] | {"flow_time": 8.0}]
    (row,) = compare.compare_rows(narrow5, wide58, across_width=True)
    assert row["delta"] == pytest.approx(-0.6)
    assert (row["setup_a"], row["setup_b"]) == ("flow_time = 5.0", "flow_time = 5.0/8.0")
    with pytest.raises(ValueError, match=r"differ in their set-up \(dt: "):
        compare.compare_rows(narrow5, [r | {"dt": 1e-5} for r in wide58], across_width=True)
    for name, rows in (("w5", narrow), ("w15", wide)):
        (tmp_path / name).mkdir()
        TABLES["heap"].write(tmp_path / name / "heap.csv", [{c: r.get(c) for c in HEAP_COLUMNS} for r in rows])
    assert main(["dem", "compare", str(tmp_path / "w5"), str(tmp_path / "w15"), "--across-width",
                 "--out", str(tmp_path / "width")]) == 0
    out = capsys.readouterr().out
    assert "| geometry, L [d], Q/W [grains/(s d)] | θ_heap W = 5 d [deg] | θ_heap W = 15 d [deg] |" in out
    assert "| wedge, 120, 400 |" in out and "within 2σ" in out
    (back,) = read_table(tmp_path / "width.csv")
    assert back["width_b"] == 15.0 and back["delta"] == pytest.approx(-0.6)


def test_one_rule_for_same_set_up_values():
    from granflow.dem.campaign import distinct_values, setup_differs

    # numbers to 1e-12 relative, either side of a rounding boundary (12-digit rounding would split these)
    assert not setup_differs(0.12345678901249998, 0.12345678901250001)
    assert not setup_differs(0.1 * 0.05, 0.005) and setup_differs(0.005, 0.0051)
    assert not setup_differs(2, 2.0)
    # NaN is like NaN, a bool only like a bool, None like None
    assert not setup_differs(math.nan, math.nan) and setup_differs(math.nan, 1.0)
    assert setup_differs(True, 1) and not setup_differs(True, True)
    assert not setup_differs(None, None) and setup_differs(None, 0.0)
    assert distinct_values([0.1 * 0.05, 0.005, None, 0.5, None]) == [0.1 * 0.05, None, 0.5]
