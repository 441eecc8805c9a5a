"""Interface angle and guard of the heap analysis on a synthetic heap whose answers are known.

A bed of grains on a fine lattice fills a reduced heap (geometry "wedge") from its glued base up to a
straight surface at theta_s. Grains shallower than R(x) below the surface move down the slope with the
linear profile v = s (R(x) - depth), the rest are still. The tangent rule then gives the crossover at
depth R(x) in every window, so the fitted interface (surface minus R along x) has
tan(theta_i) = tan(theta_s) + k / cos(theta_s) for R(x) = R0 + k (x - x0), and the guard is the base's
depth below the surface minus the deepest moving depth. Tolerances follow from the 0.5 d depth bins.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granflow.dem import analysis, bed
from granflow.dem.heap import HeapSetup

THETA_S = 24.0  # [deg]
SHEAR = 0.05  # velocity gradient [m/s per d]


def synthetic_frames(setup, thickness, *, theta_s=THETA_S, top=None, n_frames=3, spacing=0.5):
    """Frames of a bed from the glued base to a surface line at theta_s with a flowing layer of
    thickness(x) (normal to the surface, d). Positions in m, velocities in m/s."""
    d = setup.diameter
    t = math.tan(math.radians(theta_s))
    if top is None:  # the reduced heap's own initial surface at x = 0 (its exit 5 d above the floor) [d]
        top = float(bed.geometry_of(setup).surface_height(0.0))
    xs = np.arange(0.25, setup.length, spacing)
    ys = np.arange(0.5, setup.width, 1.0)
    cols = {k: [] for k in ("x", "y", "z", "vx", "vz")}
    for x in xs:
        base = float(setup.base_height(x))
        surface = top - t * x
        zs = np.arange(base + 0.5, surface, spacing)
        depth = (surface - zs) * math.cos(math.radians(theta_s))
        v = np.where(depth < thickness(x), SHEAR * (thickness(x) - depth), 0.0)
        for y in ys:
            cols["x"].append(np.full(len(zs), x))
            cols["y"].append(np.full(len(zs), y))
            cols["z"].append(zs)
            cols["vx"].append(v * math.cos(math.radians(theta_s)))
            cols["vz"].append(-v * math.sin(math.radians(theta_s)))
    columns = {k: np.concatenate(v) for k, v in cols.items()}
    columns = {k: v * d if k in ("x", "y", "z") else v for k, v in columns.items()}
    frames = [{"step": 1000 * i, "columns": columns} for i in range(n_frames)]
    return frames, (theta_s, top)


@pytest.fixture
def setup():
    return HeapSetup(length=120.0, geometry="wedge", bed_depth=18.0, wedge_angle=20.0, initial_angle=24.0)


@pytest.mark.parametrize("k", [0.0, 0.03])
def test_interface_angle_and_guard_of_a_known_layer(setup, k):
    x0 = 60.0
    thickness = lambda x: 5.0 + k * (x - x0)  # noqa: E731
    frames, line = synthetic_frames(setup, thickness)
    x_range = (setup.feed_length + 0.15 * setup.length, 0.85 * setup.length)
    block = analysis.profile_block(frames, range(len(frames)), [line] * len(frames), setup, x_range)
    cos_s = math.cos(math.radians(THETA_S))
    expected = math.degrees(math.atan(math.tan(math.radians(THETA_S)) + k / cos_s))
    assert block["theta_surface"] == pytest.approx(THETA_S)
    # Crossover depths within a bin and a little (0.6 d) of R(x) at each window's centre: the deepest
    # flowing bin mixes moving and still grains, which pulls the tangent's crossover up by up to a bin ...
    points = block["interface_points"]
    assert len(points["x"]) >= 10
    assert np.allclose(points["R"], [thickness(x) for x in points["x"]], atol=0.6)
    # ... so the interface angle within 0.3 deg of its construction (scatter ~0.3 d over the ~70 d fitted:
    # d theta = d tan(theta) cos^2(theta), about 0.3 deg), and its standard error covers that scatter.
    assert block["theta_interface"] == pytest.approx(expected, abs=0.3)
    assert abs(block["theta_interface"] - expected) <= 3.0 * block["theta_interface_err"] + 0.05
    if k:
        assert block["theta_interface"] - THETA_S > 1.0  # a layer thickening downhill: not parallel,
        # and the analysis's flag says so (a run flagged so is not usable: heap_analysis)
        assert not analysis.is_parallel(block["theta_interface"], block["theta_interface_err"], block["theta_surface"])
    # Guard: base depth below the surface minus the deepest moving depth, per window. The deepest bin
    # centre moving faster than GUARD_SPEED lies up to GUARD_SPEED / SHEAR d (0.2 d) plus a bin (0.5 d)
    # above R, hence 0.8 d.
    windows = block["guard_windows"]
    t = math.tan(math.radians(THETA_S))
    for x, distance in zip(windows["x"], windows["distance"]):
        base_depth = (line[1] - t * x - float(setup.base_height(x))) * cos_s
        assert distance == pytest.approx(base_depth - thickness(x), abs=0.8)
    assert block["guard_distance"] == pytest.approx(min(windows["distance"]))


def test_guard_falls_below_its_minimum_when_the_flow_reaches_the_base(setup):
    # A layer as deep as the bed: the moving grains reach the glued base in the windows downhill.
    t = math.tan(math.radians(THETA_S))
    top = float(bed.geometry_of(setup).surface_height(0.0))
    cos_s = math.cos(math.radians(THETA_S))
    depth_to_base = lambda x: (top - t * x - float(setup.base_height(x))) * cos_s  # noqa: E731
    frames, line = synthetic_frames(setup, lambda x: depth_to_base(x) + 1.0)
    x_range = (setup.feed_length + 0.15 * setup.length, 0.85 * setup.length)
    block = analysis.profile_block(frames, range(len(frames)), [line] * len(frames), setup, x_range)
    assert block["guard_distance"] < analysis.GUARD_MIN


def test_parallel_means_within_two_combined_standard_errors():
    # 0.5 deg apart against errors 0.3 and 0.1 (2 sigma = 0.63): parallel; 1.0 deg against 0.3 and 0.2
    # (2 sigma = 0.72): not; an unknown surface error counts as none, an unknown angle or interface
    # error is never parallel
    assert analysis.is_parallel(22.0, 0.3, 21.5, 0.1)
    assert not analysis.is_parallel(22.5, 0.3, 21.5, 0.2)
    assert analysis.is_parallel(22.0, 0.3, 21.5) and not analysis.is_parallel(22.0, 0.2, 21.5)
    assert not analysis.is_parallel(math.nan, 0.3, 21.5, 0.1)
    assert not analysis.is_parallel(22.0, math.nan, 22.0, 0.1)
