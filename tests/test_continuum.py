"""The depth-averaged erosion-deposition solver: conservation, invariants, convergence, analytic limits."""

import math
import pathlib

import numpy as np
import pytest

from granflow.angles import critical_angles
from granflow.continuum.analytic import open_heap_steady, uphill_wave
from granflow.continuum.closures import (
    Closure, arrest_cycles, deposition_rate_cycles, exchange_rate, rolling_flux, steady_thickness,
)
from granflow.continuum.scenarios import fed_heap, released_mass
from granflow.continuum.solver import simulate
from granflow.dynamics import grain_cycles
from granflow.energy import collision_ratio, fixed_point_energy, kinetic_gain
from granflow.cooperativity import n_flu
from granflow.parameters import DEFAULT_PARAMETERS

BRDG = dict(angles="single", theta_star=25.0, deposition="linear", deposition_rate=0.2, erosion_rate=0.2)


def test_arrest_cycles_agree_with_the_grain_recursion():
    # closed form of Eq. (5) iterated against granflow.dynamics.grain_cycles, cycle by cycle
    rng = np.random.default_rng(3)
    for _ in range(40):
        r = rng.uniform(1.0, 30.0)
        sed, ero = critical_angles(r)
        theta = sed - rng.uniform(0.02, 10.0)
        alpha = collision_ratio(n_flu(r, DEFAULT_PARAMETERS))
        e0 = fixed_point_energy(alpha, kinetic_gain(ero, r))
        n_c = float(arrest_cycles(theta, r))
        assert math.ceil(n_c) == grain_cycles(theta, r, e0, max_cycles=5000).stop_cycle


def test_cycles_deposition_vanishes_at_theta_sed_and_grows_below():
    sed, _ = critical_angles(5.0)
    rates = deposition_rate_cycles(sed - np.array([1e-12, 1e-6, 0.1, 1.0, 5.0]), 5.0)
    assert np.all(np.diff(rates) > 0)
    assert rates[0] < 0.5 * rates[2]  # 1 / ln(1 / delta): a slow, logarithmic approach to 0
    assert float(deposition_rate_cycles(sed + 0.1, 5.0)) == 0.0


def test_exchange_is_zero_in_the_band_and_signed_outside():
    sed, ero = critical_angles(5.0)
    g = exchange_rate([sed - 1.0, 0.5 * (sed + ero), ero + 1.0], 5.0, Closure())
    assert g[0] < 0 and g[1] == 0 and g[2] > 0


def test_mass_is_conserved_to_round_off_and_r_stays_non_negative():
    # a released mass on an erodible slope: erosion, transport, deposition and outflow all happen
    res = released_mass(closure=Closure(), slope=23.0, length=150.0, dx=0.5, t_end=400.0, saves=21)
    assert res.outflow[-1] > 0
    assert res.mass_error() < 1e-12
    assert res.R.min() >= 0.0


def test_mass_is_conserved_in_a_closed_silo():
    res = fed_heap(1.0, length=60.0, closure=Closure(), bottom="wall", start_angle=30.0, t_end=300.0, dx=0.5)
    assert res.outflow[-1] == 0.0
    assert res.mass_error() < 1e-12


def test_uniform_layer_inside_the_band_stays_unchanged():
    r0 = 5.0
    sed, ero = critical_angles(r0)
    closure = Closure()
    n, dx = 200, 0.5
    x = (np.arange(n) + 0.5) * dx
    h0 = math.tan(math.radians(0.5 * (sed + ero))) * (n * dx - x)
    res = simulate(h0, np.full(n, r0), dx, 500.0, closure, inflow=float(rolling_flux(r0, closure.velocity, closure.exponent)),
                   bottom="open", saves=5)
    assert np.max(np.abs(res.R[-1] - r0)) < 1e-12
    assert np.max(np.abs(res.h[-1] - h0)) < 1e-12


@pytest.mark.parametrize("start", [32.0, 18.0])
def test_open_heap_single_angle_steady_profile(start):
    # BCRE/BRdG: steady open heap at theta* with uniform flux Q, R = (Q/u0)^(1/(n+1)), from either side
    closure = Closure(**BRDG)
    q = 1.0
    theta_star, r_q = open_heap_steady(q, closure)
    res = fed_heap(q, length=60.0, closure=closure, bottom="edge", start_angle=start, t_end=1500.0, dx=0.5)
    inner = slice(10, -10)
    assert np.max(np.abs(res.bed_angle()[inner] - theta_star)) < 1e-6  # deg
    assert np.max(np.abs(res.R[-1][inner] / r_q - 1.0)) < 1e-6


def test_closed_silo_uphill_wave_speed_and_step():
    # BRdG: the deposition front climbs at exactly v_up, leaving a step R_Q + Q / v_up
    closure = Closure(**BRDG)
    q, length, dx = 1.0, 100.0, 0.25
    v_up, step = uphill_wave(q, closure)
    res = fed_heap(q, length=length, closure=closure, bottom="wall", start_angle=25.0, start_flow=True,
                   t_end=300.0, dx=dx, saves=7)
    h0 = res.h[0]
    fronts, steps = [], []
    for k in range(2, len(res.times)):
        eta = res.h[k] - h0
        i = np.nonzero(eta > 0.5 * step)[0][0]
        fronts.append(res.x[i])
        # the conserved h + R well behind the smeared front (the first-order scheme leaves a thin
        # rolling tail there, R ~ 0.1 d, that the exact solution deposits at the front)
        behind = (res.x > res.x[i] + 15.0) & (res.x < length - 5.0)
        if behind.sum() > 40:
            steps.append(np.median(eta[behind] + res.R[k][behind]))
    speed = -np.polyfit(res.times[2:], fronts, 1)[0]
    assert abs(speed / v_up - 1.0) < 0.01  # measured 1e-15 at dx = 0.25 d (a whole number of cells per save)
    assert len(steps) >= 3 and np.max(np.abs(np.array(steps) / step - 1.0)) < 0.01  # measured 4.1e-3 to 5.0e-3


def _convergence_errors(cells):
    closure = Closure(**BRDG)
    length, t_end = 40.0, 20.0
    ts = math.tan(math.radians(25.0))

    def run(n):
        dx = length / n
        edges = np.linspace(0.0, length, n + 1)
        # exact cell averages of smooth initial data
        def avg(f_int):
            return (f_int(edges[1:]) - f_int(edges[:-1])) / dx
        k = 2 * math.pi / length
        h0 = avg(lambda x: ts * (length * x - 0.5 * x ** 2) - 0.3 * np.cos(k * x) / k)
        r0 = avg(lambda x: 3.0 * x - 0.5 * np.cos(2 * k * x) / (2 * k))
        inflow = float(rolling_flux(3.0, closure.velocity, closure.exponent))
        res = simulate(h0, r0, dx, t_end, closure, inflow=inflow, bottom="open", bottom_slope=ts, saves=2, cfl=0.5)
        return res.h[-1], res.R[-1]

    ref_h, ref_r = run(cells[-1] * 8)
    errors = []
    for n in cells:
        f = ref_h.size // n
        eh = np.mean(np.abs(run(n)[0] - ref_h.reshape(n, f).mean(axis=1)))
        er = np.mean(np.abs(run(n)[1] - ref_r.reshape(n, f).mean(axis=1)))
        errors.append(eh + er)
    return np.array(errors)


def test_grid_convergence_is_first_order():
    cells = [40, 80, 160, 320]
    errors = _convergence_errors(cells)
    order = np.log2(errors[:-1] / errors[1:])
    # Godunov (first-order upwind, forward Euler): expected order 1 on smooth data, reached from
    # above the coarsest grid (measured 0.88, 0.97, 1.05)
    assert np.all((order > 0.75) & (order < 1.2)), order
    assert abs(order[-1] - 1.0) < 0.1, order


def test_two_angle_heap_keeps_its_history_single_angle_does_not():
    q = 1.0
    two = Closure()
    r_q = float(steady_thickness(q, two.velocity, two.exponent))
    sed, ero = critical_angles(r_q)
    angles = {}
    for start in (34.0, 16.0):
        res = fed_heap(q, length=60.0, closure=two, bottom="edge", start_angle=start, t_end=1500.0, dx=0.5)
        angles[start] = res.slope_angle((15.0, 45.0), surface=False)
    assert sed - 1e-6 <= angles[16.0] < angles[34.0] <= ero + 1e-6
    assert angles[34.0] - angles[16.0] > 1.0


def _fast_and_reference(run):
    fast, ref = run("numba"), run("numpy")
    assert fast.steps == ref.steps
    return fast, ref


@pytest.mark.parametrize("bottom", ["edge", "wall"])
@pytest.mark.parametrize("closure", [Closure(), Closure(**BRDG), Closure(deposition="linear", deposition_rate=0.1,
                                                                       scaling="bcre", exponent=1.5)],
                         ids=["two-cycles", "single-brdg", "two-linear-bcre"])
def test_compiled_path_equals_the_numpy_reference_on_a_fed_heap(closure, bottom):
    # a heap fed from below (deposition front climbing) then eroding at its foot: every branch of the step
    pytest.importorskip("numba")
    fast, ref = _fast_and_reference(lambda m: fed_heap(1.0, length=60.0, closure=closure, bottom=bottom,
                                                       start_angle=18.0, t_end=400.0, dx=0.5, saves=9, method=m))
    assert np.max(np.abs(fast.h - ref.h)) < 1e-12 and np.max(np.abs(fast.R - ref.R)) < 1e-12  # d
    assert abs(fast.outflow[-1] - ref.outflow[-1]) < 1e-12 and fast.mass_error() < 1e-12
    assert np.max(np.abs(fast.R[-1] - fast.R[0])) > 0.5  # the run did something


def test_compiled_path_equals_the_numpy_reference_on_a_release_and_a_feed():
    pytest.importorskip("numba")
    fast, ref = _fast_and_reference(lambda m: released_mass(closure=Closure(), slope=23.0, length=150.0, dx=0.5,
                                                            t_end=400.0, saves=11, method=m))
    assert np.max(np.abs(fast.h - ref.h)) < 1e-12 and np.max(np.abs(fast.R - ref.R)) < 1e-12
    assert fast.outflow[-1] > 0 and abs(fast.outflow[-1] - ref.outflow[-1]) < 1e-12
    # a refill region and a velocity exponent that is no whole number of quarters (the general power)
    from granflow.continuum.scenarios import dem_box
    fast, ref = _fast_and_reference(lambda m: dem_box(1.0, closure=Closure(exponent=0.6), t_end=150.0, saves=5,
                                                      method=m))
    assert np.max(np.abs(fast.h - ref.h)) < 1e-12 and np.max(np.abs(fast.R - ref.R)) < 1e-12
    assert abs(fast.inflow[-1] - ref.inflow[-1]) < 1e-12 and fast.outflow[-1] > 0


def test_compiled_path_stops_at_max_steps_like_the_reference():
    pytest.importorskip("numba")
    for method in ("numba", "numpy"):
        with pytest.raises(ValueError, match="max_steps = 10 reached"):
            simulate(np.linspace(10.0, 0.0, 40), np.ones(40), 0.5, 100.0, inflow=1.0, method=method, max_steps=10)


def test_without_numba_auto_falls_back_to_numpy_and_numba_is_refused(monkeypatch):
    import granflow.continuum.solver as solver

    monkeypatch.setattr(solver, "_kernel", lambda: None)  # as where numba does not import
    ref = simulate(np.linspace(10.0, 0.0, 40), np.ones(40), 0.5, 20.0, inflow=1.0, method="numpy")
    auto = simulate(np.linspace(10.0, 0.0, 40), np.ones(40), 0.5, 20.0, inflow=1.0)
    assert np.array_equal(auto.h, ref.h) and np.array_equal(auto.R, ref.R)
    with pytest.raises(ValueError, match="method = 'numba' needs numba"):
        simulate(np.zeros(5), np.zeros(5), 1.0, 1.0, method="numba")


@pytest.mark.parametrize("kwargs, match", [
    (dict(angles="three"), "angles"),
    (dict(angles="single"), "theta_star"),
    (dict(angles="single", theta_star=25.0), "cycles"),
    (dict(erosion_rate=-1.0), "erosion_rate"),
    (dict(exponent=-0.5), "exponent"),
    (dict(deposition="fast"), "deposition"),
])
def test_bad_closure_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Closure(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(dx=0.0), "dx"),
    (dict(t_end=-1.0), "t_end"),
    (dict(bottom="sink"), "bottom"),
    (dict(inflow=-1.0), "inflow"),
    (dict(cfl=1.5), "cfl"),
    (dict(method="fortran"), "method"),
])
def test_bad_solver_input_is_refused(kwargs, match):
    args = dict(dx=1.0, t_end=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate(np.zeros(5), np.zeros(5), args.pop("dx"), args.pop("t_end"), **args)
    with pytest.raises(ValueError, match="negative"):
        simulate(np.zeros(5), -np.ones(5), 1.0, 1.0)


@pytest.mark.parametrize("command", ["flow", "continuum"])  # the name, and the older alias
def test_cli_heap_writes_fields_and_figure(command, tmp_path, capsys):
    from granflow.cli import main
    from granflow.continuum.io import read_fields_netcdf

    out = tmp_path / "heap"
    assert main([command, "heap", "--Q", "1", "--length", "20", "--t-end", "50", "--saves", "3",
                 "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().err == ""  # --quiet: no progress bar
    assert {p.name for p in out.iterdir()} == {"fields.csv", "fields.nc", "spacetime_profiles.png", "summary.json"}
    lines = (out / "fields.csv").read_text().splitlines()
    assert lines[1] == "t,x,h,R" and len(lines) == 2 + 3 * 40
    # the NetCDF file holds the same fields as the CSV, and the solver's (run again here)
    data, attrs = read_fields_netcdf(out / "fields.nc")
    table = np.loadtxt(out / "fields.csv", delimiter=",", skiprows=2)
    np.testing.assert_allclose(data["h"].ravel(), table[:, 2], rtol=1e-9)  # the CSV's 10 significant digits
    np.testing.assert_allclose(data["R"].ravel(), table[:, 3], rtol=1e-9, atol=1e-12)
    ref = fed_heap(1.0, length=20.0, t_end=50.0, saves=3)
    assert np.array_equal(data["h"], ref.h) and np.array_equal(data["R"], ref.R) and np.array_equal(data["x"], ref.x)
    assert np.array_equal(data["t"], ref.times) and np.array_equal(data["outflow"], ref.outflow)
    assert attrs["closure_angles"] == "two" and attrs["closure_erosion_rate"] == Closure().erosion_rate and attrs["model_xi"] == 4.7
    assert attrs["steps"] == ref.steps and attrs["bottom"] == "edge"
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporary file
    # the figure: space-time diagrams of R and h, profiles of h and of R
    import matplotlib.image
    image = matplotlib.image.imread(out / "spacetime_profiles.png")
    assert image.shape[0] > 800 and image.std() > 0.05


def test_fields_figure_draws_h_and_r_over_x_and_t():
    from granflow.continuum.figures import fields_figure

    res = fed_heap(1.0, length=20.0, t_end=50.0, saves=5)
    fig = fields_figure(res, "heap")
    r_map, h_map, h_prof, r_prof = (ax for ax in fig.axes if ax.get_label() != "<colorbar>")
    assert np.array_equal(r_map.collections[0].get_array().reshape(5, -1), res.R)
    assert np.allclose(h_map.collections[0].get_array().reshape(5, -1), res.h - res.h[0])
    last = res.times[-1]
    r_line = next(line for line in r_prof.get_lines() if line.get_label() == f"t = {last:.0f}")
    assert np.array_equal(r_line.get_ydata(), res.R[-1])
    h_line = next(line for line in h_prof.get_lines() if line.get_label() == f"t = {last:.0f}")
    assert np.array_equal(h_line.get_ydata(), res.h[-1])


@pytest.mark.parametrize("method", ["numba", "numpy"])
def test_progress_bar_goes_to_stderr_and_changes_nothing(method, monkeypatch, capsys):
    if method == "numba":
        pytest.importorskip("numba")
    import granflow.continuum.solver as solver

    monkeypatch.setattr(solver, "PROGRESS_WORK", 1)  # the compiled loop reports back every 100 steps
    quiet = released_mass(length=60.0, position=10.0, t_end=200.0, saves=2, method=method)
    assert capsys.readouterr().err == ""
    shown = released_mass(length=60.0, position=10.0, t_end=200.0, saves=2, method=method, progress=True)
    captured = capsys.readouterr()
    assert captured.out == ""
    updates = [part for part in captured.err.split("\r") if part.strip()]
    assert quiet.steps > 300 and len(updates) > 3  # shown between the two saves, not only at them
    assert updates[-1].strip().startswith("[#########################] 100%") and captured.err.endswith("\n")
    assert np.array_equal(quiet.h, shown.h) and np.array_equal(quiet.R, shown.R) and quiet.steps == shown.steps


@pytest.mark.parametrize("argv, match", [
    (["flow", "heap", "--Q", "-1"], "inflow"),
    (["flow", "release", "--angles", "single"], "theta_star"),
    (["flow", "release", "--slope", "95"], "slope"),
    (["flow", "heap", "--Q", "1", "--dx", "0"], "dx"),
    (["flow", "heap", "--Q", "nan"], "NaN"),
    (["continuum", "heap", "--Q", "-1"], "inflow"),
])
def test_cli_bad_input_is_one_line_and_exit_2(argv, match, tmp_path, capsys):
    from granflow.cli import main

    assert main([*argv, "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]


RECORDED_HEAP_TABLE = pathlib.Path(__file__).parent / "data" / "heap_hysteresis.csv"


def test_heap_points_are_read_from_the_usable_rows_of_a_heap_table():
    # tests/data/heap_hysteresis.csv: five runs in the hysteresis campaigns' format, written for this test;
    # Q = 2000/s two usable seeds, Q = 4000/s one usable and one not (interface not parallel), Q = 1000/s unsteady
    from granflow.continuum.dem import flux_per_width, read_heap_points

    points = read_heap_points(RECORDED_HEAP_TABLE)
    assert list(points["rate"]) == [2000.0, 4000.0] and list(points["seeds"]) == [2, 1]
    np.testing.assert_allclose(points["theta"], [25.3, 24.6], atol=1e-12)  # theta_heap, seed mean
    np.testing.assert_allclose(points["R"], [6.0, 8.8], atol=1e-12)  # R_vertical, not the normal R
    # errors: time blocks (mean over seeds) and seeds (sample std) in quadrature
    np.testing.assert_allclose(points["theta_err"], [math.hypot(0.5, math.sqrt(0.08)), 0.5], rtol=1e-12)
    np.testing.assert_allclose(points["R_err"], [math.hypot(0.25, math.sqrt(0.02)), 0.3], rtol=1e-12)
    np.testing.assert_allclose(points["flux"], [flux_per_width(2000.0, 5.0), flux_per_width(4000.0, 5.0)])


def test_hysteresis_points_take_both_campaigns_or_the_opened_box_as_from_above(tmp_path):
    from granflow.continuum.dem import hysteresis_points

    def place(folder, text=None):
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
        (tmp_path / folder / "heap.csv").write_text(text or RECORDED_HEAP_TABLE.read_text())

    place("dem/heap-rates")
    got = hysteresis_points(tmp_path)
    assert got["above_source"] == "dem/heap-rates" and got["below"] is None and got["below_source"] is None
    # a hysteresis campaign with no usable run yet does not hide the stand-in
    header, *rows = RECORDED_HEAP_TABLE.read_text().splitlines()
    place("dem/heap-hysteresis-above", "\n".join([header, rows[2], rows[4]]) + "\n")
    assert hysteresis_points(tmp_path)["above_source"] == "dem/heap-rates"
    # the L = 60 d pilot: the equivalence study's reduced heaps from above, its own runs from below
    place("dem/heap-wedge-equivalence", "\n".join([header, rows[1]]) + "\n")
    place("dem/heap-hysteresis-pilot-below", "\n".join([header, rows[0]]) + "\n")
    got = hysteresis_points(tmp_path)
    assert got["above_source"] == "dem/heap-wedge-equivalence" and got["below_source"] == "dem/heap-hysteresis-pilot-below"
    # the full campaign, where present, before the pilot
    place("dem/heap-hysteresis-above", "\n".join([header, rows[3]]) + "\n")
    place("dem/heap-hysteresis-below")
    got = hysteresis_points(tmp_path)
    assert got["above_source"] == "dem/heap-hysteresis-above" and got["below_source"] == "dem/heap-hysteresis-below"
    assert list(got["above"]["rate"]) == [4000.0] and list(got["below"]["rate"]) == [2000.0, 4000.0]
    # drawn with their sources in the legend, beside the model's curves
    from granflow.continuum.figures import plot_hysteresis

    hyst = {"R": np.array([4.0, 8.0]), "theta_sed": np.array([21.0, 20.8]), "theta_ero": np.array([26.0, 25.0]),
            "two_above": np.array([25.5, 24.8]), "two_below": np.array([21.5, 20.9]), "theta_star": 22.4,
            "single_above": np.array([22.4, 22.4]), "single_below": np.array([22.4, 22.4])}
    ax = plot_hysteresis(hyst, got)
    drawn = {c.get_label(): c for c in ax.containers}
    assert set(drawn) == {"DEM from above (heap-hysteresis-above)", "DEM from below (heap-hysteresis-below)"}
    np.testing.assert_allclose(drawn["DEM from below (heap-hysteresis-below)"].lines[0].get_ydata(), [25.3, 24.6])


def test_a_table_that_is_no_heap_table_is_refused(tmp_path):
    from granflow.continuum.dem import read_heap_points

    bad = tmp_path / "heap.csv"
    bad.write_text("R_nominal,seed,theta_stop\n10,1,25.0\n")
    with pytest.raises(ValueError, match="not a heap table"):
        read_heap_points(bad)


def test_velocity_fit_counts_the_dem_thickness_vertically():
    # synthetic steady heaps: q = u0 R_v^(n+1) with the recorded R normal to a 24 deg surface
    from granflow.continuum.dem import GRAIN_VOLUME, PACKING, fit_velocity, flux_per_width

    u0, n, theta, width = 0.15, 0.8, 24.0, 5.0
    runs = []
    for r_v in (4.0, 6.0, 9.0, 11.0):
        q = u0 * r_v ** (n + 1.0)
        rate = q / flux_per_width(1.0, width)  # grains/s giving q
        runs.append({"steady": True, "length": 45.0, "rate": rate, "width": width, "theta_surface": theta,
                     "R": r_v * math.cos(math.radians(theta))})
    fit = fit_velocity(runs, length=45.0)
    assert fit.u0 == pytest.approx(u0, rel=1e-9) and fit.exponent == pytest.approx(n, abs=1e-9)
    held = fit_velocity(runs, length=45.0, exponent=n)
    assert held.u0 == pytest.approx(u0, rel=1e-9) and held.exponent_err == 0.0
    assert flux_per_width(1.0, width) == pytest.approx(GRAIN_VOLUME / (PACKING * width) * math.sqrt(1e-3 / 9.81))


DATA_DIR = pathlib.Path(__file__).resolve().parents[1] / "data"


@pytest.mark.skipif(not (DATA_DIR / "dem" / "heap-rates" / "results").is_dir(), reason="no DEM heap results")
def test_committed_dem_fit_is_what_the_fit_gives_on_the_committed_runs():
    import json

    from granflow.continuum.dem import fit_erosion_rate, fit_velocity, load_heap_runs

    recorded = json.loads((DATA_DIR / "continuum" / "dem_fit.json").read_text())
    runs = load_heap_runs(DATA_DIR)
    held = fit_velocity(runs, length=45.0, exponent=Closure().exponent)
    assert held.u0 == pytest.approx(recorded["velocity_at_exponent"]["u0"], rel=1e-9)
    assert Closure().velocity == pytest.approx(held.u0, abs=0.005)  # the default is the fit, rounded
    free = fit_velocity(runs, length=45.0)
    assert free.exponent == pytest.approx(recorded["velocity"]["exponent"], rel=1e-9)
    assert abs(free.exponent - Closure().exponent) < free.exponent_err  # the default n within the free fit's error
    run = next(r for r in runs if r["key"] == "L45-Q2000-s1")
    closure = Closure(velocity=held.u0, exponent=held.exponent, erosion_rate=3.0)
    rate = fit_erosion_rate(run, closure)
    want = next(r for r in recorded["runs"] if r["key"] == "L45-Q2000-s1")
    assert rate.erosion_rate == pytest.approx(want["erosion_rate"], rel=1e-6)  # least squares' own tolerance
    assert abs(Closure().erosion_rate - recorded["erosion_rate_weighted_mean"]) < recorded["erosion_rate_scaled_err"]
