"""The main job on the committed DEM results: what each product says and draws, checked against the model
and against fits run here (no engine runs; the DEM results are read from data/dem/)."""

import io
import json
import pathlib

import matplotlib.image
import numpy as np
import pytest

from granflow import ModelParameters, critical_angles, plotting
from granflow.fitting import fit
from granflow.report import JOINT
from granflow.reproduce import (PRODUCTS, build_box_length_study, build_continuum, build_dynamics,
                                build_heap_snapshot, build_hysteresis_approach, build_phase_diagram, build_plane_snapshot, build_report,
                                build_velocity_profile, collect, datasets, reproduce)

#: The checkout's committed DEM results.
DATA_DIR = pathlib.Path(__file__).resolve().parents[1] / "data"
pytestmark = pytest.mark.skipif(not (DATA_DIR / "dem" / "plane-20x10").is_dir(), reason="no DEM results in this copy")


@pytest.fixture(scope="module")
def results():
    return collect(DATA_DIR, ModelParameters(), bootstrap=0, log=lambda line: None)


def _lines(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def test_phase_diagram_draws_the_joint_fit_it_reports(results):
    data = datasets(results.plane_summary, results.heap_rates)
    joint = fit(data["DEM plane"] + data["DEM heap"], ("xi", "D"), results.params)  # run here, not taken from results
    ax = build_phase_diagram(results)["fig3_phase_diagram.png"].axes[0]
    fitted = [line for line in ax.get_lines() if line.get_label().startswith("fit ")]
    assert len(fitted) == 2  # one legend entry per curve
    sed_line, ero_line = fitted
    r = sed_line.get_xdata()
    sed, ero = critical_angles(r, joint.params)
    np.testing.assert_allclose(sed_line.get_ydata(), sed, rtol=1e-6)  # the optimizer's own tolerance, 1e-12 in xi, D
    np.testing.assert_allclose(ero_line.get_ydata(), ero, rtol=1e-6)
    assert r"\theta_{sed}" in sed_line.get_label() and r"\theta_{ero}" in ero_line.get_label()
    # a parameter on its bound is said to be so in the legend, and only then
    shown = {"xi": r"$\xi$", "D": "D"}
    for name in joint.names:
        marked = f"{shown[name]}={joint.values[name]:.2f} (at its bound)" in sed_line.get_label()
        assert marked == (name in joint.at_bound)
    # every legend entry is one artist: no label shared by two curves, the R = 1 guide labelled
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(texts) == len(set(texts))
    guide = [line for line in ax.get_lines() if list(line.get_xdata()) == [1.0, 1.0]]
    assert [g.get_label() for g in guide] == [plotting.R_ONE_LABEL] and plotting.R_ONE_LABEL in texts


def test_phase_diagram_points_are_the_fitted_points_at_vertical_R(results):
    # The DEM points drawn on Fig. 3 are those the fits see: plane and heap at the model's vertical R.
    data = datasets(results.plane_summary, results.heap_rates)
    ax = build_phase_diagram(results)["fig3_phase_diagram.png"].axes[0]
    drawn = {c.get_label(): c.lines[0] for c in ax.containers}
    for name, key in (("DEM plane", r"\theta_{stop}"), ("DEM heap", r"\theta_{heap}")):
        (label,) = [k for k in drawn if key in k]
        np.testing.assert_allclose(sorted(drawn[label].get_xdata()), sorted(data[name].R), rtol=1e-12)
        np.testing.assert_allclose(sorted(drawn[label].get_ydata()), sorted(data[name].theta), rtol=1e-12)
    # vertical, not the settled (normal) thickness of the table: R / cos(theta_stop)
    measured = np.array([row["R_measured"] for row in results.plane_summary])
    (label,) = [k for k in drawn if r"\theta_{stop}" in k]
    assert np.all(np.sort(drawn[label].get_xdata()) > np.sort(measured))


def test_report_numbers_are_those_of_a_fit_run_here(results):
    data = datasets(results.plane_summary, results.heap_rates)
    plane = fit(data["DEM plane"], ("xi", "D"), results.params)
    text = build_report(results)["report.md"]
    row = next(line for line in text.splitlines() if line.startswith("| DEM plane | xi, D |"))
    assert f"xi = {plane.values['xi']:.3g}, D = {plane.values['D']:.3g}" in row
    assert f"| {plane.reduced_chi2:.2f} | {plane.rms:.2f} | {plane.n_excluded} (left out) |" in row
    assert "Model parameters used: mu_eff = 0.364 (tan 20°), a = 0.5, phi_sol = 23.4°, xi = 4.7, D = 0.94" in text
    assert "These are the paper's" in text


def test_snapshots_fill_the_canvas_and_say_when_the_colour_scale_clips(results):
    for build, clipped in ((build_plane_snapshot, False), (build_heap_snapshot, True)):
        fig = next(iter(build(results).values()))
        fig.savefig(io.BytesIO(), format="png", dpi=150)
        ax, bar = fig.axes
        box = ax.get_position()  # after drawing: the box the equal aspect left, in figure fractions
        # the axes and colour bar span the canvas but for the labels' room (before: 0.65 and 0.51 of the width)
        assert bar.get_position().x1 - box.x0 > 0.75, build.__name__
        assert box.height > 0.75, build.__name__
        tight = fig.get_tightbbox()  # no label off the canvas
        assert tight.x0 >= 0 and tight.y0 >= 0 and tight.x1 <= fig.get_figwidth() and tight.y1 <= fig.get_figheight()
        discs = ax.collections[0]
        speeds = discs.get_array()
        assert (speeds.max() > discs.norm.vmax) == clipped
        assert discs.colorbar.extend == ("max" if clipped else "neither")


def test_velocity_profile_draws_the_tangent_that_gives_the_recorded_thickness(results):
    prof = results.heap_profile
    ax = build_velocity_profile(results)["heap_velocity_profile.png"].axes[0]
    tangent = next(line for line in ax.get_lines() if line.get_gid() == "crossover tangent")
    (v_s, v_0), (d_s, d_0) = tangent.get_xdata(), tangent.get_ydata()
    assert v_0 == 0.0 and d_0 == pytest.approx(prof["R"], abs=1e-9)  # R as recorded in the run's result
    assert d_s == prof["crossover"]["steepest"] and v_s > 0
    # the tangent's slope is the smoothed profile's at the steepest point: it passes near the data there
    i = int(np.argmin(np.abs(prof["depth"] - d_s)))
    assert v_s == pytest.approx(prof["velocity"][i], rel=0.1)
    # this run has no inflection point: nothing is labelled so, and the rule used is named
    labels = [line.get_label() for line in ax.get_lines()]
    assert not any("inflection" in label for label in labels)
    assert ax.get_title() == "tangent at the steepest point (depth 0.25 d); the profile has no inflection point"


def test_dynamics_draws_the_stopped_marker_it_promises(results):
    ax = build_dynamics(results)["dynamics.png"].axes[0]
    ends = {line.get_gid(): line for line in ax.get_lines() if (line.get_gid() or "").startswith("layer end")}
    assert set(ends) == {"layer end: stopped", "layer end: stationary", "layer end: eroding"}
    stopped = ends["layer end: stopped"]
    assert list(stopped.get_xdata()) == [0.0] and stopped.get_marker() == "X" and not stopped.get_clip_on()
    assert stopped.get_zorder() > max(t.get_zorder() for t in ax.texts)  # above the arrows (annotations)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"layer ends stopped", "layer ends stationary", "layer ends still eroding"} <= set(legend)


def test_box_length_study_plots_interface_and_surface_means_of_each_length(results):
    from granflow import report
    from granflow.reproduce import HEAP_STUDY_RATE, box_length_points

    rows = results.heap_lengths
    assert rows and all(r["rate"] == HEAP_STUDY_RATE for r in rows)
    keys = [(r.get("geometry") or "box", r["length"], r["width"], r["seed"]) for r in rows]
    assert len(keys) == len(set(keys))  # a run shipped in two folders counts once
    points = box_length_points(rows)
    for point in points:
        group = [r for r in rows if (r.get("geometry") or "box") == point["geometry"] and r["length"] == point["length"]
                 and r["steady"] is True]
        good = [r for r in report.usable_heap_rows(group)]
        used = good or group
        assert point["usable"] is bool(good) and point["n_seeds"] == len(used)
        assert point["theta"] == pytest.approx(np.mean([report.heap_theta(r) for r in used]))  # the interface angle
        assert point["surface"] == pytest.approx(np.mean([r["theta_surface"] for r in used]))
    ax = build_box_length_study(results)["figS2_heap_box_length.png"].axes[0]
    drawn = {}
    for line in ax.get_lines():
        for x, y in zip(line.get_xdata(), line.get_ydata()):
            drawn.setdefault(float(x), set()).add(round(float(y), 9))
    for point in points:
        assert {round(point["theta"], 9), round(point["surface"], 9)} <= drawn[point["length"]]
    legend = " ".join(t.get_text() for t in ax.get_legend().get_texts())
    assert "interface" in legend and "surface" in legend
    assert ("not usable" in legend) is any(not p["usable"] for p in points)
    # The angle axis spans the usable points and their errors; an unusable point outside it is named at
    # the edge with its value.
    low, high = ax.get_ylim()
    for point in (p for p in points if p["usable"]):
        assert low < point["theta"] - point["theta_err"] and point["theta"] + point["theta_err"] < high
    clipped = [p for p in points if not p["usable"] and not low <= p["theta"] <= high]
    notes = " ".join(t.get_text() for t in ax.texts)
    for point in clipped:
        assert f"L = {point['length']:g} d: theta {point['theta']:.1f}°" in notes


def test_box_length_study_draws_the_longest_boxs_runs_over_time_beside_it(results, tmp_path):
    # The second panel: each run at the longest reduced heap, its surface angle per frame as its result
    # file holds it, and its steady window's mean from the table, so a window's length can be judged
    # against how the heap moves.
    from granflow.reproduce import _length_study_rows, length_study_series

    series = results.length_series
    longest = max(r["length"] for r in results.heap_lengths if r.get("geometry") == "wedge" and r["steady"] is True)
    tabled = sorted(r["seed"] for r in results.heap_lengths
                    if r.get("geometry") == "wedge" and r["length"] == longest and r["steady"] is True)
    assert series and [r["seed"] for r in series] == tabled and {r["length"] for r in series} == {longest}
    ax = build_box_length_study(results)["figS2_heap_box_length.png"].axes[1]
    lines = ax.get_lines()
    for run in series:
        t, a = np.asarray(run["times"]), np.asarray(run["angles"])
        window = t >= run["steady_start"]
        solid = [line for line in lines if line.get_label().startswith(f"seed {run['seed']}:")]
        assert len(solid) == 1 and np.array_equal(solid[0].get_ydata(), a[window])
        assert f"{run['theta_surface']:.2f}° over {t[window][-1] - t[window][0]:.1f} s" in solid[0].get_label()
        assert any(list(line.get_ydata()) == [run["theta_surface"]] * 2 for line in lines)  # the window's mean
    # A run whose result file is gone, or holds no series it can draw, is left out; with no steady
    # reduced heap there is no series.
    rows = _length_study_rows(DATA_DIR)
    (results_dir := tmp_path / series[0]["campaign"] / "results").mkdir(parents=True)
    assert length_study_series(tmp_path, rows) == ()
    shipped = sorted((DATA_DIR / series[0]["campaign"] / "results").glob("*.json"))
    for path in shipped:
        (results_dir / path.name).write_text(path.read_text())
    assert [r["seed"] for r in length_study_series(tmp_path, rows)] == [r["seed"] for r in series]
    first = json.loads(shipped[0].read_text())
    broken = [first | {"surface_angles": None}, first | {"surface_angles": first["surface_angles"][:-1]},
              first | {"setup": None}, {"seed": first["seed"]}]
    for bad in broken:
        (results_dir / shipped[0].name).write_text(json.dumps(bad))
        assert [r["seed"] for r in length_study_series(tmp_path, rows)] == [r["seed"] for r in series
                                                                            if r["seed"] != first["seed"]]
    (results_dir / shipped[0].name).write_text("{truncated")
    assert first["seed"] not in [r["seed"] for r in length_study_series(tmp_path, rows)]
    assert length_study_series(DATA_DIR, [r | {"steady": False} for r in rows]) == ()
    assert length_study_series(DATA_DIR, [{k: v for k, v in r.items() if k != "campaign"} for r in rows]) == ()


def test_heap_angle_series_draws_a_run_never_steady_dotted_and_refuses_a_broken_series():
    from granflow.plotting import plot_heap_angle_series

    run = {"seed": 3, "times": [0.0, 1.0, 2.0], "angles": [22.0, 21.5, 21.8], "steady_start": float("nan"),
           "theta_surface": float("nan"), "usable": False}
    ax = plot_heap_angle_series([run])
    (line,) = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
    assert line.get_label() == "seed 3 (never steady) (not usable)" and line.get_linestyle() == ":"
    assert list(line.get_ydata()) == run["angles"]
    with pytest.raises(ValueError, match="seed 3: 3 times but 2 surface angles"):
        plot_heap_angle_series([run | {"angles": [22.0, 21.5]}])


def test_reproduce_writes_what_the_results_hold(results, tmp_path):
    written = reproduce(tmp_path, results, log=lambda line: None)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["files"] == [p.name for p in written] and manifest["parameters"]["xi"] == 4.7
    assert len(written) == 13 and len(PRODUCTS) == 12
    assert (tmp_path / "report.md").read_text() == results.confrontation.markdown()
    image = matplotlib.image.imread(tmp_path / "fig3_phase_diagram.png")
    assert image.shape[0] > 500 and image.std() > 0.05  # a drawn figure, not a blank canvas
    assert not list(tmp_path.glob(".tmp-*"))  # atomic writes leave no temporary file


def test_hysteresis_figure_draws_every_run_of_both_sides_and_the_model_at_their_r(results):
    # The shipped pilot: L = 60 d, Q = 2000, two seeds from 28 deg (the equivalence runs) and two from 19;
    # its L = 45 d runs have no counterpart from below and stay out. Later pairs add panels of their own.
    runs = [r for r in results.hysteresis_runs if r["source"] in ("dem/heap-wedge-equivalence",
                                                                  "dem/heap-hysteresis-pilot-below")]
    assert sorted((r["side"], r["seed"]) for r in runs) == [("above", 1), ("above", 2), ("below", 1), ("below", 2)]
    assert {(r["length"], r["rate"]) for r in runs} == {(60.0, 2000.0)}
    fig = build_hysteresis_approach(results)["heap_hysteresis_dem.png"]
    assert len(fig.axes) == len({(r["source_pair"], r["point"]) for r in results.hysteresis_runs})
    (ax,) = [a for a in fig.axes if a.get_title().startswith("L = 60 d, W = 5 d, Q = 2000 grains/s")]
    lines = _lines(ax)
    (row,) = [r for r in results.confrontation.hysteresis if (r["length"], r["rate"]) == (60.0, 2000.0)]
    for run in runs:
        steady = lines[f"from {run['side']}, seed {run['seed']}"]
        t = np.asarray(run["times"])
        np.testing.assert_allclose(steady.get_xdata(), t[t >= run["steady_start"]])
        np.testing.assert_allclose(steady.get_ydata(), np.asarray(run["angles"])[t >= run["steady_start"]])
    model = lines[f"model $\\theta_{{ero}}$ at R = {row['R_model']:.1f} d"]
    assert model.get_ydata()[0] == pytest.approx(row["theta_ero"])
    assert f"surfaces {row['surface_gap']:+.2f}" in ax.get_title()


def test_continuum_figure_draws_the_solver_and_the_dem_heaps(results):
    # the continuum-vs-DEM figure: its curves are the solver's, run here, and its points the DEM tables'
    from granflow.continuum import dem
    from granflow.continuum.closures import Closure, steady_thickness
    from granflow.continuum.figures import single_angle_closure
    from granflow.continuum.scenarios import fed_heap

    fig = build_continuum(results)["continuum_heap.png"]
    hyst_ax, transient_ax = fig.axes
    lines = _lines(hyst_ax)
    closure = Closure(params=results.params)
    runs = [r for r in dem.load_heap_runs(DATA_DIR) if r["length"] == 45.0]
    points = dem.hysteresis_points(DATA_DIR)
    fluxes = {round(dem.flux_per_width(r["rate"], r["width"]), 12) for r in runs}
    fluxes = sorted(fluxes.union(*(np.round(points[s]["flux"], 12) for s in ("above", "below") if points[s])))
    r_q = steady_thickness(fluxes, closure.velocity, closure.exponent)
    theta_star = results.continuum.hysteresis["theta_star"]
    for label, c, start in (("two angles, from above", closure, 34.0), ("two angles, from below", closure, 16.0),
                            ("one angle, from below", single_angle_closure(theta_star, closure), 16.0)):
        line = lines[label]
        np.testing.assert_allclose(line.get_xdata(), r_q, rtol=1e-12)
        for i in (0, len(fluxes) - 1):  # the smallest and largest flux, re-run here
            run = fed_heap(fluxes[i], length=60.0, closure=c, start_angle=start, t_end=1500.0, saves=2)
            assert line.get_ydata()[i] == pytest.approx(run.slope_angle((15.0, 45.0), surface=False), abs=1e-9)
    above, below = lines["two angles, from above"].get_ydata(), lines["two angles, from below"].get_ydata()
    sed, ero = critical_angles(r_q, results.params)
    assert np.all(below < above) and np.all(above <= ero + 1e-6) and np.all(below >= sed - 1e-6)  # hysteresis
    # the DEM points of each side, with their source; without the hysteresis campaigns the opened-box
    # heaps stand in as "from above", labelled so
    if not any((DATA_DIR / folder / "heap.csv").exists() for folder in dem.HYSTERESIS_CAMPAIGNS["above"]):
        assert points["above_source"] == "dem/heap-rates"
    drawn = {c.get_label(): c for c in hyst_ax.containers}
    expected = {"DEM heap-rates: opened box (from above)" if points[f"{s}_source"] == "dem/heap-rates"
                else f"DEM from {s} ({points[f'{s}_source'].split('/')[-1]})": points[s]
                for s in ("above", "below") if points[s]}
    assert set(drawn) == set(expected) and expected
    for label, want in expected.items():
        np.testing.assert_allclose(drawn[label].lines[0].get_xdata(), want["R"])
        np.testing.assert_allclose(drawn[label].lines[0].get_ydata(), want["theta"])
    if points["above_source"] == "dem/heap-rates":  # the same heap points as Fig. 3's confrontation
        fig3 = datasets(results.plane_summary, results.heap_rates)["DEM heap"]
        shown = drawn["DEM heap-rates: opened box (from above)"].lines[0]
        np.testing.assert_allclose(sorted(shown.get_ydata()), sorted(fig3.theta), rtol=1e-12)
        np.testing.assert_allclose(sorted(shown.get_xdata()), sorted(fig3.R), rtol=1e-12)
    # the transient: the continuum box's grain count, re-run here for the first run
    model = [line for line in transient_ax.get_lines() if line.get_linestyle() == "-"]
    assert len(model) == len(runs)
    grains, _ = dem.model_series(runs[0], closure)
    np.testing.assert_allclose(model[0].get_ydata(), grains, rtol=1e-12)


def test_collect_uses_the_parameters_given(tmp_path):
    other = ModelParameters(xi=1e6)
    res = collect(tmp_path / "no-data", other, bootstrap=0, log=lambda line: None)  # no DEM data: only the published law
    assert res.params is other and res.confrontation.params is other and res.plane_summary is None
    text = res.confrontation.markdown()
    assert "xi = 1e+06" in text and "the paper's ξ" not in text and "These are the paper's" not in text
    assert JOINT not in res.confrontation.fits


def test_the_plane_campaign_is_the_converged_one_only_once_it_is_complete(tmp_path):
    # issue 11's converged campaign replaces the shipped bisections on Fig. 3 and in the report, but not
    # while it is half done (its campaign.json asks for more runs than its table holds)
    import shutil

    from granflow.reproduce import PLANE_CAMPAIGNS, plane_campaign

    shipped = DATA_DIR / "dem" / "plane-20x10"
    assert plane_campaign(tmp_path) == PLANE_CAMPAIGNS[-1] == "dem/plane-20x10"
    converged = tmp_path / PLANE_CAMPAIGNS[0]
    converged.mkdir(parents=True)
    asked = json.loads((shipped / "campaign.json").read_text())
    (converged / "campaign.json").write_text(json.dumps(asked))
    lines = (shipped / "stop_angles.csv").read_text().splitlines()
    (converged / "stop_angles.csv").write_text("\n".join(lines[:-1]) + "\n")  # the last run not done yet
    assert plane_campaign(tmp_path) == "dem/plane-20x10"
    shutil.copy(shipped / "stop_angles.csv", converged / "stop_angles.csv")
    assert plane_campaign(tmp_path) == PLANE_CAMPAIGNS[0]


def test_a_hysteresis_pair_the_test_refuses_is_left_out_with_a_line_not_an_error(tmp_path):
    # the shipped pilot's two tables, one of them with another bed depth: the test refuses the pair
    # (set-ups that differ in more than their start); reproduce logs it and goes on
    from granflow.dem.campaign import HEAP_COLUMNS, TABLES, read_table
    from granflow.parameters import DEFAULT_PARAMETERS
    from granflow.reproduce import HYSTERESIS_PAIRS, hysteresis_test

    above, below = HYSTERESIS_PAIRS[0]
    for folder, change in ((above, {}), (below, {"bed_depth": 18.0})):
        rows = [r | change for r in read_table(DATA_DIR / folder / "heap.csv")]
        TABLES["heap"].write(tmp_path / folder / "heap.csv", [{c: r.get(c) for c in HEAP_COLUMNS} for r in rows])
    lines = []
    assert hysteresis_test(tmp_path, DEFAULT_PARAMETERS, log=lines.append) == []
    assert len(lines) == 1 and "left out" in lines[0] and "bed_depth" in lines[0]
    assert len(hysteresis_test(DATA_DIR, DEFAULT_PARAMETERS, log=lines.append)) >= 1 and len(lines) == 1


def test_the_width_test_pairs_the_narrow_and_wide_heaps_by_rate_per_width_and_logs_a_refused_pair(tmp_path):
    # the shipped theta_heap(R) table standing in for the narrow side, and its Q = 2500 runs as if 15 d
    # wide at three times the rate for the wide side: one point compared (500 grains/(s d)), the other
    # rates only narrow
    from granflow.dem.campaign import HEAP_COLUMNS, TABLES, read_table
    from granflow.reproduce import WIDTH_PAIRS, width_pending, width_test

    narrow, wide = WIDTH_PAIRS[0]
    shipped = read_table(DATA_DIR / "dem" / "heap-saturated-rates" / "heap.csv")
    pair = [r | {"width": 15.0, "rate": 3 * r["rate"]} for r in shipped if r["rate"] == 2500.0]
    assert pair and all(r["rate_per_width"] == 500.0 for r in pair)

    def place(folder, rows):
        TABLES["heap"].write(tmp_path / folder / "heap.csv", [{c: r.get(c) for c in HEAP_COLUMNS} for r in rows])

    lines = []
    assert width_pending(tmp_path) == []  # neither side: nothing to say
    place(narrow, shipped)
    assert width_test(tmp_path, log=lines.append) == []  # no wide side yet: no test, no line,
    # but a sentence for the report that the test has not run, naming the side that is missing
    assert width_pending(tmp_path) == [f"The width test has not run: {wide} has no finished run yet, "
                                       f"{narrow} has {len(shipped)} finished runs."]
    place(wide, pair)
    assert width_pending(tmp_path) == []
    (row,) = width_test(tmp_path, log=lines.append)
    assert (row["length"], row["rate_per_width"], row["width_a"], row["width_b"]) == (240.0, 500.0, "5", "15")
    assert row["delta"] == pytest.approx(0.0) and row["agree"] is True and row["source"] == f"{narrow} + {wide}"
    place(wide, [r | {"theta_heap": r["theta_heap"] + 3.0} for r in pair])  # the wide heap 3 deg steeper
    (row,) = width_test(tmp_path, log=lines.append)
    assert row["delta"] == pytest.approx(3.0) and row["agree"] is False
    place(wide, [r | {"bed_depth": 18.0} for r in pair])  # another bed: not a test of the width alone
    assert width_test(tmp_path, log=lines.append) == []
    assert len(lines) == 1 and "[width]" in lines[0] and "left out" in lines[0] and "bed_depth" in lines[0]


def test_the_heap_points_come_from_the_first_campaign_with_usable_runs_at_two_rates(tmp_path):
    # Fig. 3's and the report's DEM heap points: theta_heap(R) at saturation once it exists, else the
    # hysteresis heaps from above (L = 120 d) once two rates are usable there, else the round-1 boxes.
    from granflow import report
    from granflow.dem.campaign import HEAP_COLUMNS, TABLES, read_table
    from granflow.reproduce import HEAP_POINT_CAMPAIGNS, heap_point_campaign

    boxes = read_table(DATA_DIR / "dem" / "heap-rates" / "heap.csv")
    usable = report.usable_heap_rows(boxes)
    assert len({r["rate"] for r in usable}) == 2  # the shipped boxes: 2000 and 6000 usable
    (tmp_path / "dem" / "heap-rates").mkdir(parents=True)
    (tmp_path / "dem" / "heap-rates" / "heap.csv").write_text((DATA_DIR / "dem" / "heap-rates" / "heap.csv").read_text())
    assert heap_point_campaign(tmp_path)[0] == "dem/heap-rates" == HEAP_POINT_CAMPAIGNS[-1]

    def place(folder, rows):
        TABLES["heap"].write(tmp_path / folder / "heap.csv", [{c: r.get(c) for c in HEAP_COLUMNS} for r in rows])

    place(HEAP_POINT_CAMPAIGNS[1], usable[:1])  # one rate usable: not enough for theta_heap(R)
    assert heap_point_campaign(tmp_path)[0] == "dem/heap-rates"
    place(HEAP_POINT_CAMPAIGNS[1], usable)
    folder, rows = heap_point_campaign(tmp_path)
    assert folder == HEAP_POINT_CAMPAIGNS[1] and len(rows) == len(usable)
    place(HEAP_POINT_CAMPAIGNS[0], usable)
    assert heap_point_campaign(tmp_path)[0] == HEAP_POINT_CAMPAIGNS[0]
