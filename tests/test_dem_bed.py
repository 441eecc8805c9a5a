"""The reduced heap's geometry (engine-free) and one tiny real run of it."""

import math

import numpy as np
import pytest

from granflow.dem import bed
from granflow.dem.errors import ConfigError
from granflow.dem.heap import HeapSetup, WEDGE_HEAP


def geometry(**kw):
    values = dict(length=120.0, width=5.0, wedge_angle=20.0, initial_angle=28.0, bed_depth=14.0, exit_height=5.0)
    return bed.WedgeGeometry(**(values | kw))


@pytest.mark.parametrize("initial", [28.0, 24.0, 20.0, 18.0])
def test_bed_is_never_thinner_than_asked_and_exactly_that_at_its_thinnest(initial):
    g = geometry(initial_angle=initial)
    x = np.linspace(0.0, g.wedge_foot, 500)
    depth = g.surface_height(x) - g.base_height(x)
    assert depth.min() == pytest.approx(g.bed_depth, abs=1e-9)
    assert g.base_height(g.wedge_foot) == pytest.approx(0.0, abs=1e-9)
    assert g.surface_height(g.length) == pytest.approx(g.exit_height)
    # beyond the foot the base is the floor
    assert np.all(g.base_height(np.linspace(g.wedge_foot, g.length, 50)) == 0.0)


def test_reduced_heap_holds_far_fewer_grains_than_the_filled_box_and_the_gap_grows_with_length():
    ratios = []
    for length in (60.0, 120.0, 240.0):
        g = geometry(length=length)
        ratios.append(bed.full_box_grains(length, 5.0, 0.5 * length + 4.0) / g.bed_grains())
    assert ratios[0] > 1.5 and ratios[0] < ratios[1] < ratios[2]


def test_geometry_refuses_what_cannot_be_built():
    with pytest.raises(ConfigError, match="does not fit"):
        geometry(length=12.0)
    with pytest.raises(ConfigError, match="exit_height"):
        geometry(exit_height=20.0)
    with pytest.raises(ConfigError, match="wedge_angle"):
        geometry(wedge_angle=50.0)
    with pytest.raises(ConfigError, match="geometry"):
        HeapSetup(geometry="cone")
    with pytest.raises(ConfigError, match="does not fit"):
        HeapSetup(geometry="wedge", length=12.0, feed_length=4.0)


def test_glued_grains_sit_on_the_wedge_and_floor_without_overlaps():
    g = geometry(length=60.0)
    centres = bed.glued_base(g, 0.5, seed=3)
    x, y, z = centres.T
    beta = math.radians(g.wedge_angle)
    on_wedge = x < g.wedge_foot
    # centre half a diameter above the surface, along its normal
    height_above = (z - g.base_height(x)) * np.where(on_wedge, math.cos(beta), 1.0)
    assert np.allclose(height_above[on_wedge], 0.5, atol=1e-9)
    assert np.allclose(z[~on_wedge], 0.5)
    delta = centres[:, None, :] - centres[None, :, :]
    delta[..., 1] -= g.width * np.round(delta[..., 1] / g.width)
    dist = np.sqrt(np.einsum("ijk,ijk->ij", delta, delta)) + np.eye(len(centres)) * 9
    assert dist.min() >= 1.0 - 1e-9
    # coverage on the wedge close to the asked 0.5 (RSA, edges cut): area fraction of the discs
    strip_area = g.wedge_foot / math.cos(beta) * g.width
    assert 0.4 < on_wedge.sum() * math.pi / 4 / strip_area <= 0.55


def test_wedge_mesh_covers_the_wedge_exactly():
    g = geometry(length=60.0)
    text = bed.wedge_stl(g, 1e-3)
    vertices = np.array([[float(v) for v in line.split()[1:]] for line in text.splitlines()
                         if line.strip().startswith("vertex")]).reshape(-1, 3, 3) / 1e-3
    a = np.cross(vertices[:, 1] - vertices[:, 0], vertices[:, 2] - vertices[:, 0])
    area = 0.5 * np.linalg.norm(a, axis=1).sum()
    assert area == pytest.approx(g.wedge_foot / math.cos(math.radians(g.wedge_angle)) * g.width, rel=1e-9)
    assert np.all(np.linalg.norm(a, axis=1) > 0)
    # every vertex lies on the wedge plane, triangles no larger than ~1 d
    assert np.allclose(vertices[..., 2], g.base_height(vertices[..., 0]), atol=1e-6)
    assert np.max(np.linalg.norm(vertices[:, 1] - vertices[:, 0], axis=1)) < 1.5


def test_pour_fills_above_the_cut_everywhere():
    g = geometry(length=60.0)
    blocks = bed.pour_blocks(g)
    assert blocks[0][0] == 0.5 and blocks[-1][1] == g.length - 0.5
    for x0, x1, z0, z1, n in blocks:
        assert z0 > float(g.base_height(x0)) + 1.0  # above the glued grains
        settled = n / bed.POUR_SURPLUS * (math.pi / 6) / bed.PACKED_FRACTION / ((x1 - x0) * g.width)
        xx = np.linspace(x0, x1, 20)
        assert settled >= np.mean(g.surface_height(xx) - g.base_height(xx))
    text = bed.pour_commands(blocks, g.width, 1e-3, [10007 + k for k in range(len(blocks))])
    assert text.count("insert/pack") == len(blocks)
    with pytest.raises(ConfigError, match="seeds"):
        bed.pour_commands(blocks, g.width, 1e-3, [10007])


def test_wedge_deck_has_every_variable_it_needs():
    setup = HeapSetup(length=60.0, geometry="wedge")
    WEDGE_HEAP.check(setup)
    files = WEDGE_HEAP.files(setup)
    assert set(files) == {"base.in", "fill.in", "wedge.stl"}


@pytest.mark.liggghts
def test_tiny_reduced_heap_builds_its_bed_and_nothing_falls_through(tmp_path):
    from granflow.dem import analysis
    from granflow.dem.heap import run_heap
    from granflow.dem.parsers import parse_dump

    setup = HeapSetup(length=24.0, width=4.0, geometry="wedge", bed_depth=8.0, exit_height=3.0, feed_length=6.0,
                      rate=1000.0, settle_time=0.15, relax_time=0.02, flow_time=0.1, dump_interval=0.05)
    g = bed.geometry_of(setup)
    run_heap(setup, tmp_path)
    frame = parse_dump(tmp_path / "initial.dump")[0]
    c = frame["columns"]
    x, y, z = c["x"] / 1e-3, c["y"] / 1e-3, c["z"] / 1e-3
    # nothing below the glued layer: the mesh under the wedge's monolayer held (0.05 d for overlaps)
    assert np.all(z - 0.5 > g.base_height(x) - 0.05)
    # the bed was poured above the cut and cut: no grain above the cut plane, most of the planned bed there
    assert np.all(z + 0.5 <= g.surface_height(x) + 1.0 + 0.05)
    assert 0.75 * g.bed_grains() < len(x) < 1.1 * g.bed_grains()
    angle, _, _ = analysis.surface_line(x, y, z, (2.0, 20.0), setup.width)
    assert g.initial_angle - 5.0 < angle < g.initial_angle + 1.0
    frames = parse_dump(tmp_path / "frames.dump")
    assert len(frames) >= 2 and len(frames[-1]["columns"]["x"]) > 0
