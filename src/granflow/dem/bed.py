"""Geometry of the reduced heap: an erodible bed of finite depth over a glued rough wedge and floor.

A filled box of length L holds about L^2/2 x W grains, nearly all of them static: its cost grows as
L^2. Only the flowing layer and the bed just below it (the creep tail) take part in the heap's
steady state, so the reduced heap keeps a bed of finite depth and replaces everything below it by a
glued rough base: a wedge inclined at `wedge_angle` from the back wall down to the floor, then the
flat floor under the toe to the exit. Both are covered by a glued random monolayer, as the inclined
plane's base (a triangle mesh under the wedge's grains, the flat wall under the floor's), so free
grains meet the same roughness everywhere. With the base "sealed" the wedge's glued grains are laid
so densely (overlapping one another, which glued grains may) that no free grain can pass between them
even with the overlaps of an impact, so the wedge needs no wall of its own (the mesh is the part of
the fixes' cost that grows fastest with L; benchmarks/bench_heap.py); the floor keeps its rsa layer
over its wall.

All lengths here are in grain diameters, with x along the box (0 at the back wall, L at the exit)
and z vertical (0 on the floor). The wedge angle must stay below the stop angle of thick layers
(about 20.9 deg for these grains, data/dem/plane-20x10) so that the bed itself cannot slide: the
default 20 deg does. The bed's depth is counted vertically, as the model's R.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from granflow.dem.deck import random_monolayer, saturated_monolayer
from granflow.dem.errors import ConfigError

#: Volume fraction assumed for a settled bed, and the one the pour blocks are filled at. [-]
PACKED_FRACTION = 0.6
POUR_FRACTION = 0.30
#: insert/pack places only 80-96 % of what is asked in a tall block: ask this much more.
POUR_SURPLUS = 1.3
#: Length of one pour block along x. [d]
POUR_BLOCK = 8.0
#: Extra height poured above the initial surface before the cut. [d]
CUT_MARGIN = 2.5


@dataclasses.dataclass(frozen=True)
class WedgeGeometry:
    """The reduced heap's base and initial surface, all in grain diameters.

    Attributes
    ----------
    length, width : float
        Box length (the exit at x = length) and periodic span. [d]
    wedge_angle : float
        Inclination of the glued wedge. [deg]
    initial_angle : float
        Inclination of the initial (cut) surface. [deg]
    bed_depth : float
        Smallest vertical depth of the bed above the wedge. [d]
    exit_height : float
        Height of the initial surface above the floor at the exit. [d]
    """

    length: float
    width: float
    wedge_angle: float
    initial_angle: float
    bed_depth: float
    exit_height: float

    def __post_init__(self):
        if not 0.0 < self.wedge_angle < 45.0:
            raise ConfigError(f"wedge_angle = {self.wedge_angle:g} deg must be in (0, 45)")
        if not 0.0 < self.initial_angle < 60.0:
            raise ConfigError(f"initial_angle = {self.initial_angle:g} deg must be in (0, 60)")
        if not 0.0 < self.exit_height < self.bed_depth:
            raise ConfigError(f"exit_height = {self.exit_height:g} d must be positive and below "
                              f"bed_depth = {self.bed_depth:g} d")
        if not 0.0 < self.wedge_foot < self.length:
            raise ConfigError(
                f"a bed {self.bed_depth:g} d deep under a {self.initial_angle:g} deg surface does not fit a "
                f"{self.length:g} d box above a {self.wedge_angle:g} deg wedge; lengthen the box or thin the bed")

    @property
    def _tan_wedge(self):
        return math.tan(math.radians(self.wedge_angle))

    @property
    def _tan_surface(self):
        return math.tan(math.radians(self.initial_angle))

    @property
    def top_height(self):
        """Height of the initial surface at the back wall. [d]"""
        return self.exit_height + self._tan_surface * self.length

    @property
    def wedge_foot(self):
        """x where the wedge meets the floor. [d]

        The bed's vertical depth varies linearly along the wedge; the foot is placed so that its
        smallest value (at the foot when the surface is steeper than the wedge, at the back wall
        otherwise) is `bed_depth`.
        """
        if self._tan_surface >= self._tan_wedge:
            return self.length - (self.bed_depth - self.exit_height) / self._tan_surface
        return (self.top_height - self.bed_depth) / self._tan_wedge

    @property
    def wedge_top(self):
        """Height of the wedge at the back wall. [d]"""
        return self._tan_wedge * self.wedge_foot

    def base_height(self, x):
        """Height of the glued surface (mesh or floor, under the glued grains) at x. [d]"""
        x = np.asarray(x, dtype=float)
        return np.maximum(self.wedge_top - self._tan_wedge * x, 0.0)

    def surface_height(self, x):
        """Height of the initial (cut) surface at x. [d]"""
        return self.top_height - self._tan_surface * np.asarray(x, dtype=float)

    def bed_grains(self):
        """Grains of the settled bed at PACKED_FRACTION (an estimate, for planning). [-]"""
        x = np.linspace(0.0, self.length, 2001)
        h = self.surface_height(x) - self.base_height(x)
        area = float(np.sum(0.5 * (h[1:] + h[:-1]) * np.diff(x)))
        return round(area * self.width * PACKED_FRACTION / (math.pi / 6.0))


def full_box_grains(length, width, pile_height):
    """Grains of the filled box of the same length, for comparison. [-]"""
    return round(length * width * pile_height * PACKED_FRACTION / (math.pi / 6.0))


#: Glued bases of the reduced heap: "rsa", a random monolayer at `base_coverage` over a wall; "sealed",
#: on the wedge a monolayer that holds the bed by itself (no wall), on the floor the rsa one.
BASES = ("rsa", "sealed")
#: The sealed wedge: adsorption to saturation with centres at least this far apart, so that no gap
#: wider than about this is left. A free grain through a gap g overlaps its rims by 1 - g = 0.2 d; a
#: grain that falls the pile's 20 d at these grains' softness (E = 1 MPa) overlaps by about 0.075 d at
#: impact (Hertz), and one in a 1 d gap of the plain saturated layer (exclusion 1) did get through in a
#: tiny LIGGGHTS heap. [grain diameters]
SEAL_EXCLUSION = 0.8


def check_base(base, geometry=None):
    """Raise ConfigError unless `base` is one of :data:`BASES` (and, given the `geometry`, a sealed
    wedge is long enough to lay: its strip at least 2 d). """
    if base not in BASES:
        raise ConfigError(f"base = {base!r} must be one of {BASES}")
    if base == "sealed" and geometry is not None:
        strip = (geometry.wedge_foot - 0.5) / math.cos(math.radians(geometry.wedge_angle))
        if strip < 2.0:
            raise ConfigError(f"the wedge is {strip:.2f} d long along its slope: too short for a sealed base "
                              "(at least 2 d); lengthen the box or use base rsa")


def glued_base(geometry, coverage, seed, base="rsa"):
    """Centres of the glued grains: a random monolayer on the wedge and on the floor beyond its foot.

    On the wedge the monolayer is laid on the inclined strip and its centres lifted by half a
    diameter along the wedge's normal; floor grains closer than one diameter to a wedge grain are
    dropped. `base` "rsa" stops the adsorption at `coverage` (periodic strips, cut at the walls);
    "sealed" runs it on the wedge to saturation at a centre distance of :data:`SEAL_EXCLUSION`, on a
    strip closed at the back wall and the foot, so that no gap along the wedge is wider than about that
    (its glued grains overlap; the floor's layer is the rsa one). Returns an (n, 3) array of
    (x, y, z). [d]
    """
    check_base(base, geometry)
    beta = math.radians(geometry.wedge_angle)
    width = geometry.width
    rng_seed = int(seed)
    floor_length = geometry.length - geometry.wedge_foot
    if base == "sealed":
        # Centres touch the back wall at x = 0.5 and stop at the foot; along s the strip is closed.
        s0 = 0.5 * (1.0 - math.sin(beta)) / math.cos(beta)
        s1 = (geometry.wedge_foot - 0.5 * math.sin(beta)) / math.cos(beta)
        on_strip = saturated_monolayer(s1 - s0, width, rng_seed, periodic_length=False,
                                       exclusion=SEAL_EXCLUSION) + np.array([s0, 0.0])
    else:
        on_strip = random_monolayer(geometry.wedge_foot / math.cos(beta), width, coverage, rng_seed)
    on_floor = random_monolayer(floor_length, width, coverage, rng_seed + 7919)
    s, y = on_strip[:, 0], on_strip[:, 1]
    x = s * math.cos(beta) + 0.5 * math.sin(beta)
    z = geometry.wedge_top - s * math.sin(beta) + 0.5 * math.cos(beta)
    if base == "sealed":  # the closed strip's end columns lie on the back wall's and the foot's lines
        keep = (x >= 0.5 - 1e-9) & (x < geometry.wedge_foot + 1e-9)
    else:  # as the shipped rsa campaigns ran
        keep = (x > 0.5) & (x < geometry.wedge_foot)
    wedge = np.column_stack([x[keep], y[keep], z[keep]])
    floor = np.column_stack([on_floor[:, 0] + geometry.wedge_foot, on_floor[:, 1], np.full(len(on_floor), 0.5)])
    floor = floor[floor[:, 0] < geometry.length - 0.5]
    if len(wedge) and len(floor):
        near = wedge[wedge[:, 0] > geometry.wedge_foot - 2.0]
        delta = floor[:, None, :] - near[None, :, :]
        delta[..., 1] -= width * np.round(delta[..., 1] / width)
        clear = np.min(np.einsum("ijk,ijk->ij", delta, delta), axis=1, initial=np.inf) >= 1.0
        floor = floor[clear]
    return np.vstack([wedge, floor])


def wedge_wall_commands(base, engine="liggghts"):
    """The engine commands of the wedge's wall (the deck's wedge.in): under an "rsa" base, LIGGGHTS's
    mesh (wedge.stl, :func:`wedge_stl`) or LAMMPS's wall on the wedge's plane region; under a "sealed"
    one, none: no free grain gets through its glued grains to reach a wall, which would only cost (in
    LIGGGHTS the mesh is the fastest-growing part of the fixes' time)."""
    check_base(base)
    if base == "sealed":
        return "# base sealed: the wedge's glued grains hold the bed; the wedge has no wall\n"
    if engine == "lammps":
        return ("region          wedge plane ${wedge_x0} 0.0 0.0 ${wedge_nx} 0.0 ${wedge_nz} side in units box\n"
                "fix wedgewall all wall/gran/region granular ${contact} region wedge\n")
    return ("fix wedge all mesh/surface file wedge.stl type 2\n"
            "fix wedgewall all wall/gran model hertz tangential history rolling_friction ${rolling_model} "
            "mesh n_meshes 1 meshes wedge\n")


def wedge_stl(geometry, diameter, cell=1.0):
    """ASCII STL of the wedge's surface, in ~`cell` d triangles (LIGGGHTS 3.8 needs fine ones). [SI]"""
    beta = math.radians(geometry.wedge_angle)
    n_s = max(1, math.ceil(geometry.wedge_foot / math.cos(beta) / cell))
    n_y = max(1, math.ceil(geometry.width / cell))
    xs = np.linspace(0.0, geometry.wedge_foot, n_s + 1) * diameter
    zs = np.linspace(geometry.wedge_top, 0.0, n_s + 1) * diameter
    ys = np.linspace(0.0, geometry.width, n_y + 1) * diameter
    normal = f"{math.sin(beta):.9e} 0 {math.cos(beta):.9e}"
    lines = ["solid wedge"]
    for i in range(n_s):
        for j in range(n_y):
            a = (xs[i], ys[j], zs[i])
            b = (xs[i + 1], ys[j], zs[i + 1])
            c = (xs[i + 1], ys[j + 1], zs[i + 1])
            d = (xs[i], ys[j + 1], zs[i])
            for tri in ((a, b, c), (a, c, d)):
                lines += [f" facet normal {normal}", "  outer loop"]
                lines += [f"   vertex {p[0]:.9e} {p[1]:.9e} {p[2]:.9e}" for p in tri]
                lines += ["  endloop", " endfacet"]
    lines.append("endsolid wedge")
    return "\n".join(lines) + "\n"


def pour_blocks(geometry):
    """The bed's pour: (x0, x1, z0, z1, grains) per block along x, in d.

    Each block's floor sits just above the highest glued grain under it; it is filled loosely
    (POUR_FRACTION) with enough grains to settle (PACKED_FRACTION) above the initial surface plus
    CUT_MARGIN everywhere under it, asked POUR_SURPLUS times over for insert/pack's shortfall.
    """
    edges = np.linspace(0.5, geometry.length - 0.5, max(2, math.ceil((geometry.length - 1.0) / POUR_BLOCK) + 1))
    blocks = []
    for x0, x1 in zip(edges[:-1], edges[1:]):
        xx = np.linspace(x0, x1, 51)
        column = np.mean(geometry.surface_height(xx) + CUT_MARGIN - geometry.base_height(xx))
        grains = round(column * (x1 - x0) * geometry.width * PACKED_FRACTION / (math.pi / 6.0) * POUR_SURPLUS)
        z0 = float(geometry.base_height(x0)) + 1.2
        z1 = z0 + grains * (math.pi / 6.0) / (POUR_FRACTION * (x1 - x0) * geometry.width)
        blocks.append((float(x0), float(x1), z0, z1, int(grains)))
    return blocks


#: Engines pour_commands writes a pour for.
POUR_ENGINES = ("liggghts", "lammps")
#: LAMMPS's `create_atoms random` places every grain it is asked for (insert/pack places 80-96 %): it is
#: asked for the settled estimate (the block's grains over POUR_SURPLUS) and this margin. [-]
LAMMPS_POUR_MARGIN = 1.1


def pour_commands(blocks, width, diameter, seeds, engine="liggghts"):
    """Engine commands for the pour, one block at a time. [SI]

    LIGGGHTS: one block region and one `insert/pack` per block (the deck's particle distribution `pdd`).
    LAMMPS: one block region per block, its grain centres kept a radius inside it, and one
    `create_atoms random` with an overlap check (centres at least a diameter from every grain, glued ones
    included), as decks/lammps/heap.in fills its box; then the `flow` group is rebuilt and a pour that
    placed fewer grains than asked (create_atoms only warns) ends the run as an error.
    """
    if engine not in POUR_ENGINES:
        raise ConfigError(f"engine = {engine!r} has no pour; known: {POUR_ENGINES}")
    if len(seeds) < len(blocks):
        raise ConfigError(f"{len(blocks)} pour blocks need as many seeds, got {len(seeds)}")
    out = []
    if engine == "liggghts":
        for k, ((x0, x1, z0, z1, n), seed) in enumerate(zip(blocks, seeds)):
            out.append(f"region pour{k} block {x0 * diameter:.9e} {x1 * diameter:.9e} 0 {width * diameter:.9e} "
                       f"{z0 * diameter:.9e} {z1 * diameter:.9e} units box\n")
            out.append(f"fix pour{k} flow insert/pack seed {seed} distributiontemplate pdd insert_every once "
                       f"overlapcheck yes all_in yes particles_in_region {n} region pour{k}\n")
        return "".join(out)
    total = 0
    for k, ((x0, x1, z0, z1, n), seed) in enumerate(zip(blocks, seeds)):
        grains = lammps_pour_grains(n)
        total += grains
        out.append(f"region pour{k} block {(x0 + 0.5) * diameter:.9e} {(x1 - 0.5) * diameter:.9e} "
                   f"0 {width * diameter:.9e} {(z0 + 0.5) * diameter:.9e} {(z1 - 0.5) * diameter:.9e} units box\n")
        out.append(f"create_atoms 1 random {grains} {seed} pour{k} overlap {diameter:.9e} maxtry 2000 units box\n")
    out.append("group flow type 1\n")
    out.append(f'if "$(count(flow)) < {total}" then "print \'ERROR: poured $(count(flow)) of {total} grains\'" '
               f'"quit 1"\n')
    return "".join(out)


def lammps_pour_grains(grains):
    """Grains LAMMPS places in a pour block that insert/pack is asked `grains` for. [-]"""
    return max(1, round(grains / POUR_SURPLUS * LAMMPS_POUR_MARGIN))


def geometry_of(setup):
    """The WedgeGeometry of a heap set-up with `geometry == "wedge"`."""
    return WedgeGeometry(length=setup.length, width=setup.width, wedge_angle=setup.wedge_angle,
                         initial_angle=setup.initial_angle, bed_depth=setup.bed_depth,
                         exit_height=setup.exit_height)


def bed_variables(setup, geometry):
    """Deck variables of heap_bed.in that depend on the geometry (SI units)."""
    d = setup.diameter
    top_of_pour = max(z1 for _, _, _, z1, _ in pour_blocks(geometry))
    feed_z0 = geometry.top_height + 10.0
    lz = max(top_of_pour, feed_z0 + 3.0) + 2.0
    theta = math.radians(geometry.initial_angle)
    beta = math.radians(geometry.wedge_angle)
    return {
        "lx": setup.length * d, "ly": setup.width * d, "lz": lz * d,
        # The cut: everything above the initial surface line (a plane through (0, top) with normal n).
        "cut_z0": geometry.top_height * d, "cut_nx": math.sin(theta), "cut_nz": math.cos(theta),
        "feed_x0": 0.5 * d, "feed_x1": setup.feed_length * d, "feed_z0": feed_z0 * d, "feed_z1": (feed_z0 + 3.0) * d,
        # The wedge's plane, through its foot (x, z) = (wedge_x0, 0) with upward normal (wedge_nx, 0, wedge_nz):
        # the LAMMPS deck's wall (the LIGGGHTS deck reads the mesh wedge.stl instead).
        "wedge_x0": geometry.wedge_foot * d, "wedge_nx": math.sin(beta), "wedge_nz": math.cos(beta),
    }


def glued_commands(centres, diameter):
    """Commands (the same on LIGGGHTS and LAMMPS) creating the glued grains (type 2) at the given centres (in d). [SI]"""
    return "".join(f"create_atoms 2 single {x * diameter:.9e} {y * diameter:.9e} {z * diameter:.9e} units box\n"
                   for x, y, z in centres)


#: Freezing (an optional saving of the reduced heap): the surface is estimated in x bins of at least
#: this width from the grains they hold, at PACKED_FRACTION. [d]
FREEZE_BIN = 4.0
#: At most this many bins (the freeze line is one formula in the deck). [-]
FREEZE_MAX_BINS = 40
#: A grain faster than this is never frozen, whatever its depth (about 0.03 sqrt(g d)). [m/s]
FREEZE_SPEED = 0.003
#: The smallest freeze depth accepted: below it the flowing layer itself would be frozen. [d]
FREEZE_MIN_DEPTH = 8.0
#: The freeze line's shapes: straight between the bins' centres (where a bin's mean surface height is a
#: planar surface's own height), or flat across each bin (the first campaigns').
FREEZE_LINES = ("linear", "bins")


def freeze_bins(geometry):
    """Edges of the x bins the freeze line is estimated in, from the back wall to the exit. [d]"""
    n = max(1, min(FREEZE_MAX_BINS, math.floor(geometry.length / FREEZE_BIN)))
    return np.linspace(0.0, geometry.length, n + 1)


def freeze_line_terms(edges, d, shape="linear"):
    """The freeze line as terms of an atom-style variable (both engines), over the bins' heights
    ``v_fzh<k>``: flat per bin ("bins"), or straight between bin centres ("linear"). [SI]"""
    if shape not in FREEZE_LINES:
        raise ConfigError(f"freeze_line = {shape!r} must be one of {FREEZE_LINES}")
    n = len(edges) - 1
    if shape == "bins" or n == 1:
        return [f"(x>={x0 * d:.9e}&&x<{x1 * d:.9e})*v_fzh{k}" for k, (x0, x1) in enumerate(zip(edges[:-1], edges[1:]))]
    centres = 0.5 * (edges[:-1] + edges[1:])
    terms = []
    for j in range(n - 1):
        lo = edges[0] if j == 0 else centres[j]
        hi = edges[-1] if j == n - 2 else centres[j + 1]
        c0, c1 = centres[j] * d, centres[j + 1] * d
        terms.append(f"(x>={lo * d:.9e}&&x<{hi * d:.9e})*(v_fzh{j}+(v_fzh{j + 1}-v_fzh{j})*(x-{c0:.9e})/{c1 - c0:.9e})")
    return terms


def flow_segments(setup):
    """(first step, steps) of each engine run of the heap's flow, counted from the flow's start: the
    whole flow without checkpoints (``setup.checkpoint_interval`` 0), else runs of that length, the last
    one what is left. [steps]"""
    flow_steps = setup.steps(setup.flow_time)
    every = getattr(setup, "checkpoint_interval", 0.0)
    if not every:
        return [(0, flow_steps)]
    every = setup.steps(every)
    return [(start, min(every, flow_steps - start)) for start in range(0, flow_steps, every)]


#: The restart a segment of a checkpointed heap's flow ends with (:func:`flow_commands`), where the
#: next segment starts from.
CHECKPOINT_NAME = "checkpoint.restart"


def flow_commands(setup, geometry, engine="liggghts", segment=None):
    """The flow stage of heap_bed.in (both engines): one run of `flow_steps`, or, with
    ``setup.freeze_depth > 0``, runs of `freeze_interval` between which the deep bed is frozen anew.

    Freezing: at the start of the flow and after every interval, each x bin's surface height is
    estimated from the grains of `flow` it holds, frozen ones included (base height plus their volume at
    PACKED_FRACTION over the bin's area). The surface line runs straight between the bins' centres
    (``setup.freeze_line`` "linear"; beyond the first and last centre it continues their segment) or flat
    across each bin ("bins": on a slope the line then lies too high at a bin's downhill end, by half the
    bin's drop). A grain more than `freeze_depth` (vertical) below that line and slower than FREEZE_SPEED
    is frozen: its velocity and spin are set to zero, `fix freeze`
    keeps its force and torque zero, and contacts between frozen grains (and with the glued base) leave
    the neighbour list, so their cost is gone. The frozen set is rebuilt every interval, so grains the surface comes down to are
    released. Frozen grains are dumped with a velocity of exactly zero, which the analysis's guard reads.
    A `GRANFLOW_FROZEN step=... n=...` line is printed each time. SI units.

    `segment` (first step, steps), one of :func:`flow_segments` of a checkpointed heap, gives the
    commands of that engine run only: its share of the flow (the frozen set renewed at its start, as
    the one run renews it there, from the group the restart kept after the first segment), then the
    refill's fix removed, so that the restart carries no insertion state, and write_restart to
    CHECKPOINT_NAME (the last one's too: a longer flow_time goes on from it). None: the whole flow in
    one engine run.
    """
    d = setup.diameter
    flow_steps = setup.steps(setup.flow_time)
    start, steps_here = (0, flow_steps) if segment is None else segment
    end = ""
    if segment is not None:
        # LAMMPS's thermo reads the refill's count (f_feeder): a thermo without it first, or the
        # restart's set-up refuses the missing fix. thermo_style resets thermo_modify, and with `lost
        # error` write_restart refuses a grain its exchange drops past the exit (the open x boundary).
        end = ("thermo_style custom step atoms v_nflow c_kef v_kpg\nthermo_modify lost ignore norm no\n"
               if engine == "lammps" else "")
        end += f"unfix feeder\nwrite_restart {CHECKPOINT_NAME}\n"
    if not setup.freeze_depth:
        return f"run {steps_here}\n" + end
    chunk = max(1, setup.steps(setup.freeze_interval))
    edges = freeze_bins(geometry)
    grain_volume = math.pi / 6.0
    out = ["# Freezing of the deep bed (granflow.dem.bed.flow_commands).\n",
           "variable fstep equal step\n", "variable nfrozen equal count(frozen)\n"]
    for k, (x0, x1) in enumerate(zip(edges[:-1], edges[1:])):
        xx = np.linspace(x0, x1, 41)
        base = float(np.mean(geometry.base_height(xx))) + 1.0
        per_grain = grain_volume / (PACKED_FRACTION * geometry.width * (x1 - x0))
        out.append(f"region fzb{k} block {x0 * d:.9e} {x1 * d:.9e} INF INF INF INF units box\n")
        out.append(f"variable fzh{k} equal {base * d:.9e}+{per_grain * d:.9e}*count(flow,fzb{k})\n")
    out.append("variable fzline atom " + "+".join(freeze_line_terms(edges, d, setup.freeze_line)) + "\n")
    out.append(f"variable fz atom (type==1)*(z<v_fzline-{setup.freeze_depth * d:.9e})*"
               f"(vx*vx+vy*vy+vz*vz<{FREEZE_SPEED ** 2:.9e})\n")
    spin = "omegax 0.0 omegay 0.0 omegaz 0.0" if engine == "liggghts" else "omega 0.0 0.0 0.0"

    def freeze(first, restored=False):
        lines = [] if first else ["unfix frz\n"]
        lines += ["neigh_modify exclude none\n", "neigh_modify exclude type 2 2\n"]
        lines += [] if first and not restored else ["group frozen delete\n"]
        lines += ["group frozen variable fz\n", "velocity frozen set 0.0 0.0 0.0 units box\n",
                  f"set group frozen {spin}\n",
                  "neigh_modify exclude group frozen frozen\n", "neigh_modify exclude group frozen base\n",
                  "fix frz frozen freeze\n", 'print "GRANFLOW_FROZEN step=${fstep} n=${nfrozen}"\n']
        return lines

    out += freeze(True, restored=start > 0)
    done = 0
    while done < steps_here:
        steps = min(chunk, steps_here - done)
        out.append(f"run {steps}\n")
        done += steps
        if done < steps_here:
            out += freeze(False)
    return "".join(out) + end


def segment_runs(setup, segment=None):
    """How many engine runs the flow commands of one segment (:func:`flow_commands`; None: the whole
    flow) make: 1, or one per freeze interval. [-]"""
    steps = setup.steps(setup.flow_time) if segment is None else int(segment[1])
    if not setup.freeze_depth:
        return 1
    return math.ceil(steps / max(1, setup.steps(setup.freeze_interval)))


def flow_runs(setup):
    """How many engine runs the flow stage of :func:`flow_commands` makes, its segments' together. [-]"""
    return sum(segment_runs(setup, segment) for segment in flow_segments(setup))
