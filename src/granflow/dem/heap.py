"""The paper's heap set-up: a box filled and settled, its front wall removed, refilled at the top.

Supplementary Materials: 400 d x 400 d x 20 d, periodic across the width, the wall at x = 400 d removed,
continuous refill at the top, grains leaving at the bottom exit, run to steady state; the flowing
thickness from the inflection point of the velocity profile. Here: the same deck family at a size
chosen by the user (defaults fit a 2-core machine), the same grains as the inclined plane
(:class:`~granflow.dem.material.GrainMaterial`), a glued random monolayer on the floor, grains that
pass x = length removed by the engine (non-periodic x) and counted.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import re

import numpy as np

from granflow.dem import analysis
from granflow.dem.deck import base_commands, random_monolayer, resolve_deck
from granflow.dem.engine import EngineProfile, run_deck
from granflow.dem.errors import ConfigError, OutputError
from granflow.dem.material import GrainMaterial, check_coverage, check_seed, prime_seed, require_positive, write_json
from granflow.dem.parsers import parse_dump, parse_thermo

_INSERTED = re.compile(r"Particle insertion (\w+): inserted (\d+) particle templates .* at step (\d+)")


@dataclasses.dataclass(frozen=True)
class HeapSetup(GrainMaterial):
    """One heap run. Lengths in grain diameters, times in seconds, rate in grains per second."""

    length: float = 45.0  # box length; the front wall at x = length is removed [d]
    width: float = 5.0  # periodic span [d]; the paper used 20
    pile_height: float = 26.0  # settled height of the initial fill [d]
    rate: float = 2000.0  # refill Q [grains/s]
    feed_length: float = 10.0  # the refill region spans x in [0.5, feed_length] [d]
    feed_velocity: float = 0.3  # downward speed of refilled grains [m/s]
    feed_every: float = 0.005  # refill interval [s]
    seed: int = 1
    base_coverage: float = 0.5
    settle_time: float = 0.4
    flow_time: float = 4.0
    dump_interval: float = 0.05
    thermo_interval: float = 0.01

    def __post_init__(self):
        super().__post_init__()
        require_positive(self, ("length", "width", "pile_height", "rate", "feed_length", "feed_every",
                                "settle_time", "flow_time", "dump_interval", "thermo_interval"))
        check_coverage(self.base_coverage)
        check_seed(self.seed)
        if self.feed_length >= self.length / 2:
            raise ConfigError(f"feed_length = {self.feed_length:g} must be under half the box length {self.length:g}")
        per_insertion = self.rate * self.feed_every
        capacity = 0.3 * (self.feed_length - 0.5) * self.width * 3.0 / (math.pi / 6.0)
        if per_insertion > capacity:
            raise ConfigError(
                f"rate = {self.rate:g} grains/s inserts {per_insertion:.0f} grains every {self.feed_every:g} s, "
                f"more than the refill region holds (~{capacity:.0f}); lower feed_every or widen the box"
            )

    @property
    def rate_per_width(self):
        """Refill rate per unit width, to compare boxes of different widths. [grains/(s d)]"""
        return self.rate / self.width

    @property
    def n_grains(self):
        """Grains of the initial fill: the settled pile at volume fraction 0.6."""
        return round(self.length * self.width * self.pile_height * 0.6 / (math.pi / 6.0))


def run_heap(setup, run_dir, profile=None):
    """Run the heap deck in run_dir and return the raw series (no analysis). See :func:`analyse_heap`."""
    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    d = setup.diameter
    fill_top = setup.pile_height * 0.6 / 0.35 + 1.2
    lz = fill_top + 4.0
    variables = setup.variables() | {
        "lx": setup.length * d, "ly": setup.width * d, "lz": lz * d,
        "fill_x0": 0.5 * d, "fill_x1": (setup.length - 0.5) * d, "fill_z0": 1.2 * d, "fill_z1": fill_top * d,
        "feed_x1": setup.feed_length * d, "feed_z0": (lz - 3.5) * d, "feed_z1": (lz - 0.5) * d,
        "n_grains": setup.n_grains, "rate": setup.rate, "feed_every": setup.steps(setup.feed_every),
        "feed_velocity": -setup.feed_velocity,
        "seed": prime_seed(7919 * setup.seed), "seed_feed": prime_seed(104729 * setup.seed),
        "seed_template": 15485863, "seed_distribution": 32452843,
        "settle_steps": setup.steps(setup.settle_time), "flow_steps": setup.steps(setup.flow_time),
        "dump_every": setup.steps(setup.dump_interval), "thermo_every": setup.steps(setup.thermo_interval),
    }
    write_json(run_dir / "params.json", {"stage": "heap", "setup": setup.to_dict(), "deck": variables,
                                         "engine": {"argv": profile.argv(), "ranks": profile.ranks}})
    base = random_monolayer(setup.length, setup.width, setup.base_coverage, setup.seed)
    run = run_deck(profile, run_dir, resolve_deck("heap.in", variables, "granflow heap"),
                   files={"base.in": base_commands(base, d)})
    if len(run.thermo) < 2:
        raise OutputError("the heap log has fewer than two runs (settle, flow)", run_dir)
    return run


def insertions(log_text, fix_id="feeder"):
    """(step, grains inserted) for every insertion event of one insert fix, from the log."""
    return [(int(m.group(3)), int(m.group(2))) for m in _INSERTED.finditer(log_text) if m.group(1) == fix_id]


def analyse_heap(setup, run_dir, *, x_margins=(0.15, 0.15), block_count=3, window=0.5, engine_log=None):
    """Steady state, surface angle, velocity profile, flowing thickness and interface angle of a heap run.

    Parameters
    ----------
    setup : HeapSetup
    run_dir : path
        Folder of a finished :func:`run_heap`.
    x_margins : (float, float)
        Fractions of the box length left out of the fits after the refill region and before the exit.
    block_count : int
        The steady part is cut into this many time blocks; the spread over blocks is the uncertainty.
    window : float
        Window of the steady-state test. [s]

    Returns
    -------
    dict
        Series (times, grains, surface angles), inflow and outflow counts, steady start, and for the
        steady part: theta_surface, theta_heap (the interface angle, taken as the surface angle: they are
        parallel in steady state; theta_interface, from the crossover depths along x, is kept as a
        check), R (flowing thickness), their
        spreads over blocks, the time-averaged velocity profile, and the intermittency flag.
    """
    run_dir = pathlib.Path(run_dir)
    log_text = engine_log if engine_log is not None else (run_dir / "log.liggghts").read_text(errors="replace")
    settle, flow = parse_thermo(log_text)[-2:]
    fed = insertions(log_text)
    inserted = sum(n for _, n in fed)
    n_start, n_end = int(flow["nflow"][0]), int(flow["nflow"][-1])
    left = inserted - (n_end - n_start)
    frames = parse_dump(run_dir / "frames.dump")
    if not frames:
        raise OutputError("frames.dump has no frame", run_dir)
    d = setup.diameter
    step0 = int(flow["Step"][0])
    x_lo = setup.feed_length + x_margins[0] * setup.length
    x_hi = setup.length * (1.0 - x_margins[1])
    times, angles, grains, speeds, lines = [], [], [], [], []
    for frame in frames:
        c = frame["columns"]
        x, y, z = c["x"] / d, c["y"] / d, c["z"] / d
        angle, _, intercept = analysis.surface_line(x, y, z, (x_lo, x_hi), setup.width)
        times.append((frame["step"] - step0) * setup.dt)
        angles.append(angle)
        grains.append(len(x))
        lines.append((angle, intercept))
        inside = (x > x_lo) & (x < x_hi)
        depth = analysis.depth_below_surface(x[inside], z[inside], angle, intercept) if math.isfinite(angle) else np.array([])
        top = depth < 2.0
        v = analysis.downslope_velocity(c["vx"][inside][top], c["vz"][inside][top], angle) if top.any() else [np.nan]
        speeds.append(float(np.mean(v)))
    times, angles, grains, speeds = map(np.array, (times, angles, grains, speeds))
    start = analysis.steady_start(times, grains, angles, setup.rate, window=window)
    result = {
        "times": times.tolist(), "surface_angles": angles.tolist(), "grains": grains.tolist(),
        "surface_speed": speeds.tolist(), "inserted": inserted, "insertions": len(fed),
        "inserted_rate": inserted / setup.flow_time, "left_the_box": int(left), "steady_start": start,
        "x_fit_range": [x_lo, x_hi], "rate": setup.rate, "rate_per_width": setup.rate_per_width,
        "length": setup.length, "width": setup.width, "seed": setup.seed,
    }
    if math.isnan(start):
        result.update(steady=False, theta_surface=math.nan, theta_heap=math.nan, R=math.nan, intermittent=None)
        return result
    steady = np.nonzero(times >= start)[0]
    flagged, stats = analysis.is_intermittent(speeds[steady]) if len(steady) >= 4 else (None, {})
    blocks = np.array_split(steady, max(1, min(block_count, len(steady) // 2)))
    per_block = [_profile_block(frames, b, lines, setup, (x_lo, x_hi)) for b in blocks]
    all_frames = _profile_block(frames, steady, lines, setup, (x_lo, x_hi))
    spread = {k: float(np.nanstd([p[k] for p in per_block], ddof=1)) if len(per_block) > 1 else math.nan
              for k in ("theta_surface", "theta_heap", "R")}
    result.update(
        steady=True, intermittent=flagged, intermittency=stats,
        theta_surface=all_frames["theta_surface"], theta_heap=all_frames["theta_heap"], R=all_frames["R"],
        R_inflection=all_frames["R_inflection"], theta_interface=all_frames["theta_interface"],
        theta_interface_err=all_frames["theta_interface_err"],
        theta_surface_std=spread["theta_surface"], theta_heap_std=spread["theta_heap"], R_std=spread["R"],
        blocks=per_block, profile=all_frames["profile"], steady_frames=len(steady),
    )
    return result


def _profile_block(frames, indices, lines, setup, x_range, n_windows=3):
    """Time-averaged velocity profile over some frames, its inflection depth, and the interface angle."""
    d = setup.diameter
    edges = np.arange(-1.0, 20.0 + 1e-9, 0.5)
    angle = float(np.nanmean([lines[i][0] for i in indices]))
    sub_edges = np.linspace(x_range[0], x_range[1], n_windows + 1)
    depth_all, vel_all, win_all = [], [], []
    for i in indices:
        c = frames[i]["columns"]
        x, z = c["x"] / d, c["z"] / d
        a, intercept = lines[i]
        inside = (x > x_range[0]) & (x < x_range[1])
        depth_all.append(analysis.depth_below_surface(x[inside], z[inside], a, intercept))
        vel_all.append(analysis.downslope_velocity(c["vx"][inside], c["vz"][inside], a))
        win_all.append(np.searchsorted(sub_edges, x[inside]) - 1)
    depth, vel, win = (np.concatenate(v) for v in (depth_all, vel_all, win_all))
    centres, mean_v, counts = analysis.binned_profile(depth, vel, edges)
    layer = analysis.flowing_thickness(centres, mean_v, counts)
    # Interface check: the crossover depth in each x window, placed below the mean surface line.
    intercept = float(np.nanmean([lines[i][1] for i in indices]))
    xs, zs = [], []
    for w in range(n_windows):
        sel = win == w
        c_w, v_w, n_w = analysis.binned_profile(depth[sel], vel[sel], edges)
        r_w = analysis.flowing_thickness(c_w, v_w, n_w)["thickness"]
        if math.isfinite(r_w):
            xm = 0.5 * (sub_edges[w] + sub_edges[w + 1])
            xs.append(xm)
            zs.append(intercept - math.tan(math.radians(angle)) * xm - r_w / math.cos(math.radians(angle)))
    interface, interface_err = analysis.fit_slope_angle(xs, zs) if len(xs) >= 3 else (math.nan, math.nan)
    return {
        # In a steady heap the solid-fluid interface runs parallel to the free surface: theta_heap is the
        # surface angle, which is measured far more precisely; the interface fit is kept as a check.
        "theta_surface": angle, "theta_heap": angle, "theta_interface": interface,
        "theta_interface_err": interface_err, "R": layer["thickness"], "R_inflection": layer["inflection"],
        "profile": {"depth": centres.tolist(), "velocity": mean_v.tolist(), "counts": counts.tolist()},
    }


def heap_experiment(setup, run_dir, profile=None):
    """Run and analyse one heap; writes result.json in run_dir and returns it."""
    run_dir = pathlib.Path(run_dir)
    run = run_heap(setup, run_dir, profile)
    result = analyse_heap(setup, run_dir, engine_log=run.log)
    result.update(wall_time=run.wall_time, engine_version=run.version, setup=setup.to_dict(),
                  simulated_time=setup.settle_time + setup.flow_time)
    write_json(run_dir / "result.json", result)
    return result
