"""Heap analysis on synthetic data with known answers, and on recorded output."""

import json
import math
import pathlib

import numpy as np
import pytest

from granflow.dem import analysis


def logistic_profile(depth, thickness, width=0.8, v0=0.3, creep=0.002):
    """Flowing layer over a creeping bed; inflection exactly at depth = thickness."""
    return v0 / (1.0 + np.exp((depth - thickness) / width)) + creep


@pytest.mark.parametrize("thickness", [3.0, 5.5, 9.0])
def test_inflection_point_of_a_known_profile(thickness):
    rng = np.random.default_rng(7)
    depth = np.arange(0.25, 18.0, 0.5)
    v = logistic_profile(depth, thickness) + rng.normal(0.0, 0.003, depth.size)  # 1 % noise
    # tolerance: a quarter of a grain, half the bin spacing
    assert analysis.inflection_depth(depth, v) == pytest.approx(thickness, abs=0.25)


def test_crossover_of_a_logistic_profile_from_the_tangent_at_its_inflection():
    # v = v0 / (1 + exp((depth - R) / w)) + c: steepest at R, where v = v0/2 + c and v' = -v0 / (4 w)
    depth = np.arange(0.25, 18.0, 0.25)
    v0, w, c = 0.3, 0.8, 0.002
    result = analysis.flowing_thickness(depth, logistic_profile(depth, 5.0, width=w, v0=v0, creep=c))
    assert result["inflection"] == pytest.approx(5.0, abs=0.1)
    # within 0.15 d (0.6 of a bin): the spline smooths even a noiseless profile a little
    assert result["thickness"] == pytest.approx(5.0 + 2 * w * (1 + 2 * c / v0), abs=0.15)


def test_crossover_of_a_linear_layer_over_an_exponential_tail():
    # flowing layer linear down to depth R, then a C1-continuous exponential creep tail of length lam:
    # the tangent of the linear part reaches zero at R + lam
    thickness, lam, s = 6.0, 0.6, 0.03
    depth = np.arange(0.25, 15.0, 0.5)
    v = np.where(depth < thickness, s * (thickness - depth + lam), s * lam * np.exp(-(depth - thickness) / lam))
    noisy = v + np.random.default_rng(5).normal(0, 2e-4, depth.size)
    result = analysis.flowing_thickness(depth, noisy, np.full(depth.size, 100))
    assert result["thickness"] == pytest.approx(thickness + lam, abs=0.3)
    assert math.isnan(result["inflection"])  # convex all along: no true inflection point


def test_crossover_of_an_exponential_profile_is_its_decay_length():
    depth = np.arange(0.25, 12.0, 0.5)
    result = analysis.flowing_thickness(depth, 0.1 * np.exp(-depth / 2.5))
    assert result["steepest"] == pytest.approx(0.25, abs=0.05)
    assert result["thickness"] == pytest.approx(0.25 + 2.5, abs=0.15)


def test_inflection_needs_enough_points_and_an_interior_point():
    assert math.isnan(analysis.inflection_depth([0, 1, 2], [3, 2, 1]))
    depth = np.linspace(0, 10, 40)
    assert math.isnan(analysis.inflection_depth(depth, 1.0 - 0.1 * depth**2 / 10))  # concave all along


def test_surface_angle_of_a_synthetic_slope():
    rng = np.random.default_rng(3)
    angle = 24.0
    x = rng.uniform(0, 60, 40000)
    y = rng.uniform(0, 5, x.size)
    surface = 40.0 - math.tan(math.radians(angle)) * x
    z = surface - 0.5 - rng.uniform(0, 12, x.size) ** 2 / 12  # grains denser towards the surface
    fitted, err, intercept = analysis.surface_line(x, y, z, (10, 50), 5.0)
    assert fitted == pytest.approx(angle, abs=0.3) and err < 0.3
    assert intercept == pytest.approx(40.0, abs=0.5)


def test_depth_and_downslope_velocity_are_normal_and_along_the_surface():
    angle = 30.0
    t = math.radians(angle)
    x = np.array([0.0, 10.0])
    z = 20.0 - math.tan(t) * x - 2.0 / math.cos(t)  # 2 d below the surface, normal to it
    np.testing.assert_allclose(analysis.depth_below_surface(x, z, angle, 20.0), [2.0, 2.0])
    assert analysis.downslope_velocity(math.cos(t), -math.sin(t), angle) == pytest.approx(1.0)


def test_intermittent_series_is_flagged_and_steady_is_not():
    rng = np.random.default_rng(11)
    steady = 0.2 + rng.normal(0, 0.01, 80)
    bursts = np.where(rng.uniform(size=80) < 0.4, 0.3, 0.001)
    assert analysis.is_intermittent(steady)[0] is False
    flagged, stats = analysis.is_intermittent(bursts)
    assert flagged and stats["stalled_fraction"] > 0.2
    with pytest.raises(ValueError, match="at least 4"):
        analysis.is_intermittent([1.0, 2.0])


def test_steady_start_found_after_a_transient():
    t = np.arange(0, 4, 0.05)
    grains = np.where(t < 1.5, 5000 - 800 * t, 5000 - 1200) + np.random.default_rng(2).normal(0, 5, t.size)
    angles = np.where(t < 1.5, 35 - 6 * t, 26.0)
    start = analysis.steady_start(t, grains, angles, 2000.0, window=0.5)
    assert 1.0 <= start <= 1.6
    assert math.isnan(analysis.steady_start(t, 5000 - 800 * t, angles, 2000.0, window=0.5))


def test_column_tops():
    tops = analysis.column_tops([0.5, 0.5, 1.5], [0.5, 0.5, 0.5], [1.0, 3.0, 2.0], [0, 1, 2, 3], width=1.0)
    np.testing.assert_array_equal(tops[:2], [3.5, 2.5])
    assert math.isnan(tops[2])


# --- recorded output: the shipped heap run L = 45 d, Q = 2000 grains/s -------------------------------
HEAP = pathlib.Path(__file__).parents[1] / "data" / "dem" / "heap-rates"


def test_recorded_heap_profile_gives_its_recorded_thickness():
    result = json.loads((HEAP / "results" / "L45-Q2000-s1.json").read_text())
    profile = result["profile"]
    layer = analysis.flowing_thickness(profile["depth"], profile["velocity"], profile["counts"])
    assert layer["thickness"] == pytest.approx(result["R"], abs=1e-9)
    assert 3.0 < layer["thickness"] < 8.0  # a few grains: the refill is 400 grains/(s d)
    assert math.isnan(layer["inflection"])  # this profile is convex from the surface down


def test_recorded_heap_frame_surface_angle():
    from granflow.dem.heap import HeapSetup
    from granflow.dem.parsers import parse_dump

    result = json.loads((HEAP / "results" / "L45-Q2000-s1.json").read_text())
    setup = HeapSetup(**result["setup"])
    columns = parse_dump(HEAP / "snapshot_L45-Q2000.dump.gz")[-1]["columns"]
    x, y, z = (columns[k] / setup.diameter for k in ("x", "y", "z"))
    angle, err, _ = analysis.surface_line(x, y, z, result["x_fit_range"], setup.width)
    # the snapshot is the run's last frame: same angle as its recorded series, and a heap-like slope
    assert angle == pytest.approx(result["surface_angles"][-1], abs=0.05)
    assert 18.0 < angle < 30.0 and err < 1.5


def test_the_block_spread_is_nan_without_a_warning_where_fewer_than_two_blocks_have_a_value():
    # The L = 120 d heaps (2026-12-22) had no inflection in any block: np.nanstd printed numpy's
    # "Degrees of freedom <= 0" warning into the campaign's output, for a NaN it was right to give.
    import warnings

    from granflow.dem.analysis import block_spread

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isnan(block_spread([math.nan, math.nan, math.nan]))
        assert math.isnan(block_spread([2.0, math.nan]))
        assert block_spread([1.0, math.nan, 3.0]) == pytest.approx(math.sqrt(2.0))
        assert block_spread([1.0, 2.0, 3.0]) == pytest.approx(float(np.std([1.0, 2.0, 3.0], ddof=1)))
