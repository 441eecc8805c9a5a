"""The reduced heap's geometry (engine-free) and one tiny real run of it."""

import math
import pathlib
import re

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
    assert set(files) == {"base.in", "fill.in", "flow.in", "wedge.in", "wedge.stl"}
    assert files["flow.in"] == f"run {setup.steps(setup.flow_time)}\n"  # no freezing by default
    assert "mesh/surface file wedge.stl" in files["wedge.in"]
    # a sealed base has no wall under the wedge, on either engine
    sealed = HeapSetup(length=60.0, geometry="wedge", base="sealed")
    WEDGE_HEAP.check(sealed)
    assert set(WEDGE_HEAP.files(sealed)) == {"base.in", "fill.in", "flow.in", "wedge.in"}
    for engine in ("liggghts", "lammps"):
        text = WEDGE_HEAP.files(sealed, engine=engine)["wedge.in"]
        assert "fix" not in text and "region" not in text
    assert "wall/gran/region" in WEDGE_HEAP.files(setup, engine="lammps")["wedge.in"]
    # wedge.in is written by the set-up, so the deck check does not see its variables: every one has a
    # value, from the set-up or (LAMMPS's contact string) defined by the shared material.in
    from granflow.dem.deck import template_text

    for engine in ("liggghts", "lammps"):
        used = set(re.findall(r"\$\{(\w+)\}", bed.wedge_wall_commands("rsa", engine)))
        defined = set(re.findall(r"^variable\s+(\w+)", template_text("material.in", engine), re.M))
        assert used and used <= set(WEDGE_HEAP.variables(setup, engine=engine)) | defined


def _largest_gap(centres, points, width):
    """Per point (in a plane's coordinates, y periodic over `width`): the distance to the nearest centre."""
    nearest = []
    for chunk in np.array_split(points, max(1, len(points) // 4000)):
        delta = chunk[:, None, :] - centres[None, :, :]
        delta[..., 1] -= width * np.round(delta[..., 1] / width)
        nearest.append(np.sqrt((delta ** 2).sum(-1)).min(axis=1))
    return np.concatenate(nearest)


@pytest.mark.parametrize("length, seed, exclusion", [(12.0, 1, 1.0), (30.0, 2, 1.0), (12.0, 3, 0.8)])
def test_a_closed_saturated_strip_is_jammed_up_to_both_ends(length, seed, exclusion):
    """Closed along its length, the saturated monolayer keeps its centres in [0, length] and leaves no
    room for one more disc there, ends included: every point of the closed strip lies within
    `exclusion` of a centre, up to the candidate grid's half-diagonal (as the periodic one,
    test_dem_plane_protocols). Periodic across; no two centres closer than `exclusion`."""
    from granflow.dem.deck import SATURATION_SPACING, saturated_monolayer

    width = 5.0
    centres = saturated_monolayer(length, width, seed, periodic_length=False, exclusion=exclusion)
    assert centres[:, 0].min() >= 0.0 and centres[:, 0].max() <= length + 1e-9
    delta = centres[:, None, :] - centres[None, :, :]
    delta[..., 1] -= width * np.round(delta[..., 1] / width)
    pairs = np.sqrt((delta ** 2).sum(-1))[np.triu_indices(len(centres), 1)]
    assert exclusion - 1e-12 <= pairs.min() < exclusion + 0.05
    rng = np.random.default_rng(0)
    points = rng.uniform((0.0, 0.0), (length, width), size=(4000, 2))
    ends = np.column_stack([np.repeat([0.0, length], 200), rng.uniform(0.0, width, 400)])
    gap = _largest_gap(centres, np.vstack([points, ends]), width)
    assert gap.max() < exclusion + SATURATION_SPACING * math.sqrt(0.5)


def test_a_sealed_wedge_base_leaves_no_gap_a_grain_passes_and_an_rsa_one_does():
    """Along the wedge (from the back wall to the foot, both included), every point of the glued layer's plane lies
    within bed.SEAL_EXCLUSION (0.8 d) of a glued centre under a sealed base (up to the candidate grid's
    half-diagonal): a free grain would have to overlap the rim of any gap by 0.2 d to pass, where an
    impact from the pour overlaps by about 0.075 d. Under an rsa base at 0.5 there are gaps a grain's
    centre passes without any overlap (hence its mesh). The floor's layer is the rsa one under both."""
    from granflow.dem.deck import SATURATION_SPACING

    g = geometry(length=60.0)
    beta = math.radians(g.wedge_angle)
    # points of the plane of the wedge's glued centres, in the strip's coordinates (s along it, y across)
    s0, s1 = 0.5 * (1 - math.sin(beta)) / math.cos(beta), (g.wedge_foot - 0.5 * math.sin(beta)) / math.cos(beta)
    # a 0.05 d grid over the strip, from the back wall to the foot, both ends included
    ss, yy = np.meshgrid(np.append(np.arange(s0, s1, 0.05), s1), np.arange(0.0, g.width, 0.05))
    points = np.column_stack([ss.ravel(), yy.ravel()])
    gaps, floors = {}, {}
    for base in ("sealed", "rsa"):
        centres = bed.glued_base(g, 0.5, seed=3, base=base)
        x, z = centres[:, 0], centres[:, 2]
        on_wedge = x < g.wedge_foot + 1e-9  # the sealed strip's last column lies on the foot's line
        wedge = centres[on_wedge]
        s = (wedge[:, 0] - 0.5 * math.sin(beta)) / math.cos(beta)
        gaps[base] = _largest_gap(np.column_stack([s, wedge[:, 1]]), points, g.width).max()
        floors[base] = centres[~on_wedge]
        # the glued grains sit on the wedge and floor, half a diameter above them along the normal
        assert np.allclose((z[on_wedge] - g.base_height(x[on_wedge])) * math.cos(beta), 0.5, atol=1e-9)
        assert np.allclose(z[~on_wedge], 0.5) and x.min() >= 0.5 - 1e-9 and x.max() < g.length - 0.5
        delta = wedge[:, None, :] - wedge[None, :, :]
        delta[..., 1] -= g.width * np.round(delta[..., 1] / g.width)
        closest = (np.sqrt(np.einsum("ijk,ijk->ij", delta, delta)) + np.eye(len(wedge)) * 9).min()
        assert closest >= (bed.SEAL_EXCLUSION if base == "sealed" else 1.0) - 1e-9
    assert gaps["sealed"] < bed.SEAL_EXCLUSION + SATURATION_SPACING * math.sqrt(0.5)
    assert gaps["rsa"] > 1.1  # 1.21 at this seed: a gap a grain's centre passes, down to the mesh
    # the floor under the toe is the same rsa layer (less the grains by the sealed wedge's foot)
    far = lambda f: f[f[:, 0] > g.wedge_foot + 2.0]
    assert np.array_equal(far(floors["sealed"]), far(floors["rsa"]))


def test_the_rsa_base_lays_the_grains_the_shipped_campaigns_ran_on():
    # Sums of the centres of glued_base as it was before the sealed base (commit 6661ad9), at two
    # lengths: a shipped rsa folder resumes on the same glued grains.
    for length, n, total, squares in ((60.0, 196, 7557.991791329356, 244818.93980112538),
                                      (240.0, 805, 129106.39048013175, 16975556.72108948)):
        centres = bed.glued_base(geometry(length=length), 0.5, seed=3)
        assert centres.shape == (n, 3)
        assert centres.sum() == pytest.approx(total, rel=1e-13) and (centres ** 2).sum() == pytest.approx(squares, rel=1e-13)


@pytest.mark.parametrize("kw, message", [
    (dict(base="mesh"), "base = 'mesh' must be one of ('rsa', 'sealed')"),
    (dict(base="sealed", length=16.0, feed_length=4.0, bed_depth=10.0, exit_height=3.0, initial_angle=24.0),
     "too short for a sealed base"),
    (dict(base="sealed", geometry="box"), "base = 'sealed' applies to the reduced heap only"),
])
def test_heap_base_refuses_what_it_cannot_build(kw, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        HeapSetup(**({"geometry": "wedge", "length": 60.0} | kw))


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


@pytest.mark.parametrize("kw, message", [
    (dict(freeze_depth=-1.0), "freeze_depth = -1 d must be 0 (no freezing) or positive"),
    (dict(freeze_depth=18.0, geometry="box"), "freeze_depth applies to the reduced heap only"),
    (dict(freeze_depth=4.0), "freeze_depth = 4 d would freeze the flowing layer"),
    (dict(freeze_depth=18.0, freeze_interval=0.0), "freeze_interval = 0 s must be positive"),
    (dict(freeze_depth=18.0, freeze_interval=5.0, flow_time=4.0), "freeze_interval = 5 s is longer than flow_time"),
    (dict(freeze_depth=18.0, freeze_interval=0.001), "freeze_interval = 0.001 s is shorter than thermo_interval"),
    (dict(freeze_interval=0.5), "freeze_interval = 0.5 s applies only with freeze_depth > 0"),
    (dict(freeze_line="bins"), "freeze_line = 'bins' applies only with freeze_depth > 0"),
    (dict(freeze_depth=18.0, freeze_line="smooth"), "freeze_line = 'smooth' must be one of ('linear', 'bins')"),
])
def test_freezing_refuses_what_it_cannot_do(kw, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        HeapSetup(**({"geometry": "wedge", "length": 60.0} | kw))


def test_freezing_runs_the_flow_in_intervals_over_a_per_bin_surface():
    setup = HeapSetup(geometry="wedge", length=240.0, flow_time=1.1, freeze_depth=18.0, freeze_interval=0.25)
    g = bed.geometry_of(setup)
    text = bed.flow_commands(setup, g)
    runs = [int(line.split()[1]) for line in text.splitlines() if line.startswith("run ")]
    # the whole flow time, in intervals of 0.25 s and a last one of 0.1 s; the set renewed before each
    assert sum(runs) == setup.steps(setup.flow_time) and runs == [25000] * 4 + [10000]
    assert setup.flow_runs == len(runs) == 5
    assert text.count("group frozen variable fz") == 5 and text.count("group frozen delete") == 4
    assert text.count("GRANFLOW_FROZEN") == 5
    # 240 d in at most 40 bins, each with its own surface height; the freeze line 18 d below it
    edges = bed.freeze_bins(g)
    assert len(edges) - 1 == bed.FREEZE_MAX_BINS and edges[0] == 0.0 and edges[-1] == 240.0
    assert text.count("count(flow,fzb") == bed.FREEZE_MAX_BINS
    assert f"z<v_fzline-{18.0 * setup.diameter:.9e}" in text
    # a bin holding a full column up to height h gives h back (the base and PACKED_FRACTION)
    k = 5
    x0, x1 = edges[k], edges[k + 1]
    line = next(s for s in text.splitlines() if s.startswith(f"variable fzh{k} equal"))
    base, per_grain = (float(v) for v in line.split("equal ")[1].split("*count")[0].split("+"))
    h = 30.0  # [d]
    column = (h - (base / setup.diameter)) * (x1 - x0) * setup.width * bed.PACKED_FRACTION / (math.pi / 6.0)
    assert (base + per_grain * column) / setup.diameter == pytest.approx(h)
    # LAMMPS spells the spin its own way; without freezing the flow is one run
    assert "set group frozen omega 0.0 0.0 0.0" in bed.flow_commands(setup, g, engine="lammps")
    plain = HeapSetup(geometry="wedge", length=240.0, flow_time=1.1)
    assert bed.flow_commands(plain, g) == "run 110000\n" and plain.flow_runs == 1


def _freeze_line(terms, heights, x):
    """The deck's freeze line at x [m], evaluated as the engines would: the bins' heights v_fzh<k> [m]."""
    text = "+".join(terms).replace("&&", " and ")
    text = re.sub(r"v_fzh(\d+)", lambda m: repr(float(heights[int(m.group(1))])), text)
    return eval(text, {"x": x})  # noqa: S307 - the deck's own arithmetic, built here


@pytest.mark.parametrize("length", [60.0, 240.0, 360.0])
def test_the_linear_freeze_line_follows_a_sloping_surface_and_the_bins_do_not(length):
    # A planar surface z = 200 d - x tan(21.8 deg): each bin's mean height is the surface's at the bin's
    # centre. The linear line gives the surface back everywhere (one term active at each x, none
    # overlapping); the flat bins lie too high by half a bin's drop at its downhill end (1.8 d at 9 d bins).
    d, tan = 1e-3, math.tan(math.radians(21.8))
    setup = HeapSetup(geometry="wedge", length=length, freeze_depth=18.0)
    edges = bed.freeze_bins(bed.geometry_of(setup))
    centres = 0.5 * (edges[:-1] + edges[1:])
    heights = [(200.0 - c * tan) * d for c in centres]
    linear = bed.freeze_line_terms(edges, d, "linear")
    bins = bed.freeze_line_terms(edges, d, "bins")
    assert len(linear) == len(edges) - 2 and len(bins) == len(edges) - 1
    for x in np.linspace(0.0, length - 1e-6, 997):
        surface = (200.0 - x * tan) * d
        assert _freeze_line(linear, heights, x * d) == pytest.approx(surface, abs=1e-12)
    width = edges[1] - edges[0]
    just_before_edge = edges[1] - 1e-6
    assert (_freeze_line(bins, heights, just_before_edge * d) - (200.0 - just_before_edge * tan) * d) / d == \
        pytest.approx(0.5 * width * tan, rel=1e-4)
    # the deck uses the setup's line; one bin is flat whatever the shape
    text = bed.flow_commands(setup, bed.geometry_of(setup))
    assert "variable fzline atom " + "+".join(linear) + "\n" in text
    assert bed.freeze_line_terms(np.array([0.0, 4.0]), d, "linear") == bed.freeze_line_terms(np.array([0.0, 4.0]), d, "bins")


def test_thermo_of_the_intervals_is_joined_without_repeated_steps():
    from granflow.dem.analysis import join_thermo

    a = {"Step": np.array([10.0, 20.0, 30.0]), "nflow": np.array([5.0, 6.0, 7.0])}
    b = {"Step": np.array([30.0, 40.0]), "nflow": np.array([7.0, 8.0])}
    c = {"Step": np.array([50.0]), "nflow": np.array([9.0])}  # no repeated first row
    joined = join_thermo([a, b, c])
    assert joined["Step"].tolist() == [10.0, 20.0, 30.0, 40.0, 50.0]
    assert joined["nflow"].tolist() == [5.0, 6.0, 7.0, 8.0, 9.0]
    assert join_thermo([a]) is a


def test_heap_tables_from_before_freezing_read_as_unfrozen(tmp_path):
    import csv

    from granflow.dem.campaign import HEAP_COLUMNS, HEAP_FREEZE_DEFAULTS, read_table

    # A table as shipped before freezing: every column but the two freezing ones.
    old = [c for c in HEAP_COLUMNS if c not in HEAP_FREEZE_DEFAULTS]
    row = {c: "" for c in old} | {"length": "60.0", "width": "5.0", "rate": "2000.0", "seed": "1", "steady": "True",
                                  "theta_heap": "23.0", "geometry": "wedge"}
    with open(tmp_path / "heap.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=old)
        writer.writeheader()
        writer.writerow(row)
    (got,) = read_table(tmp_path / "heap.csv")
    assert {k: got[k] for k in HEAP_FREEZE_DEFAULTS} == HEAP_FREEZE_DEFAULTS == {"freeze_depth": 0.0, "freeze_interval": 0.25}
    assert got["freeze_line"] is None
    assert all(HeapSetup.__dataclass_fields__[k].default == v for k, v in HEAP_FREEZE_DEFAULTS.items())


def test_heap_tables_from_before_the_freeze_line_read_as_flat_bins_where_frozen(tmp_path):
    import csv

    from granflow.dem.campaign import HEAP_COLUMNS, read_table

    old = [c for c in HEAP_COLUMNS if c != "freeze_line"]
    rows = [{c: "" for c in old} | {"length": "240.0", "width": "5.0", "rate": "2000.0", "seed": str(seed),
                                    "steady": "True", "theta_heap": "21.8", "geometry": "wedge",
                                    "freeze_depth": depth, "freeze_interval": "0.25"}
            for seed, depth in ((1, "18.0"), (2, "0.0"))]
    with open(tmp_path / "heap.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=old)
        writer.writeheader()
        writer.writerows(rows)
    frozen, free = read_table(tmp_path / "heap.csv")
    assert frozen["freeze_line"] == "bins" and free["freeze_line"] is None
    # the shipped tables are read the same way: the L = 240 and 360 d heaps ran flat bins
    shipped = read_table(pathlib.Path(__file__).parents[1] / "data" / "dem" / "heap-wedge-lengths" / "heap.csv")
    assert shipped and all(r["freeze_line"] == "bins" for r in shipped)


def test_heap_tables_from_before_the_base_option_read_as_rsa(tmp_path):
    import csv

    from granflow.dem.campaign import HEAP_COLUMNS, read_table

    old = [c for c in HEAP_COLUMNS if c != "base"]
    row = {c: "" for c in old} | {"length": "60.0", "width": "5.0", "rate": "2000.0", "seed": "1", "steady": "True",
                                  "theta_heap": "23.0", "geometry": "wedge", "freeze_depth": "0.0",
                                  "freeze_interval": "0.25"}
    with open(tmp_path / "heap.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=old)
        writer.writeheader()
        writer.writerow(row)
    (got,) = read_table(tmp_path / "heap.csv")
    assert got["base"] == "rsa" == HeapSetup.base
    shipped = read_table(pathlib.Path(__file__).parents[1] / "data" / "dem" / "heap-wedge-lengths" / "heap.csv")
    assert shipped and all(r["base"] == "rsa" for r in shipped)
