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
import json
import math
import pathlib
import shutil

import numpy as np

from granflow.dem import analysis, bed
from granflow.dem.engine import LOG_NAME
from granflow.dem.errors import ConfigError, OutputError
from granflow.dem.files import read_result, write_json
from granflow.dem.material import GrainMaterial, check_coverage, check_seed, prime_seed, require_positive
from granflow.dem.parsers import parse_dump
from granflow.dem.templates import DeckTemplate, engine_seeds


#: Heap geometries: the filled box, and the reduced heap (an erodible bed over a glued wedge).
GEOMETRIES = ("box", "wedge")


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
    base_coverage: float = 0.5  # glued area fraction of the rsa layers (the floor's under either base)
    #: The glued base (dem/bed.py, BASES): "rsa", random grains up to base_coverage over a wall; "sealed"
    #: (reduced heap only), the wedge's glued grains dense enough to hold the bed without its wall (cheaper).
    base: str = "rsa"
    settle_time: float = 0.4
    flow_time: float = 4.0
    dump_interval: float = 0.05
    thermo_interval: float = 0.01
    #: "box": the paper's filled box; "wedge": a bed of finite depth over a glued wedge (dem/bed.py),
    #: whose cost follows the flowing layer (the fields below apply to it only).
    geometry: str = "box"
    bed_depth: float = 14.0  # smallest vertical depth of the erodible bed above the wedge [d]
    wedge_angle: float = 20.0  # inclination of the glued wedge; below theta_stop of thick layers [deg]
    initial_angle: float = 28.0  # the bed's initial surface: above theta_heap approaches from erosion [deg]
    exit_height: float = 5.0  # initial surface height above the floor at the exit [d]
    relax_time: float = 0.05  # after the cut, before the front wall goes [s]
    #: Reduced heap only: grains deeper than this (vertically) below the surface are frozen, renewed every
    #: freeze_interval (dem/bed.py, flow_commands); 0 leaves every grain free. [d]
    freeze_depth: float = 0.0
    freeze_interval: float = 0.25  # [s]
    #: The freeze line's shape (dem/bed.py, flow_commands): "linear" between the x bins' centres, or
    #: "bins", flat across each bin (the campaigns before it; at 9 d bins it comes 1.8 d up at a bin's
    #: downhill end). With freeze_depth 0 it is recorded as None (and None with freezing is "linear").
    freeze_line: str | None = "linear"
    #: Reduced heap only: the flow stage runs as engine runs of this length, each from the restart the one
    #: before wrote, so that a run stopped mid-flow goes on from its last finished segment
    #: (`run_segments` with resume); a multiple of freeze_interval (with freezing), dump_interval,
    #: thermo_interval and feed_every. 0: the flow is one engine run (the campaigns before it). [s]
    checkpoint_interval: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        require_positive(self, ("length", "width", "pile_height", "rate", "feed_length", "feed_every",
                                "settle_time", "flow_time", "dump_interval", "thermo_interval", "bed_depth",
                                "wedge_angle", "initial_angle", "exit_height", "relax_time"))
        if self.geometry not in GEOMETRIES:
            raise ConfigError(f"geometry = {self.geometry!r} must be one of {GEOMETRIES}")
        if self.geometry == "wedge":
            bed.geometry_of(self)  # validates the wedge, the bed and the box together
        self._check_freeze()
        self._check_checkpoints()
        check_coverage(self.base_coverage)
        bed.check_base(self.base, bed.geometry_of(self) if self.geometry == "wedge" else None)
        if self.base != "rsa" and self.geometry != "wedge":
            raise ConfigError(f"base = {self.base!r} applies to the reduced heap only (geometry wedge); the "
                              "filled box's floor is an rsa monolayer over the flat wall")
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

    def _check_freeze(self):
        if not math.isfinite(self.freeze_depth) or self.freeze_depth < 0.0:
            raise ConfigError(f"freeze_depth = {self.freeze_depth:g} d must be 0 (no freezing) or positive")
        if not math.isfinite(self.freeze_interval) or self.freeze_interval <= 0.0:
            raise ConfigError(f"freeze_interval = {self.freeze_interval:g} s must be positive")
        if not self.freeze_depth:
            if self.freeze_interval != HeapSetup.freeze_interval:
                raise ConfigError(f"freeze_interval = {self.freeze_interval:g} s applies only with freeze_depth > 0")
            if self.freeze_line not in (None, HeapSetup.freeze_line):
                raise ConfigError(f"freeze_line = {self.freeze_line!r} applies only with freeze_depth > 0")
            object.__setattr__(self, "freeze_line", None)  # nothing is frozen: no line to record
            return
        if self.freeze_line is None:  # a set-up without freezing given a freeze depth: the default line
            object.__setattr__(self, "freeze_line", HeapSetup.freeze_line)
        if self.freeze_line not in bed.FREEZE_LINES:
            raise ConfigError(f"freeze_line = {self.freeze_line!r} must be one of {bed.FREEZE_LINES}")
        if self.freeze_interval < self.thermo_interval:
            raise ConfigError(f"freeze_interval = {self.freeze_interval:g} s is shorter than thermo_interval = "
                              f"{self.thermo_interval:g} s: each renewal rebuilds the neighbour lists")
        if self.geometry != "wedge":
            raise ConfigError("freeze_depth applies to the reduced heap only (geometry wedge); the filled box "
                              "is the reference it is checked against")
        if self.freeze_depth < bed.FREEZE_MIN_DEPTH:
            raise ConfigError(f"freeze_depth = {self.freeze_depth:g} d would freeze the flowing layer; give at "
                              f"least {bed.FREEZE_MIN_DEPTH:g} d (and check the runs' guard distance)")
        if self.freeze_interval > self.flow_time:
            raise ConfigError(f"freeze_interval = {self.freeze_interval:g} s is longer than flow_time = "
                              f"{self.flow_time:g} s")

    def _check_checkpoints(self):
        every = self.checkpoint_interval
        if not math.isfinite(every) or every < 0.0:
            raise ConfigError(f"checkpoint_interval = {every:g} s must be 0 (one engine run) or positive")
        if not every:
            return
        if self.geometry != "wedge":
            raise ConfigError("checkpoint_interval applies to the reduced heap only (geometry wedge)")
        if every > self.flow_time:
            raise ConfigError(f"checkpoint_interval = {every:g} s is longer than flow_time = {self.flow_time:g} s")
        steps = self.steps(every)
        periods = {"dump_interval": self.dump_interval, "thermo_interval": self.thermo_interval,
                   "feed_every": self.feed_every}
        if self.freeze_depth:
            periods["freeze_interval"] = self.freeze_interval
        for name, period in periods.items():
            if steps % max(1, self.steps(period)):
                raise ConfigError(f"checkpoint_interval = {every:g} s must be a whole multiple of {name} = "
                                  f"{period:g} s, so that each segment ends where the one engine run would "
                                  "dump, log, refill and renew the frozen set")

    def variables(self):
        """Deck variables: the material's, and rot_weight 1 for the shared thermo's kpg (translational plus
        rotational; the heap's analysis reads the dumps, not kpg)."""
        return super().variables() | {"rot_weight": 1}

    @property
    def rate_per_width(self):
        """Refill rate per unit width, to compare boxes of different widths. [grains/(s d)]"""
        return self.rate / self.width

    @property
    def n_grains(self):
        """Grains of the initial fill: the settled pile at volume fraction 0.6 (box), the bed (wedge)."""
        if self.geometry == "wedge":
            return bed.geometry_of(self).bed_grains()
        return round(self.length * self.width * self.pile_height * 0.6 / (math.pi / 6.0))

    @property
    def segments(self):
        """(first step, steps) of each engine run of the flow, counted from its start (one without
        checkpoints; :func:`granflow.dem.bed.flow_segments`). [steps]"""
        return bed.flow_segments(self)

    @property
    def flow_runs(self):
        """Engine runs of the flow stage: 1, or one per freeze interval. [-]"""
        return bed.flow_runs(self)

    def base_height(self, x):
        """Height of the top of the glued grains under the heap at x (floor or wedge). [d]"""
        if self.geometry == "wedge":
            return bed.geometry_of(self).base_height(x) + 1.0
        return np.ones_like(np.asarray(x, dtype=float))


class HeapRun(DeckTemplate):
    """The heap stage: fill, settle, open the front wall, refill; reads the checked engine run."""

    stage = "heap"
    deck = "heap.in"
    title = "granflow heap"
    base_layer = True
    end_marker = "GRANFLOW_HEAP"

    def variables(self, setup, **context):
        d = setup.diameter
        fill_top = setup.pile_height * 0.6 / 0.35 + 1.2
        lz = fill_top + 4.0
        return setup.variables() | engine_seeds(setup.seed, ("seed", "seed_feed")) | {
            "lx": setup.length * d, "ly": setup.width * d, "lz": lz * d,
            "fill_x0": 0.5 * d, "fill_x1": (setup.length - 0.5) * d, "fill_z0": 1.2 * d, "fill_z1": fill_top * d,
            "feed_x1": setup.feed_length * d, "feed_z0": (lz - 3.5) * d, "feed_z1": (lz - 0.5) * d,
            "n_grains": setup.n_grains, "rate": setup.rate, "feed_every": setup.steps(setup.feed_every),
            "feed_velocity": -setup.feed_velocity,
            "settle_steps": setup.steps(setup.settle_time), "flow_steps": setup.steps(setup.flow_time),
            "dump_every": setup.steps(setup.dump_interval), "thermo_every": setup.steps(setup.thermo_interval),
        }

    def read_results(self, setup, run_dir, run, **context):
        if len(run.thermo) < 2:
            raise OutputError("the heap log has fewer than two runs (settle, flow)", run_dir)
        return run


class WedgeHeapRun(HeapRun):
    """The reduced heap: pour a bed over the glued wedge and floor, settle, cut, open, refill."""

    stage = "heap-wedge"
    deck = "heap_bed.in"
    title = "granflow reduced heap"
    base_layer = False  # the wedge's and floor's glued grains are written by files()

    def variables(self, setup, **context):
        geometry = bed.geometry_of(setup)
        return setup.variables() | engine_seeds(setup.seed, ("seed", "seed_feed")) | bed.bed_variables(setup, geometry) | {
            "rate": setup.rate, "feed_every": setup.steps(setup.feed_every), "feed_velocity": -setup.feed_velocity,
            "settle_steps": setup.steps(setup.settle_time), "relax_steps": setup.steps(setup.relax_time),
            "flow_steps": setup.steps(setup.flow_time),
            "dump_every": setup.steps(setup.dump_interval), "thermo_every": setup.steps(setup.thermo_interval),
        }

    def files(self, setup, engine="liggghts", segment=None, **context):
        """base.in (the glued grains), fill.in (the pour) and flow.in (the flow stage, with or without
        freezing; of a checkpointed heap, its first segment's share) and wedge.in (the wedge's wall,
        :func:`granflow.dem.bed.wedge_wall_commands`) in the engine's commands; wedge.stl, the wedge's mesh, for LIGGGHTS under an rsa base only (the LAMMPS
        deck's wedge is a wall on an inclined plane region; a sealed base needs no wall)."""
        geometry = bed.geometry_of(setup)
        blocks = bed.pour_blocks(geometry)
        seeds = [prime_seed(7919 * setup.seed + 1009 * (k + 1)) for k in range(len(blocks))]
        glued = bed.glued_base(geometry, setup.base_coverage, setup.seed, setup.base)
        files = {
            "base.in": bed.glued_commands(glued, setup.diameter),
            "fill.in": bed.pour_commands(blocks, setup.width, setup.diameter, seeds, engine=engine),
            "flow.in": bed.flow_commands(setup, geometry, engine=engine, segment=segment),
            "wedge.in": bed.wedge_wall_commands(setup.base, engine),
        }
        if engine == "liggghts" and setup.base == "rsa":
            files["wedge.stl"] = bed.wedge_stl(geometry, setup.diameter)
        return files

    def params(self, setup, segment=None, **context):
        g = bed.geometry_of(setup)
        return {"geometry": {"wedge_foot": g.wedge_foot, "wedge_top": g.wedge_top, "top_height": g.top_height,
                             "bed_grains": g.bed_grains()}} | ({"segment": list(segment)} if segment else {})

    def read_results(self, setup, run_dir, run, segment=None, **context):
        runs = bed.segment_runs(setup, segment)
        if len(run.thermo) != 3 + runs:
            raise OutputError(f"the reduced-heap log has {len(run.thermo)} runs, not {3 + runs} (start, "
                              f"settle, relax, and the flow in {runs} interval(s))", run_dir)
        return run


class WedgeHeapContinue(WedgeHeapRun):
    """One later segment of a checkpointed reduced heap's flow, from the restart the one before wrote."""

    stage = "heap-wedge-continue"
    deck = "heap_bed_continue.in"
    title = "granflow reduced heap, continued"

    def variables(self, setup, *, segment=(0, 1), restart_in="checkpoint.restart", index=2, **context):
        # A seed of its own for each segment's refill (the restart keeps no insertion state).
        return super().variables(setup) | {
            "restart_in": str(restart_in), "flow_steps": int(segment[1]),
            "seed_feed": prime_seed(104729 * setup.seed + 1009 * int(index)),
        }

    def files(self, setup, engine="liggghts", segment=None, **context):
        """flow.in (this segment's share of the flow) and the wedge's wall (wedge.in, wedge.stl): the
        glued grains and the bed come with the restart."""
        files = super().files(setup, engine=engine, segment=segment)
        return {name: text for name, text in files.items() if name not in ("base.in", "fill.in")}

    def params(self, setup, segment=None, index=2, **context):
        return super().params(setup, segment=segment) | {"index": int(index)}

    def read_results(self, setup, run_dir, run, segment=None, **context):
        runs = bed.segment_runs(setup, segment)
        if len(run.thermo) != runs:
            raise OutputError(f"the continued heap's log has {len(run.thermo)} runs, not {runs} (the segment's "
                              "flow intervals)", run_dir)
        return run


HEAP = HeapRun()
WEDGE_HEAP = WedgeHeapRun()
WEDGE_HEAP_CONTINUE = WedgeHeapContinue()

#: What a finished segment of a checkpointed heap records in its folder's result.json.
SEGMENT_KEYS = ("segment", "steps", "wall_time", "engine_version")


def check_segment_refill(setup, engine):
    """ConfigError unless each segment of a checkpointed heap ends on its engine's refill cadence.

    HeapSetup checks the LIGGGHTS refill (every feed_every); the LAMMPS decks deposit one grain every
    round(1 / (rate dt)) steps, a fix each segment starts anew, so a segment that is not a whole number
    of those periods would deposit one grain more per segment than the one run (0.3 % at Q = 3000
    grains/s, dt = 1e-5 s, 0.1 s segments)."""
    if not setup.checkpoint_interval or engine != "lammps":
        return
    period = max(1, round(1.0 / (setup.rate * setup.dt)))
    steps = setup.steps(setup.checkpoint_interval)
    if steps % period:
        raise ConfigError(f"checkpoint_interval = {setup.checkpoint_interval:g} s ({steps} steps) must be a whole "
                          f"multiple of the LAMMPS refill's period, one grain every {period} steps at rate = "
                          f"{setup.rate:g} grains/s and dt = {setup.dt:g} s, so that each segment refills as the "
                          "one engine run would")


def segment_folder(run_dir, index):
    """The folder of a checkpointed heap's segment `index` (1, 2, ...) in its run folder."""
    return pathlib.Path(run_dir) / f"segment-{index:02d}"


@dataclasses.dataclass(frozen=True)
class HeapRunSummary:
    """What :func:`run_segments` ran: the engine's version (each distinct one, in order, where segments
    ran under different builds), the wall time summed over the segments (a resumed run's read-back ones
    included), the segments, and how many were read back."""

    version: str
    wall_time: float
    segments: int
    resumed_segments: int = 0


def run_heap(setup, run_dir, profile=None):
    """Run the heap deck in run_dir and return the checked engine run (no analysis, see
    :func:`analyse_heap`). A checkpointed heap runs in segments: :func:`run_segments`."""
    if setup.checkpoint_interval:
        raise ConfigError("a checkpointed heap (checkpoint_interval > 0) runs in segments: use run_segments")
    template = WEDGE_HEAP if setup.geometry == "wedge" else HEAP
    return template.execute(setup, run_dir, profile)


def run_segments(setup, run_dir, profile=None, resume=False, log=None):
    """Run a checkpointed heap's engine runs in run_dir (no analysis, see :func:`analyse_heap`); returns a
    :class:`HeapRunSummary`.

    Segment k runs in ``segment-<k>`` (:func:`segment_folder`): the first makes the bed and runs the
    flow's first ``setup.checkpoint_interval``, each later one starts from the restart of the one before.
    With `resume`, the segments that finished with the same inputs (:meth:`DeckTemplate.finished`; the
    restart the next one starts from still there) are read back, up to the first that did not; it and
    every later one run anew, each in a cleared folder. `log` gets one line per segment.
    """
    from granflow.dem.engine import EngineProfile

    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    if not setup.checkpoint_interval:
        raise ConfigError("run_segments needs a checkpointed heap (checkpoint_interval > 0)")
    check_segment_refill(setup, profile.engine)
    segments = setup.segments
    read_back, restart, walls, versions, reused = bool(resume), None, [], [], 0
    for index, segment in enumerate(segments, 1):
        folder = segment_folder(run_dir, index)
        template = WEDGE_HEAP if index == 1 else WEDGE_HEAP_CONTINUE
        context = _segment_context(index, segment, restart)
        recorded = _finished_segment(setup, run_dir, index, segment, restart, profile) if read_back else None
        if recorded is None:
            if read_back or index == 1:
                # From here every segment runs anew: no later one of an earlier chain may be read back,
                # even if this run is stopped before it reaches them (each started from a restart this
                # chain replaces). Their records go first, then the later ones' folders.
                _forget_segments(run_dir, index)
            read_back = False
            was_read = False
            if folder.exists():
                shutil.rmtree(folder)  # what a segment killed mid-run, or an earlier chain, left
            run = template.execute(setup, folder, profile, **context)
            recorded = {"segment": index, "steps": list(segment), "wall_time": run.wall_time,
                        "engine_version": run.version}
            write_json(folder / "result.json", recorded)
        else:
            reused, was_read = reused + 1, True
        walls.append(float(recorded["wall_time"]))
        versions.append(recorded["engine_version"])
        restart = str((folder / bed.CHECKPOINT_NAME).resolve())
        if log is not None:
            t0, t1 = (setup.dt * (segment[0] + n) for n in (0, segment[1]))
            log(f"segment {index}/{len(segments)} (flow {t0:g}-{t1:g} s): "
                + ("read back from the interrupted run" if was_read else f"ran in {walls[-1]:.0f} s"))
    return HeapRunSummary(version=", ".join(dict.fromkeys(versions)), wall_time=sum(walls), segments=len(segments),
                          resumed_segments=reused)


def _segment_context(index, segment, restart):
    return {"segment": tuple(segment)} | ({} if index == 1 else {"restart_in": restart, "index": index})


def _finished_segment(setup, run_dir, index, segment, restart, profile):
    """What segment `index` recorded in run_dir if it finished with the inputs it would have now,
    starting from `restart` (the one before's), and still has what the analysis and the next segment
    read (its log and dump; its restart, unless it is the set-up's last); else None."""
    folder = segment_folder(run_dir, index)
    template = WEDGE_HEAP if index == 1 else WEDGE_HEAP_CONTINUE
    recorded = template.finished(_as_run(setup, folder), folder, profile, required=SEGMENT_KEYS,
                                 **_segment_context(index, segment, restart))
    last = index == len(setup.segments)
    needed = [profile.log_name, "frames.dump"] + ([] if last else [bed.CHECKPOINT_NAME])
    if recorded is not None and not all((folder / name).is_file() for name in needed):
        return None
    return recorded


def readable_segments(setup, run_dir, profile=None):
    """How many segments a resumed :func:`run_segments` of `setup` would read back from run_dir (the
    finished ones up to the first that would run again); nothing is run or written."""
    from granflow.dem.engine import EngineProfile

    profile = profile or EngineProfile()
    restart, count = None, 0
    for index, segment in enumerate(setup.segments, 1):
        if _finished_segment(setup, pathlib.Path(run_dir), index, segment, restart, profile) is None:
            break
        count += 1
        restart = str((segment_folder(run_dir, index) / bed.CHECKPOINT_NAME).resolve())
    return count


def _as_run(setup, folder):
    """The set-up a segment in `folder` ran under, where it ran as a segment of a flow of another length
    (its params.json's flow_time): `setup` with that flow_time; else `setup`.

    A segment of a shorter or longer flow is the same engine run as this flow's segment of the same
    steps (its deck records the flow's total only as the first segment's cap on LAMMPS insertions,
    which the segment's end removes), so a rerun with a longer flow_time reads it back (the run is
    lengthened), and so does one that takes a stopped lengthening back to a shorter one. The last
    segment of a flow from before every segment wrote its restart has none, and runs again."""
    try:
        recorded = float(json.loads((folder / "params.json").read_text())["setup"]["flow_time"])
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        return setup
    if recorded > 0.0 and recorded != setup.flow_time:
        try:
            return dataclasses.replace(setup, flow_time=recorded)
        except ConfigError:
            return setup
    return setup


def segment_folders(run_dir):
    """The segment folders a checkpointed heap left in run_dir, by their number (segment-100 after
    segment-99), whatever chain left them."""
    found = []
    for path in pathlib.Path(run_dir).glob("segment-*"):
        number = path.name[len("segment-"):]
        if path.is_dir() and number.isdigit():
            found.append((int(number), path))
    return [path for _, path in sorted(found)]


def _forget_segments(run_dir, first):
    """Remove the result.json of segment `first` and of every one after it (of whatever chain left them),
    then the later ones' folders: nothing of them is read again, and `dem status`, which reads the
    latest segment's log, would report an old chain's step."""
    later = [path for path in segment_folders(run_dir) if int(path.name[len("segment-"):]) >= first]
    for path in later:
        (path / "result.json").unlink(missing_ok=True)
    for path in later:
        if path != segment_folder(run_dir, first):  # that one is cleared just before it runs
            shutil.rmtree(path)


def _segment_is_the_flows(setup, run_dir, index):
    record = read_result(segment_folder(run_dir, index) / "result.json", ("steps",))
    return record is not None and list(record["steps"]) == list(setup.segments[index - 1])


def chain_mismatch(setup, run_dir):
    """Why run_dir no longer holds the flow of `setup` (a checkpointed heap): the first of its segments
    that did not finish or is another flow's (a lengthening of the run, stopped, or one that ran its last
    segment again, changed the folder after the set-up's result); None where every segment is the flow's."""
    if not getattr(setup, "checkpoint_interval", 0.0):
        return None
    for index, segment in enumerate(setup.segments, 1):
        if not _segment_is_the_flows(setup, run_dir, index):
            return (f"segment {index} of {len(setup.segments)} is not this flow's (steps {list(segment)}) or "
                    "has not finished: the run folder holds another flow now (rerun the folder's command to "
                    "finish it)")
    return None


def insertions(log_text, fix_id="feeder"):
    """(step, grains inserted) for every insertion event of one insert fix, from the log."""
    return analysis.insertions(log_text, fix_id)


def heap_outputs(setup, run_dir, log_name=LOG_NAME):
    """(engine log text, dump frames) of a finished heap run: its one engine run's, or a checkpointed
    heap's segments' in order, logs one after the other and the frames of each segment after the last
    step of the one before (a segment's dump repeats the step the one before ended on where that is a
    dump step). OutputError, naming the segment, where one lacks its log or dump."""
    run_dir = pathlib.Path(run_dir)
    if not getattr(setup, "checkpoint_interval", 0.0):
        return (run_dir / log_name).read_text(errors="replace"), parse_dump(run_dir / "frames.dump")
    texts, frames = [], []
    for index, segment in enumerate(setup.segments, 1):
        folder = segment_folder(run_dir, index)
        for name in (log_name, "frames.dump"):
            if not (folder / name).is_file():
                raise OutputError(f"segment {index} of {len(setup.segments)} has no {name}: the run is not "
                                  "complete (rerun its command to resume it)", folder)
        if not _segment_is_the_flows(setup, run_dir, index):
            raise OutputError(chain_mismatch(setup, run_dir), folder)
        texts.append((folder / log_name).read_text(errors="replace"))
        last = frames[-1]["step"] if frames else -1
        frames += [frame for frame in parse_dump(folder / "frames.dump") if frame["step"] > last]
    return "\n".join(texts), frames


def analyse_heap(setup, run_dir, *, x_margins=(0.15, 0.15), block_count=3, window=0.5, engine_log=None,
                 log_name=LOG_NAME):
    """Analyse a finished heap run from its files (see :func:`granflow.dem.analysis.heap_analysis`);
    `engine_log`, the one engine run's log text where it is at hand, else the logs named `log_name`."""
    run_dir = pathlib.Path(run_dir)
    if engine_log is not None and not setup.checkpoint_interval:
        log_text, frames = engine_log, parse_dump(run_dir / "frames.dump")
    else:
        log_text, frames = heap_outputs(setup, run_dir, log_name)
    return analysis.heap_analysis(setup, log_text, frames, x_margins=x_margins, block_count=block_count,
                                  window=window, run_dir=run_dir)


def heap_experiment(setup, run_dir, profile=None, resume=False, log=None):
    """Run and analyse one heap; writes result.json in run_dir and returns it. `resume` and `log`: see
    :func:`run_segments` (a checkpointed heap's result records its segments and how many were read back;
    its wall_time includes theirs)."""
    from granflow.dem.engine import EngineProfile

    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    if setup.checkpoint_interval:
        run = run_segments(setup, run_dir, profile, resume=resume, log=log)
        result = analyse_heap(setup, run_dir, log_name=profile.log_name)
    else:
        run = run_heap(setup, run_dir, profile)
        result = analyse_heap(setup, run_dir, engine_log=run.log)
    result.update(wall_time=run.wall_time, engine_version=run.version, setup=setup.to_dict(),
                  simulated_time=setup.settle_time + setup.flow_time)
    if setup.checkpoint_interval:
        result.update(segments=run.segments, resumed_segments=run.resumed_segments)
    write_json(run_dir / "result.json", result)
    return result
