"""The paper's inclined-plane set-up, and a stop-angle measurement from restarts.

Set-up (Supplementary Materials): identical spheres, d = 1 mm, Hertz-Mindlin, restitution 0.5, sliding
friction 0.5, rolling friction 0.01, E = 1 MPa, nu = 0.45; periodic along the flow (x) and the span (y);
gravity rotated to tilt the plane. Choices the paper leaves open, made here and recorded in every run:
grain density 2500 kg/m^3 (glass); rolling model `epsd2` (elastic-plastic spring-dashpot: a rolling
stiffness lets a static packing come to rest, where the constant-torque `cdt` model chatters); the base
is one layer of glued grains at random over a flat wall, a recorded choice (`base`): "rsa", random
sequential adsorption stopped at the area coverage `base_coverage` (0.5 by default; 0.3 is rougher,
with more of the wall showing), or "jammed", the same adsorption run to saturation, where no gap is
left for one more grain (coverage about 0.54, the jamming limit 0.547 of random discs on a plane;
`base_coverage` is then unused). Each result records the coverage it got (`base_fraction`).

Protocol: settle at 0 deg, tilt to the kick angle (35 deg, as the paper) to set the layer moving, then
flow at `flow_angle` and save that state. A probe restarts from a flowing state at an angle theta and
runs until the layer is calm or the dwell ends; a layer still decelerating then gets more dwells, up to
`max_dwell`. "Stopped" means: kinetic energy per flowing grain (thermo column kpg; the parts are kef,
translational, and ker, rotational) below `ke_stop` (in m g d) at `calm_checks` consecutive checks
`check_interval` apart. Which energy kpg counts is a recorded choice (`stop_energy`, :data:`STOP_ENERGIES`):
"total", translational plus rotational (the default: a stopped layer's grains have stopped spinning
too), or "translational", the rule of every table shipped before issue 11 (the decks' kpg is
(kef + rot_weight ker) / (N m g d), rot_weight 1 or 0 from :meth:`PlaneSetup.variables`). The stop angle is bracketed by bisection
between an angle that stops and one that flows; each probe starts from the end of the lowest probe that
flowed so far (the saved state before any did), so that, as in the paper's slow descent, the layer
arrives at each angle from a flow just above it rather than from the fast flow at `flow_angle`.

Observation-time convergence (:func:`converged_stop_angle`, the campaigns' default): layers near their
stop creep and stop intermittently, so a bracket found with one dwell depends on the dwell. The
measurement is defined as the bisection repeated with the dwell (and `max_dwell`) doubled, each pass
starting from the previous pass's bracket widened by `margin` on each side (checked, and widened
further where an end turns out wrong), until theta_stop moves by less than the precision, or the dwell
would pass `longest_dwell`. The value is the last pass's; its statistical part is that pass's bracket
half-width (seeds add theirs in :func:`granflow.dem.campaign.summarize`), its systematic part the last
change between passes (`systematic_error`; `converged` says whether it fell below the precision).

The paper's descent (:func:`descend_at_rate`): from the flowing state at `flow_angle`, the angle is
lowered continuously at a rate in deg/s until the layer is calm at `calm_checks` checks in a row; the
layer stopped between the first of those checks and the one before it, a bracket rate * check_interval
wide whose centre is theta_stop. :func:`measure` runs any of the three by name (:data:`PROTOCOLS`).

Thickness: the settled layer (at 0 deg, so normal to the plane and vertical at once) is measured per
1 d x 1 d column of the footprint: `measured_thickness` is the mean column height above the base,
`thickness_std` its spread over the footprint. The model's R counts vertically on the tilted layer:
the tables add R_vertical = measured_thickness / cos(theta_stop) (:func:`granflow.units.vertical_thickness`).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import shutil
import time

import numpy as np

from granflow.dem.deck import base_commands, random_monolayer, saturated_monolayer
from granflow.dem.engine import EngineProfile
from granflow.dem.errors import ConfigError, OutputError
from granflow.dem.files import write_json
from granflow.dem.material import GrainMaterial, check_coverage, check_seed, require_positive
from granflow.dem.templates import DeckTemplate, engine_seeds
from granflow.dem.parsers import parse_dump
from granflow.units import vertical_thickness

#: Thermo lines written per stop check (the log samples the kinetic energy four times per check).
THERMO_PER_CHECK = 4

#: The glued bases a plane can have (see the module's docstring).
BASES = ("rsa", "jammed")

#: What the kinetic energy of "stopped" counts (see the module's docstring); the first is the default.
STOP_ENERGIES = ("total", "translational")
#: Weight of the rotational part in the decks' kpg, per :data:`STOP_ENERGIES` value.
ROTATIONAL_WEIGHT = {"total": 1, "translational": 0}


def check_stop_energy(stop_energy):
    """Raise ConfigError unless `stop_energy` is one of :data:`STOP_ENERGIES`."""
    if stop_energy not in STOP_ENERGIES:
        raise ConfigError(f"stop_energy = {stop_energy!r} must be one of {STOP_ENERGIES}")


@dataclasses.dataclass(frozen=True)
class PlaneSetup(GrainMaterial):
    """One inclined-plane system and its protocol. Lengths in grain diameters, times in seconds."""

    thickness: float = 5.0  # nominal R: layers' worth of grains poured [d]
    length: float = 20.0  # footprint along the flow [d]; the paper used 100
    width: float = 10.0  # footprint across [d]; the paper used 20
    seed: int = 1
    base_coverage: float = 0.5  # area fraction of the glued random monolayer (base "rsa")
    base: str = "rsa"  # "rsa": adsorption stopped at base_coverage; "jammed": run to saturation (~0.54)
    packing: float = 0.58  # volume fraction used to turn R into a number of grains
    settle_time: float = 0.3
    kick_angle: float = 35.0  # [deg]
    kick_time: float = 0.1
    flow_angle: float = 30.0  # [deg], where the flowing state is saved
    flow_time: float = 0.5
    dwell: float = 1.0  # one dwell of a probe [s]
    max_dwell: float = 3.0  # a probe still decelerating gets more dwells, up to this in all [s]
    trend_window: float = 0.2  # windows compared to tell a decelerating flow [s]
    decel_ratio: float = 0.8  # decelerating: mean KE of the last window below this times the one before
    check_interval: float = 0.02  # [s]
    calm_checks: int = 5
    ke_stop: float = 1e-4  # kinetic energy per grain, [m g d]
    stop_energy: str = STOP_ENERGIES[0]  # what ke_stop bounds: "total" (kef + ker) or "translational" (kef)

    def __post_init__(self):
        super().__post_init__()
        require_positive(self, ("thickness", "length", "width", "settle_time", "kick_time", "flow_time", "dwell",
                                "max_dwell", "trend_window", "check_interval", "ke_stop"))
        if self.max_dwell < self.dwell:
            raise ConfigError(f"max_dwell = {self.max_dwell:g} must be >= dwell = {self.dwell:g}")
        if not 0.0 < self.decel_ratio < 1.0:
            raise ConfigError(f"decel_ratio = {self.decel_ratio!r} is outside its allowed range (0, 1)")
        if not 0.0 < self.packing < 0.74:
            raise ConfigError(f"packing = {self.packing!r} is outside its allowed range (0, 0.74)")
        for name in ("kick_angle", "flow_angle"):
            if not 0.0 <= getattr(self, name) < 90.0:
                raise ConfigError(f"{name} = {getattr(self, name)!r} is outside its allowed range [0, 90)")
        check_coverage(self.base_coverage)
        if self.base not in BASES:
            raise ConfigError(f"base = {self.base!r} must be one of {BASES}")
        check_stop_energy(self.stop_energy)
        check_seed(self.seed)
        if not isinstance(self.calm_checks, int) or self.calm_checks < 1:
            raise ConfigError(f"calm_checks = {self.calm_checks!r} must be an integer >= 1")
        if self.length < 3 or self.width < 3:
            raise ConfigError(f"footprint {self.length:g} x {self.width:g} d is too small (each side >= 3 d)")

    @property
    def n_grains(self):
        """Flowing grains poured: R layers at volume fraction `packing` over the footprint."""
        return max(1, round(self.thickness * self.length * self.width * self.packing / (math.pi / 6.0)))

    def variables(self):
        """Deck variables: the material's, the thermo interval, and rot_weight (kpg's rotational weight)."""
        return super().variables() | {"thermo_every": self.steps(self.check_interval) // THERMO_PER_CHECK or 1,
                                      "rot_weight": ROTATIONAL_WEIGHT[self.stop_energy]}

    def base_centres(self):
        """Centres of the glued base grains, (n, 2) in the footprint. [d]"""
        if self.base == "jammed":
            return saturated_monolayer(self.length, self.width, self.seed)
        return random_monolayer(self.length, self.width, self.base_coverage, self.seed)


@dataclasses.dataclass(frozen=True)
class Probe:
    """One probe: the angle, whether the layer stopped, and what it cost."""

    theta: float
    stopped: bool
    simulated_time: float  # [s]
    wall_time: float  # [s]
    ke_final: float  # kinetic energy per grain at the end, [m g d]
    run_dir: str
    end_state: str = ""  # restart file of the final state
    still_decelerating: bool = False  # not stopped, but still slowing down when max_dwell ran out
    dwell: float = 0.0  # the dwell this probe ran with [s]
    reused: bool = False  # read back from an interrupted run of the same measurement, not rerun


class PreparePlane(DeckTemplate):
    """Stage 1: glued base, pour, settle, kick, flow; reads the settled thickness and the flowing state."""

    stage = "prepare"
    end_marker = "GRANFLOW_PREPARED"
    deck = "plane_prepare.in"
    title = "granflow inclined plane: prepare"
    base_layer = True

    def files(self, setup, **context):
        return {"base.in": base_commands(setup.base_centres(), setup.diameter)}

    def variables(self, setup, **context):
        d = setup.diameter
        fill_height = setup.thickness * setup.packing / 0.3 + 2.0  # poured loosely at about 0.3
        lz = (fill_height + 3.0) * d
        return setup.variables() | engine_seeds(setup.seed) | {
            "lx": setup.length * d, "ly": setup.width * d, "lz": lz,
            "fill_z0": 1.2 * d, "fill_z1": lz - 0.6 * d, "n_grains": setup.n_grains,
            "settle_steps": setup.steps(setup.settle_time), "kick_angle": setup.kick_angle,
            "kick_steps": setup.steps(setup.kick_time), "flow_angle": setup.flow_angle,
            "flow_steps": setup.steps(setup.flow_time),
        }

    def read_results(self, setup, run_dir, run, **context):
        settled = parse_dump(run_dir / "settled.dump")
        if not settled:
            raise OutputError("settled.dump has no frame", run_dir)
        flow_block = run.thermo[-1]
        n_base = (run_dir / "base.in").read_text().count("create_atoms")
        heights = column_heights(settled[-1]["columns"], setup)
        return {
            "measured_thickness": float(np.nanmean(heights)),
            "thickness_std": float(np.nanstd(heights)),
            "base": setup.base,
            "base_fraction": n_base * (math.pi / 4.0) / (setup.length * setup.width),
            "n_grains": int(len(settled[-1]["columns"]["id"])),
            "n_base": int(n_base),
            "ke_end_of_flow": float(flow_block["kpg"][-1]),
            "flowing_at_flow_angle": bool(not _calm(flow_block["kpg"], setup)),
            "wall_time": run.wall_time,
            "simulated_time": setup.settle_time + setup.kick_time + setup.flow_time,
            "engine_version": run.version,
            "restart": str((run_dir / "flowing.restart").resolve()),
        }


class ProbePlane(DeckTemplate):
    """Stage 2: one dwell at an angle from a restart, ended early once calm; reads the engine run."""

    stage = "probe"
    end_marker = "GRANFLOW_PROBE"
    deck = "plane_probe.in"
    title = "granflow inclined plane: probe"

    def variables(self, setup, *, theta=20.0, restart_in="flowing.restart", restart_out="end.restart",
                  dwell=None, **context):
        dwell = setup.dwell if dwell is None else dwell
        return setup.variables() | {
            "restart_in": str(restart_in), "restart_out": restart_out, "theta": float(theta),
            "chunk_steps": setup.steps(setup.check_interval),
            "n_chunks": max(setup.calm_checks, math.ceil(dwell / setup.check_interval)),
            "calm_chunks": setup.calm_checks, "ke_stop": setup.ke_stop,
        }

    def params(self, setup, *, theta=20.0, part=1, **context):
        return {"theta": theta, "part": part}


class DescentPlane(DeckTemplate):
    """The paper's descent: from a flowing state, the angle lowered at `rate` [deg/s] until calm or `low`
    [deg]; one thermo block per check, its last line the check (kpg, and th, the angle then)."""

    stage = "descent"
    end_marker = "GRANFLOW_DESCENT"
    deck = "plane_descent.in"
    title = "granflow inclined plane: descent"

    def variables(self, setup, *, rate=1.0, low=15.0, restart_in="flowing.restart", restart_out="end.restart",
                  **context):
        duration = (setup.flow_angle - low) / rate
        return setup.variables() | {
            "restart_in": str(restart_in), "restart_out": restart_out, "theta_start": setup.flow_angle,
            "rate": float(rate), "chunk_steps": setup.steps(setup.check_interval),
            "n_chunks": max(setup.calm_checks, math.ceil(duration / setup.check_interval - 1e-9)),
            "calm_chunks": setup.calm_checks, "ke_stop": setup.ke_stop,
        }

    def params(self, setup, *, rate=1.0, low=15.0, **context):
        return {"rate": rate, "low": low}


PREPARE = PreparePlane()
PROBE = ProbePlane()
DESCENT = DescentPlane()


#: What a prepare's result.json must hold to be read back: every key the protocols read from it.
PREPARED_KEYS = ("restart", "wall_time", "n_grains", "n_base", "measured_thickness", "ke_end_of_flow",
                 "flowing_at_flow_angle", "simulated_time", "engine_version")


def _fresh(run_dir):
    """An empty stage folder: what a stage killed mid-run left there goes first (its record first of
    all, so that a stop mid-removal leaves nothing that reads back)."""
    if run_dir.exists():
        (run_dir / "result.json").unlink(missing_ok=True)
        shutil.rmtree(run_dir)


def _forget_stages(root, keep=()):
    """Remove the record (result.json) of every stage folder under a run's folder `root` but those in
    `keep`: once a stage runs anew, every later one must too, since each started from a state this run
    replaces; removed before that stage runs, so a run stopped at any moment after never reads one back."""
    kept = {pathlib.Path(k).resolve() for k in keep}
    for record in pathlib.Path(root).rglob("result.json"):
        stage = record.parent.name
        if (stage in ("prepare", "descent") or stage.startswith("probe-")) and record.parent.resolve() not in kept:
            record.unlink(missing_ok=True)


def _reused_prepare(setup, run_dir, profile):
    """What a prepare that finished in `run_dir` with these inputs recorded (with `reused` True), if it
    still has its flowing state, else None (see :func:`prepare`)."""
    info = PREPARE.finished(setup, run_dir, profile, required=PREPARED_KEYS)
    restart = run_dir / "flowing.restart"
    if info is not None and restart.is_file():
        return info | {"restart": str(restart.resolve()), "reused": True}
    return None


def prepare(setup, run_dir, profile=None, resume=False):
    """Build, settle, kick and flow the layer; returns a dict with the measured thickness and paths.

    With `resume`, a prepare that finished in `run_dir` with the same set-up and engine line
    (:meth:`DeckTemplate.finished`) and still has its flowing state is read back instead of rerun
    (then `reused` is True); anything else there is cleared and the stage runs.
    """
    run_dir = pathlib.Path(run_dir)
    if resume:
        reused = _reused_prepare(setup, run_dir, profile)
        if reused is not None:
            return reused
        _fresh(run_dir)
    info = PREPARE.execute(setup, run_dir, profile)
    write_json(run_dir / "result.json", info)
    return info


def _calm(kpg_series, setup):
    """True when the last calm_checks samples, one per check_interval, are below ke_stop."""
    samples = np.asarray(kpg_series)[::-1][::THERMO_PER_CHECK][: setup.calm_checks]
    return len(samples) == setup.calm_checks and bool(np.all(samples < setup.ke_stop))


def column_heights(columns, setup):
    """Free-surface height above the base's top in each 1 d x 1 d column of the footprint. [d]

    The surface is the top of the highest grain in the column; the base's top is at one diameter.
    Columns without a grain are NaN.
    """
    d = setup.diameter
    x, y, z = (np.asarray(columns[k], dtype=float) / d for k in ("x", "y", "z"))
    nx, ny = max(1, int(setup.length)), max(1, int(round(setup.width)))
    ix = np.floor(x / setup.length * nx).astype(int)
    iy = np.floor(y / setup.width * ny).astype(int)
    keep = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    top = np.full(nx * ny, np.nan)
    np.fmax.at(top, ix[keep] * ny + iy[keep], z[keep] + 0.5)
    return top - 1.0


def measure_thickness(columns, setup):
    """Settled thickness (measured at 0 deg: normal to the plane, and vertical): mean column height. [d]"""
    return float(np.nanmean(column_heights(columns, setup)))


def _decelerating(ends, setup):
    """True while the chunk-end kinetic energies still fall: last window below decel_ratio of the one before."""
    n = max(2, round(setup.trend_window / setup.check_interval))
    if len(ends) < 2 * n:
        return False
    return float(np.mean(ends[-n:])) < setup.decel_ratio * float(np.mean(ends[-2 * n:-n]))


def _reused_probe(setup, run_dir, theta, restart_in, profile, dwell, restart_out):
    """The Probe a finished probe recorded in `run_dir` with these very inputs, or None (see :func:`probe`)."""
    recorded = PROBE.finished(setup, run_dir, profile, required=tuple(f.name for f in dataclasses.fields(Probe)
                                                                      if f.name != "reused"),
                              theta=theta, restart_in=restart_in, restart_out=restart_out, dwell=dwell, part=1)
    # params.json holds the angle and the starting state, compared there; the deck holds the dwell only
    # as a count of checks, which a slightly shorter dwell can share, so the record's is compared here.
    if recorded is None or float(recorded["dwell"]) != float(dwell):
        return None
    # The end state where this folder holds it now (the record's path may be another checkout's): the
    # last part's restart, in the probe's folder or its last extension-<n>.
    recorded_end = pathlib.Path(recorded["end_state"])
    part = recorded_end.parent.name if recorded_end.parent.name.startswith("extension-") else ""
    end_state = run_dir.resolve() / part / recorded_end.name
    if not recorded["stopped"] and not end_state.is_file():
        return None  # a flowing probe's end is where the next probes start
    fields = {f.name for f in dataclasses.fields(Probe)}
    return Probe(**{k: v for k, v in recorded.items() if k in fields} | {
        "run_dir": str(run_dir), "end_state": str(end_state), "reused": True})


def probe(setup, run_dir, theta, restart_in, profile=None, dwell=None, restart_out="end.restart", resume=False):
    """Restart from a flowing state at angle theta; run until calm, or until the dwell ends with the
    flow no longer decelerating (a layer still slowing down at the end of a dwell gets another dwell,
    up to `max_dwell` in all, and is called flowing only if it has not stopped by then).

    With `resume`, a probe that finished in `run_dir` from the same state with the same set-up, angle,
    dwell and engine line is read back instead of rerun (its Probe has `reused` True); anything else
    there (a probe killed mid-dwell) is cleared and the probe runs.
    """
    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    dwell = setup.dwell if dwell is None else dwell
    if resume:
        reused = _reused_probe(setup, run_dir, theta, restart_in, profile, dwell, restart_out)
        if reused is not None:
            return reused
        _fresh(run_dir)
    ends, steps, wall, part, start = np.array([]), 0, 0.0, 0, str(restart_in)
    while True:
        part += 1
        folder = run_dir if part == 1 else run_dir / f"extension-{part - 1}"
        run = PROBE.execute(setup, folder, profile, theta=theta, restart_in=start, restart_out=restart_out,
                            dwell=dwell, part=part)
        ends = np.concatenate([ends, [block["kpg"][-1] for block in run.thermo]])
        steps += sum(int(block["Step"][-1] - block["Step"][0]) for block in run.thermo)
        wall += run.wall_time
        stopped = len(ends) >= setup.calm_checks and bool(np.all(ends[-setup.calm_checks:] < setup.ke_stop))
        if stopped or not _decelerating(ends, setup) or steps * setup.dt + dwell > setup.max_dwell + 1e-9:
            break
        start = str((folder / restart_out).resolve())
    end_state = str((folder / restart_out).resolve())
    result = Probe(theta=float(theta), stopped=stopped, simulated_time=steps * setup.dt, wall_time=wall,
                   ke_final=float(ends[-1]), run_dir=str(run_dir), end_state=end_state,
                   still_decelerating=bool(not stopped and _decelerating(ends, setup)), dwell=float(dwell))
    write_json(run_dir / "result.json", dataclasses.asdict(result))
    return result


#: Finest bisection bracket accepted: below it the bracket would chase rounding, not physics. [deg]
MIN_PRECISION = 1e-3

#: The stop-angle measurements a campaign can run (see the module's docstring); the first is the default.
PROTOCOLS = ("converged", "bisection", "descent")

#: Longest dwell a converging measurement doubles up to, by default. [s]
LONGEST_DWELL = 4.0

#: Fastest descent accepted. [deg/s]
MAX_RATE = 100.0


def _finite_number(name, value, unit):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{name} = {value!r} must be a finite number{unit}")


def check_low(low, flow_angle):
    """Raise ConfigError unless `low` is an angle in [0, flow_angle). [deg]"""
    _finite_number("low", low, " of degrees")
    if not 0.0 <= low < flow_angle:
        raise ConfigError(f"low = {low!r} is outside its allowed range [0, flow_angle = {flow_angle:g}) deg")


def check_bisection(low, precision, flow_angle):
    """Raise ConfigError unless `low` and `precision` make a bisection that starts and ends."""
    _finite_number("low", low, " of degrees")
    _finite_number("precision", precision, " of degrees")
    if not MIN_PRECISION <= precision < 90.0:
        raise ConfigError(f"precision = {precision!r} is outside its allowed range [{MIN_PRECISION:g}, 90) deg")
    check_low(low, flow_angle)


def check_convergence(longest_dwell, margin, dwell):
    """Raise ConfigError unless `longest_dwell` (>= dwell) and `margin` (> 0, or None) are usable. [s, deg]"""
    for name, value in (("longest_dwell", longest_dwell), ("margin", margin)):
        if value is None and name == "margin":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ConfigError(f"{name} = {value!r} must be a positive number")
    if longest_dwell < dwell:
        raise ConfigError(f"longest_dwell = {longest_dwell:g} s must be >= dwell = {dwell:g} s")


def check_rate(rate):
    """Raise ConfigError unless `rate` is a usable descent rate: finite, in (0, MAX_RATE]. [deg/s]"""
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) \
            or not 0 < rate <= MAX_RATE:
        raise ConfigError(f"rate = {rate!r} is outside its allowed range (0, {MAX_RATE:g}] deg/s")


def check_protocol(protocol):
    """Raise ConfigError unless `protocol` is one of :data:`PROTOCOLS`."""
    if protocol not in PROTOCOLS:
        raise ConfigError(f"protocol = {protocol!r} must be one of {PROTOCOLS}")


#: The campaign options that only some protocols use: name -> the protocols that use it.
PROTOCOL_OPTIONS = {"rate": ("descent",), "longest_dwell": ("converged",), "precision": ("converged", "bisection")}


def check_protocol_options(protocol, given, spell=lambda name: name):
    """Raise ConfigError if `given` (the option names a user set) holds one that `protocol` does not use:
    the run would not be what was asked. `spell` names an option as the user wrote it (``--rate``)."""
    check_protocol(protocol)
    for name, used_by in PROTOCOL_OPTIONS.items():
        if name in given and protocol not in used_by:
            raise ConfigError(f"{spell(name)} applies to {spell('protocol')} {' or '.join(used_by)}, not {protocol}")


class _Chain:
    """Whether a resumed run still reads its stages back. Each stage starts from the state of one before
    it, so once a stage runs anew (it had not finished, or its inputs changed) every later one runs anew
    too, in a cleared folder, even where an earlier run's record would seem to match."""

    def __init__(self, resume=False, prepare_reused=False, root=None):
        self.resume, self.read_back = bool(resume), bool(resume and prepare_reused)
        self.root = None if root is None else pathlib.Path(root)
        self.kept = [self.root / "prepare"] if self.root is not None else []  # the stages read back so far

    def stop_reading(self):
        """From the current stage on, every stage runs anew: the later records of the run before go now."""
        self.read_back = False
        if self.root is not None:
            _forget_stages(self.root, self.kept)


class _Prober:
    """Probes of one bisection pass: each starts from the flowing state closest above its angle (the
    end of the lowest probe of the pass that flowed; the saved state at flow_angle before any did), as a
    descent would, without the steps. Calling it with an angle runs a probe and says whether it stopped.
    `chain` (:class:`_Chain`, shared by a run's passes) says whether it may be read back."""

    def __init__(self, setup, folder, profile, restart, log, probes, chain=None):
        self.setup, self.folder, self.profile, self.restart, self.log = setup, folder, profile, restart, log
        self.probes, self.chain = probes, chain or _Chain()

    def __call__(self, theta):
        folder = self.folder / f"probe-{len(self.probes) + 1:02d}-{theta:07.3f}"
        p = None
        if self.chain.read_back:
            p = _reused_probe(self.setup, folder, theta, self.restart, self.profile, self.setup.dwell, "end.restart")
            if p is None:
                self.chain.stop_reading()
            else:
                self.chain.kept.append(folder)
        if p is None:
            if self.chain.resume:
                _fresh(folder)  # an earlier run's probe here started from another state
            p = probe(self.setup, folder, theta, self.restart, self.profile)
        if not p.stopped and theta < self.setup.flow_angle:
            self.restart = p.end_state
        self.probes.append(p)
        self.log(f"probe {theta:.3f} deg (dwell {self.setup.dwell:g} s): {'stopped' if p.stopped else 'flowing'} "
                 f"(KE/grain {p.ke_final:.3g} m g d, {p.simulated_time:.2f} s simulated"
                 f"{'; read back from the interrupted run' if p.reused else ''})")
        return p.stopped


def _bisect(run_probe, lo, hi, precision):
    """Halve [lo (stops), hi (flows)] until it is at most `precision` wide; returns the bracket. [deg]"""
    while hi - lo > precision:
        mid = 0.5 * (lo + hi)
        if run_probe(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


def _rebracket(run_probe, lo, hi, margin, low, flow_angle, run_dir=None):
    """A bracket for the next pass from the last one's [lo, hi]: [lo - margin, hi + margin], each end
    checked and moved out, by a step that doubles, while it is on the wrong side. [deg]

    The high end is probed first, so that the low end's probe starts from a flow just above it. A high
    end that stops is a valid low end: the bracket moves up from it (the flow angle counts as flowing,
    :func:`prepare` checked it). Otherwise the low end is probed and moved down while it flows, down to
    `low`; a layer still flowing at `low` is a ConfigError.
    """
    new_lo, step, b = None, margin, min(flow_angle, hi + margin)
    while b < flow_angle and run_probe(b):  # stops at the high end: a valid low end, move up
        new_lo, step = b, 2.0 * step
        b = min(flow_angle, b + step)
    if new_lo is not None:
        return new_lo, b
    step, a = margin, max(low, lo - margin)
    while not run_probe(a):  # flows at the low end: a valid high end, move down
        if a <= low:
            raise ConfigError(f"the layer still flows at low = {low:g} deg; lower it", run_dir)
        b, step = a, 2.0 * step
        a = max(low, a - step)
    return a, b


def _converge(pass_prober, dwell, *, low, flow_angle, precision, longest_dwell, margin, log, run_dir=None):
    """The observation-time loop of :func:`converged_stop_angle`, free of the engine.

    `pass_prober(dwell, factor)` returns the probe function of one pass (angle -> stopped?) at that
    dwell (`factor` = dwell over the first pass's). The first pass brackets [low, flow_angle] (checking
    `low` first), each later one the last bracket by :func:`_rebracket`; the dwell doubles until
    theta_stop moves by less than `precision` or the next dwell would pass `longest_dwell`.

    Returns
    -------
    dict
        bracket_low, bracket_high (the last pass's), passes (per pass: dwell, factor, theta_stop, bracket),
        converged, systematic_error (the last change; None after a single pass), dwell_final. [deg, s]
    """
    passes, factor, lo, hi, change = [], 1.0, None, None, None
    while True:
        run_probe = pass_prober(dwell, factor)
        if lo is None:
            lo, hi = float(low), float(flow_angle)
            if not run_probe(lo):
                raise ConfigError(f"the layer still flows at low = {lo:g} deg; lower it", run_dir)
        else:
            lo, hi = _rebracket(run_probe, lo, hi, margin, float(low), float(flow_angle), run_dir)
        lo, hi = _bisect(run_probe, lo, hi, precision)
        passes.append({"dwell": dwell, "factor": factor, "theta_stop": 0.5 * (lo + hi),
                       "bracket_low": lo, "bracket_high": hi})
        log(f"dwell {dwell:g} s: theta_stop in [{lo:.3f}, {hi:.3f}]")
        if len(passes) > 1:
            change = abs(passes[-1]["theta_stop"] - passes[-2]["theta_stop"])
        if (change is not None and change < precision) or 2.0 * dwell > longest_dwell * (1.0 + 1e-9):
            break
        dwell, factor = 2.0 * dwell, 2.0 * factor
    return {"bracket_low": lo, "bracket_high": hi, "passes": passes,
            "converged": change is not None and change < precision, "systematic_error": change,
            "dwell_final": dwell}


def _prepared(setup, run_dir, profile, log, resume=False):
    if resume and _reused_prepare(setup, run_dir / "prepare", profile) is None:
        _forget_stages(run_dir)  # every stage after it started from the state a new prepare replaces
    prep = prepare(setup, run_dir / "prepare", profile, resume=resume)
    log(f"prepared R={prep['measured_thickness']:.2f} d ({prep['n_grains']} grains), "
        f"KE/grain at {setup.flow_angle:g} deg = {prep['ke_end_of_flow']:.3g} m g d"
        f"{'; read back from the interrupted run' if prep.get('reused') else ''}")
    if not prep["flowing_at_flow_angle"]:
        raise ConfigError(f"the layer stopped at flow_angle = {setup.flow_angle:g} deg; raise it", run_dir)
    return prep


def _result(setup, prep, probes, lo, hi, precision, start, protocol="bisection"):
    """The record every protocol writes: theta_stop the bracket's centre, statistical_error its
    half-width, systematic_error None (unknown: a protocol that measures it sets it). wall_time counts
    the stages read back from an interrupted run at their recorded cost (`resumed_stages` of them)."""
    theta = 0.5 * (lo + hi)
    reused = [p for p in probes if p.reused]
    reused_wall = (prep["wall_time"] if prep.get("reused") else 0.0) + sum(p.wall_time for p in reused)
    return {
        "protocol": protocol,
        "theta_stop": theta,
        "bracket_low": lo,
        "bracket_high": hi,
        "statistical_error": 0.5 * (hi - lo),
        "systematic_error": None,
        "converged": None,
        "measured_thickness": prep["measured_thickness"],
        "thickness_std": prep.get("thickness_std"),
        "R_vertical": vertical_thickness(prep["measured_thickness"], theta),
        "base": prep.get("base", setup.base),
        "base_fraction": prep.get("base_fraction"),
        "n_grains": prep["n_grains"],
        "n_base": prep["n_base"],
        "probes": [dataclasses.asdict(p) for p in probes],
        "probe_angles": [p.theta for p in probes],
        "simulated_time_probes": sum(p.simulated_time for p in probes),
        "simulated_time_prepare": prep["simulated_time"],
        "wall_time": time.perf_counter() - start + reused_wall,
        "resumed_stages": int(bool(prep.get("reused"))) + len(reused),
        "engine_version": prep["engine_version"],
        "setup": setup.to_dict(),
        "precision": precision,
    }


def find_stop_angle(setup, run_dir, profile=None, *, low=15.0, precision=0.25, log=None, resume=False):
    """Bracket theta_stop by bisection on probes restarted from one flowing state, at one dwell.

    Parameters
    ----------
    setup : PlaneSetup
    run_dir : path
        Holds prepare/ and one folder per probe.
    low : float
        An angle at which the layer is expected to stop; checked by a first probe. [deg]
    precision : float
        Width of the final bracket. [deg]
    log : callable, optional
        Receives one line per stage (angle, outcome, kinetic energy).
    resume : bool
        Read back the stages an interrupted run of this same measurement finished in `run_dir`
        (:func:`prepare`, :func:`probe`): the bisection takes the same path, so it goes on from the
        first stage that did not finish; from there on every stage runs anew (each starts from the
        state of one before it). Default False: every stage runs.

    Returns
    -------
    dict
        protocol "bisection", theta_stop (bracket centre), bracket [last stopped, first flowing],
        statistical_error (its half-width), systematic_error None (not measured), the probes, the
        measured thickness (mean, spread over the footprint, and R_vertical at theta_stop), the base,
        wall and simulated times, the engine version.
    """
    check_bisection(low, precision, setup.flow_angle)
    log = log or (lambda line: None)
    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    start = time.perf_counter()
    prep = _prepared(setup, run_dir, profile, log, resume)
    probes = []
    run_probe = _Prober(setup, run_dir, profile, prep["restart"], log, probes,
                        _Chain(resume, prep.get("reused"), root=run_dir))
    lo, hi = float(low), float(setup.flow_angle)
    if not run_probe(lo):
        raise ConfigError(f"the layer still flows at low = {lo:g} deg; lower it", run_dir)
    lo, hi = _bisect(run_probe, lo, hi, precision)
    result = _result(setup, prep, probes, lo, hi, precision, start)
    write_json(run_dir / "stop_angle.json", result)
    return result


def converged_stop_angle(setup, run_dir, profile=None, *, low=15.0, precision=0.25, longest_dwell=LONGEST_DWELL,
                         margin=None, log=None, resume=False):
    """theta_stop as the limit in observation time: bisections with the dwell doubled until it holds.

    The first pass is :func:`find_stop_angle`'s bisection at `setup.dwell`. Each later pass doubles
    the dwell and `max_dwell`, restarts from the same prepared flowing state, and starts from the last
    bracket widened by `margin` on each side (checked and widened further where wrong) instead of from
    [low, flow_angle]. It ends when theta_stop moved by less than `precision` between two passes
    (converged), or when the next dwell would pass `longest_dwell` (not converged).

    Parameters
    ----------
    setup : PlaneSetup
        Its dwell is the first pass's. [s]
    run_dir : path
        Holds prepare/, the first pass's probes, and dwell-<s>/ per later pass.
    low, precision : float
        As :func:`find_stop_angle`. [deg]
    longest_dwell : float
        The longest dwell a pass may have. [s]
    margin : float, optional
        Widening of the last bracket on each side; default: `precision`. [deg]
    log : callable, optional
    resume : bool
        As :func:`find_stop_angle`: every pass's finished probes are read back.

    Returns
    -------
    dict
        As :func:`find_stop_angle`, for the last pass, plus protocol "converged", `passes` (per pass:
        dwell, max_dwell, theta_stop, bracket, number of probes, simulated time), `theta_by_dwell`,
        `converged`, `systematic_error` (the last change of theta_stop between passes; None after a
        single pass, i.e. longest_dwell < 2 dwell), `dwell_final`, `longest_dwell`, `margin`;
        `simulated_time_probes` and `probes` cover every pass.

    Notes
    -----
    The statistical part (the last bracket's half-width) is what the bisection leaves; the systematic
    part is what the observation time still moves: the last change. If theta_stop drifts with the
    dwell like a creep law (steadily with log dwell) the change does not fall below the precision and
    `converged` is False: the value is then the last pass's, with the last change as its systematic
    error, not a limit.
    """
    check_bisection(low, precision, setup.flow_angle)
    check_convergence(longest_dwell, margin, setup.dwell)
    margin = precision if margin is None else float(margin)
    log = log or (lambda line: None)
    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    start = time.perf_counter()
    prep = _prepared(setup, run_dir, profile, log, resume)
    per_pass, chain = [], _Chain(resume, prep.get("reused"), root=run_dir)

    def pass_prober(dwell, factor):
        pass_setup = dataclasses.replace(setup, dwell=dwell, max_dwell=setup.max_dwell * factor)
        folder = run_dir if not per_pass else run_dir / f"dwell-{dwell:g}"
        per_pass.append(_Prober(pass_setup, folder, profile, prep["restart"], log, [], chain))
        return per_pass[-1]

    outcome = _converge(pass_prober, setup.dwell, low=low, flow_angle=setup.flow_angle, precision=precision,
                        longest_dwell=longest_dwell, margin=margin, log=log, run_dir=run_dir)
    for record, prober in zip(outcome["passes"], per_pass):
        record.update({"max_dwell": prober.setup.max_dwell, "n_probes": len(prober.probes),
                       "simulated_time": sum(p.simulated_time for p in prober.probes)})
    all_probes = [p for prober in per_pass for p in prober.probes]
    result = _result(setup, prep, all_probes, outcome["bracket_low"], outcome["bracket_high"], precision, start,
                     protocol="converged")
    result.update({
        "passes": outcome["passes"], "converged": bool(outcome["converged"]),
        "theta_by_dwell": {f"{p['dwell']:g}": p["theta_stop"] for p in outcome["passes"]},
        "systematic_error": outcome["systematic_error"], "dwell_final": outcome["dwell_final"],
        "longest_dwell": float(longest_dwell), "margin": margin,
    })
    write_json(run_dir / "stop_angle.json", result)
    return result


def descent_stop(theta, ke, ke_stop, calm_checks, start_angle):
    """Where a descent stopped, from its checks: the bracket [angle at the first of the final
    `calm_checks` calm checks, angle at the check before it] (the flowing start angle if the first check
    was already calm), or None when the descent did not end calm. [deg]

    Parameters
    ----------
    theta, ke : array-like
        Angle [deg] and kinetic energy per grain [m g d] at each check, in order.
    """
    theta, ke = np.asarray(theta, dtype=float), np.asarray(ke, dtype=float)
    n = calm_checks
    if len(ke) < n or not np.all(ke[-n:] < ke_stop):
        return None
    calm = ke < ke_stop
    first = len(ke) - n
    while first > 0 and calm[first - 1]:  # the calm run that ended the descent may be longer than n
        first -= 1
    above = float(theta[first - 1]) if first > 0 else float(start_angle)
    return float(theta[first]), above


def descend_at_rate(setup, run_dir, profile=None, *, rate=1.0, low=15.0, log=None, resume=False):
    """The paper's protocol: from the flowing state at `flow_angle`, lower the angle at `rate` until
    the layer is calm.

    The deck checks the kinetic energy every `check_interval` (as a probe does) and ends at the
    `calm_checks`-th calm check in a row, or when the angle reaches `low`.

    Parameters
    ----------
    setup : PlaneSetup
    run_dir : path
        Holds prepare/ and descent/.
    rate : float
        How fast the angle falls. [deg/s]
    low : float
        The descent gives up here: a layer still flowing at `low` is a ConfigError (lower it). [deg]
    log : callable, optional
    resume : bool
        Read back a prepare an interrupted run finished (:func:`prepare`); the descent itself, one
        engine run, is rerun.

    Returns
    -------
    dict
        As :func:`find_stop_angle`'s, with protocol "descent" and `rate`: the bracket is
        [angle at the first check of the calm run that ended the descent, angle at the check before it]
        (:func:`descent_stop`), theta_stop its centre, statistical_error its half-width
        (rate * check_interval / 2), precision its width; systematic_error None (the rate's lag is what
        a second, slower descent measures); the angle and kinetic energy per check (`descent_theta`,
        `descent_ke`, with the translational and rotational parts `descent_kef`, `descent_ker` when the
        log has them).
    """
    check_low(low, setup.flow_angle)
    check_rate(rate)
    log = log or (lambda line: None)
    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    start = time.perf_counter()
    prep = _prepared(setup, run_dir, profile, log, resume)
    if resume:
        _fresh(run_dir / "descent")
    run = DESCENT.execute(setup, run_dir / "descent", profile, rate=rate, low=low, restart_in=prep["restart"])
    last = {name: np.array([block[name][-1] for block in run.thermo]) for name in ("kpg", "th", "kef", "ker")
            if all(name in block for block in run.thermo)}
    steps = sum(int(block["Step"][-1] - block["Step"][0]) for block in run.thermo)
    found = descent_stop(last["th"], last["kpg"], setup.ke_stop, setup.calm_checks, setup.flow_angle)
    if found is None:
        raise ConfigError(f"the layer still flows at low = {low:g} deg after a descent at {rate:g} deg/s; "
                          "lower it", run_dir)
    lo, hi = found
    result = _result(setup, prep, [], lo, hi, hi - lo, start, protocol="descent")
    result.update({
        "rate": float(rate), "low": float(low), "simulated_time_probes": steps * setup.dt,
        "descent_theta": last["th"].tolist(), "descent_ke": last["kpg"].tolist(),
    } | {f"descent_{name}": last[name].tolist() for name in ("kef", "ker") if name in last})
    log(f"descent at {rate:g} deg/s: calm at {result['theta_stop']:.3f} deg ({steps * setup.dt:.2f} s simulated)")
    write_json(run_dir / "stop_angle.json", result)
    return result


def measure(setup, run_dir, profile=None, *, protocol=PROTOCOLS[0], low=15.0, precision=0.25,
            longest_dwell=LONGEST_DWELL, rate=1.0, log=None, resume=False):
    """One stop-angle measurement by name: "converged" (:func:`converged_stop_angle`), "bisection"
    (:func:`find_stop_angle`) or "descent" (:func:`descend_at_rate`); the options a protocol does not
    use are ignored (`precision` by the descent, whose bracket is set by its rate). `resume` reads back
    the stages an interrupted run of the same measurement finished in `run_dir`."""
    check_protocol(protocol)
    if protocol == "converged":
        return converged_stop_angle(setup, run_dir, profile, low=low, precision=precision,
                                    longest_dwell=longest_dwell, log=log, resume=resume)
    if protocol == "bisection":
        return find_stop_angle(setup, run_dir, profile, low=low, precision=precision, log=log, resume=resume)
    return descend_at_rate(setup, run_dir, profile, rate=rate, low=low, log=log, resume=resume)


def descend(setup, run_dir, profile=None, *, step=0.25, low=15.0, log=None):
    """The paper's protocol: from the flowing state, lower the angle by `step` per dwell until it stops.

    Each dwell continues from the end of the previous one. Returns the bracket and the simulated time.
    """
    log = log or (lambda line: None)
    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    prep = prepare(setup, run_dir / "prepare", profile)
    restart, theta, probes = prep["restart"], setup.flow_angle, []
    while theta >= low:
        folder = run_dir / f"step-{len(probes) + 1:02d}-{theta:07.3f}"
        p = probe(setup, folder, theta, restart, profile)
        probes.append(p)
        log(f"descent {theta:.3f} deg: {'stopped' if p.stopped else 'flowing'}")
        if p.stopped:
            break
        restart = p.end_state
        theta -= step
    stopped = probes[-1].stopped
    return {
        "theta_stop": theta + 0.5 * step if stopped else math.nan,
        "bracket_low": theta if stopped else math.nan,
        "bracket_high": theta + step if stopped else math.nan,
        "simulated_time_probes": sum(p.simulated_time for p in probes),
        "probes": [dataclasses.asdict(p) for p in probes],
    }
