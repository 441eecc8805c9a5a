"""The reduced heap (`HeapSetup(geometry="wedge")`) on both engines through the same call.

LIGGGHTS lays the wedge as a triangle mesh; LAMMPS as a granular wall on an infinite inclined plane
beside the infinite floor z = 0 (decks/lammps/heap_bed.in). The two infinite walls make the
wedge-plus-floor only if no grain ever touches the part of one that lies under the other: the plane
beyond the foot (under the floor), or the floor before it (under the wedge). The tiny run checks that
on every frame, besides what the LIGGGHTS test of tests/test_dem_bed.py checks.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import shutil

import numpy as np
import pytest

from granflow.dem import bed
from granflow.dem.engine import ENGINES, EngineProfile
from granflow.dem.errors import ConfigError
from granflow.dem.heap import WEDGE_HEAP, HeapSetup

TINY = HeapSetup(length=24.0, width=4.0, geometry="wedge", bed_depth=8.0, exit_height=3.0, feed_length=6.0,
                 rate=1000.0, settle_time=0.15, relax_time=0.02, flow_time=0.1, dump_interval=0.05)


def test_each_engine_gets_its_pour_and_only_liggghts_a_mesh():
    files = {engine: WEDGE_HEAP.files(TINY, engine=engine) for engine in ("liggghts", "lammps")}
    assert set(files["liggghts"]) == {"base.in", "fill.in", "flow.in", "wedge.in", "wedge.stl"}
    assert set(files["lammps"]) == {"base.in", "fill.in", "flow.in", "wedge.in"}
    assert files["liggghts"]["base.in"] == files["lammps"]["base.in"]  # create_atoms single: same syntax
    blocks = bed.pour_blocks(bed.geometry_of(TINY))
    lammps = files["lammps"]["fill.in"]
    assert "insert/pack" not in lammps and lammps.count("create_atoms 1 random") == len(blocks)
    asked = [int(line.split()[3]) for line in lammps.splitlines() if line.startswith("create_atoms")]
    assert asked == [bed.lammps_pour_grains(n) for *_, n in blocks]
    # LAMMPS places all it is asked: the settled estimate (insert/pack's request over its surplus) + 10 %
    assert sum(asked) == pytest.approx(sum(n for *_, n in blocks) / bed.POUR_SURPLUS * 1.1, abs=len(blocks))
    assert f"< {sum(asked)}\" then" in lammps  # a short pour is a failed run
    for engine in ("liggghts", "lammps"):
        WEDGE_HEAP.check(TINY, EngineProfile(engine=engine))
    with pytest.raises(ConfigError, match="engine = 'gromacs'"):
        bed.pour_commands(blocks, TINY.width, TINY.diameter, [10007] * len(blocks), engine="gromacs")


def test_lammps_pour_keeps_centres_a_radius_inside_each_block():
    g = bed.geometry_of(TINY)
    blocks = bed.pour_blocks(g)
    text = bed.pour_commands(blocks, g.width, 1.0, [10007 + k for k in range(len(blocks))], engine="lammps")
    regions = [[float(v) for v in line.split()[3:9]] for line in text.splitlines() if line.startswith("region")]
    for (x0, x1, _, _, z0, z1), (bx0, bx1, bz0, bz1, _) in zip(regions, blocks):
        assert (x0, x1, z0, z1) == pytest.approx((bx0 + 0.5, bx1 - 0.5, bz0 + 0.5, bz1 - 0.5))


def test_wedge_plane_variables_put_the_plane_through_the_foot_and_the_back_wall_top():
    g = bed.geometry_of(TINY)
    v = bed.bed_variables(TINY, g)
    d = TINY.diameter
    normal = np.array([v["wedge_nx"], v["wedge_nz"]])
    assert np.linalg.norm(normal) == pytest.approx(1.0)
    assert math.degrees(math.atan2(v["wedge_nx"], v["wedge_nz"])) == pytest.approx(TINY.wedge_angle)
    # (0, wedge_top) and (foot, 0) lie on the plane n . (p - (wedge_x0, 0)) = 0
    for x, z in ((0.0, g.wedge_top * d), (g.wedge_foot * d, 0.0)):
        assert normal @ np.array([x - v["wedge_x0"], z]) == pytest.approx(0.0, abs=1e-12)


def _touches_the_hidden_part(x, z, g, radius=0.5):
    """Grains within a radius of the inclined plane's extension beyond the foot, or of the floor before it. [d]"""
    beta = math.radians(g.wedge_angle)
    distance = (x - g.wedge_foot) * math.sin(beta) + z * math.cos(beta)  # signed, to the inclined plane
    foot_of_normal = x - distance * math.sin(beta)  # x of the plane's closest point
    under_floor = (foot_of_normal > g.wedge_foot) & (np.abs(distance) < radius)
    under_wedge = (x < g.wedge_foot) & (z < radius)
    return under_floor | under_wedge


def test_the_hidden_parts_are_where_a_grain_on_the_base_cannot_reach():
    g = bed.geometry_of(TINY)
    # a grain resting on the base (floor or wedge, no glued layer), and one in the corner at the foot
    x = np.linspace(0.0, g.length, 400)
    z = g.base_height(x) + 0.5 / np.where(x < g.wedge_foot, math.cos(math.radians(g.wedge_angle)), 1.0)
    assert not _touches_the_hidden_part(x, z, g).any()
    # and the helper does see a grain that sits in the floor under the wedge or the plane under the floor
    assert _touches_the_hidden_part(np.array([g.wedge_foot - 2.0, g.wedge_foot + 2.0]),
                                    np.array([0.2, -0.5]), g).all()


@pytest.mark.parametrize("base", ["rsa", "sealed"])
@pytest.mark.parametrize("engine", [pytest.param("liggghts", marks=pytest.mark.liggghts),
                                    pytest.param("lammps", marks=pytest.mark.lammps)])
def test_tiny_reduced_heap_on_each_engine_builds_its_bed_and_nothing_falls_through(engine, base, tmp_path):
    """Under an rsa base the wedge's wall holds the bed; under a sealed one (no wall) the glued grains alone,
    though a tiny LIGGGHTS heap lost a grain through the plain saturated layer (bed.SEAL_EXCLUSION)."""
    from granflow.dem import analysis
    from granflow.dem.heap import run_heap
    from granflow.dem.parsers import parse_dump

    if shutil.which(ENGINES[engine].binary) is None:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but {engine} is not installed")
        pytest.skip(f"{engine} is not installed")
    setup = dataclasses.replace(TINY, base=base)
    g = bed.geometry_of(setup)
    run = run_heap(setup, tmp_path, EngineProfile(engine=engine, timeout=120))
    assert len(run.thermo) == 4  # start, settle, relax, flow
    assert (tmp_path / "wedge.stl").exists() == (engine == "liggghts" and base == "rsa")
    frame = parse_dump(tmp_path / "initial.dump")[0]
    c = frame["columns"]
    x, y, z = c["x"] / 1e-3, c["y"] / 1e-3, c["z"] / 1e-3
    # nothing below the glued layer (0.05 d for overlaps), poured above the cut and cut to it
    assert np.all(z - 0.5 > g.base_height(x) - 0.05)
    assert np.all(z + 0.5 <= g.surface_height(x) + 1.0 + 0.05)
    assert 0.75 * g.bed_grains() < len(x) < 1.1 * g.bed_grains()
    angle, _, _ = analysis.surface_line(x, y, z, (2.0, 20.0), TINY.width)
    assert g.initial_angle - 5.0 < angle < g.initial_angle + 1.0
    frames = parse_dump(tmp_path / "frames.dump")
    assert len(frames) >= 2 and len(frames[-1]["columns"]["x"]) > 0
    for f in [frame, *frames]:
        fx, fz = f["columns"]["x"] / 1e-3, f["columns"]["z"] / 1e-3
        assert not _touches_the_hidden_part(fx, fz, g).any()
        assert np.all(fz - 0.5 > g.base_height(fx) - 0.05)
    flow = run.thermo[-1]
    if engine == "lammps":  # fix deposit: one grain every round(1 / (rate dt)) = 100 steps over 10000
        assert int(flow["inserted"][-1]) == round(TINY.rate * TINY.flow_time) == 100


@pytest.mark.parametrize("engine", [pytest.param("liggghts", marks=pytest.mark.liggghts),
                                    pytest.param("lammps", marks=pytest.mark.lammps)])
def test_tiny_reduced_heap_freezes_its_deep_bed_on_each_engine(engine, tmp_path):
    """Freezing (bed.flow_commands): the deep bed at the back is frozen at the flow's start, where its
    bin's surface estimate puts it, and renewed every interval; frozen grains do not move while frozen and
    are dumped with zero velocity; the analysis reads the intervals as one flow."""
    from granflow.dem import analysis
    from granflow.dem.heap import analyse_heap, run_heap
    from granflow.dem.parsers import parse_dump

    if shutil.which(ENGINES[engine].binary) is None:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but {engine} is not installed")
        pytest.skip(f"{engine} is not installed")
    setup = dataclasses.replace(TINY, freeze_depth=8.0, freeze_interval=0.05)
    assert setup.flow_runs == 2
    run = run_heap(setup, tmp_path, EngineProfile(engine=engine, timeout=120))
    assert len(run.thermo) == 3 + 2  # start, settle, relax, flow in two intervals
    frozen = [n for _, n in analysis.frozen_renewals(run.log)]
    assert len(frozen) == 2 and frozen[0] > 0
    joined = analysis.join_thermo(run.thermo[-2:])
    assert len(joined["Step"]) == len(run.thermo[-2]["Step"]) + len(run.thermo[-1]["Step"]) - 1
    assert np.all(np.diff(joined["Step"]) > 0)
    frames = parse_dump(tmp_path / "frames.dump")
    assert len(frames) >= 2
    g = bed.geometry_of(setup)
    for before, after in zip(frames[:-1], frames[1:]):
        c, b = after["columns"], before["columns"]
        still = (c["vx"] == 0.0) & (c["vy"] == 0.0) & (c["vz"] == 0.0)
        assert still.any()
        # Frozen in both frames (one renewal between them): frozen throughout, so not moved at all.
        was = {int(i): (x, z) for i, x, z, vx, vy, vz in zip(b["id"], b["x"], b["z"], b["vx"], b["vy"], b["vz"])
               if vx == vy == vz == 0.0}
        kept = [(int(i), x, z) for i, x, z in zip(c["id"][still], c["x"][still], c["z"][still]) if int(i) in was]
        assert kept
        assert all(was[i] == (x, z) for i, x, z in kept)
    # The first set is frozen on the bed as initial.dump has it: every grain more than freeze_depth below
    # the surface line (each bin's height the base plus its grains at PACKED_FRACTION; the line straight
    # between the bins' centres, the default) and slower than FREEZE_SPEED.
    c = parse_dump(tmp_path / "initial.dump")[0]["columns"]
    d = setup.diameter
    x, z = c["x"] / d, c["z"] / d
    edges = bed.freeze_bins(g)
    k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    base = np.array([np.mean(g.base_height(np.linspace(a, b, 41))) + 1.0 for a, b in zip(edges[:-1], edges[1:])])
    column = np.bincount(k, minlength=len(edges) - 1) * (math.pi / 6.0) / (
        bed.PACKED_FRACTION * setup.width * np.diff(edges))
    slow = c["vx"] ** 2 + c["vy"] ** 2 + c["vz"] ** 2 < bed.FREEZE_SPEED ** 2
    heights = base + column
    assert setup.freeze_line == "linear" and len(heights) >= 2
    centres = 0.5 * (edges[:-1] + edges[1:])
    j = np.clip(np.searchsorted(centres, x) - 1, 0, len(centres) - 2)
    line = heights[j] + (heights[j + 1] - heights[j]) * (x - centres[j]) / (centres[j + 1] - centres[j])
    expected = int(np.sum((z < line - setup.freeze_depth) & slow))
    assert expected > 0 and abs(frozen[0] - expected) <= 2  # dump rounding at the freeze line
    # and the run reads as one flow: the refill of both intervals, the renewals at 0 and 0.05 s
    result = analyse_heap(setup, tmp_path, engine_log=run.log)
    assert result["frozen_grains"] == frozen and result["frozen_times"] == pytest.approx([0.0, 0.05])
    fed = [int(n) for n in re.findall(r"Particle insertion feeder: inserted (\d+) ", run.log)]
    inserted = int(run.thermo[-1]["inserted"][-1]) if engine == "lammps" else sum(fed)
    assert result["inserted"] == inserted > 0
