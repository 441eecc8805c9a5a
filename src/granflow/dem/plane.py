"""The paper's inclined-plane set-up, and a stop-angle measurement from restarts.

Set-up (Supplementary Materials): identical spheres, d = 1 mm, Hertz-Mindlin, restitution 0.5, sliding
friction 0.5, rolling friction 0.01, E = 1 MPa, nu = 0.45; periodic along the flow (x) and the span (y);
gravity rotated to tilt the plane. Choices the paper leaves open, made here and recorded in every run:
grain density 2500 kg/m^3 (glass); rolling model `epsd2` (elastic-plastic spring-dashpot: a rolling
stiffness lets a static packing come to rest, where the constant-torque `cdt` model chatters); the base
is one layer of glued grains at random (random sequential adsorption) with area coverage
`base_coverage`, over a flat wall.

Protocol: settle at 0 deg, tilt to the kick angle (35 deg, as the paper) to set the layer moving, then
flow at `flow_angle` and save that state. A probe restarts from a flowing state at an angle theta and
runs until the layer is calm or the dwell ends; a layer still decelerating then gets more dwells, up to
`max_dwell`. "Stopped" means: kinetic energy per flowing grain below `ke_stop` (in m g d) at
`calm_checks` consecutive checks `check_interval` apart. The stop angle is bracketed by bisection
between an angle that stops and one that flows; each probe starts from the end of the lowest probe that
flowed so far (the saved state before any did), so that, as in the paper's slow descent, the layer
arrives at each angle from a flow just above it rather than from the fast flow at `flow_angle`.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time

import numpy as np

from granflow.dem.analysis import column_tops
from granflow.dem.engine import EngineProfile
from granflow.dem.errors import ConfigError, OutputError
from granflow.dem.files import write_json
from granflow.dem.material import GrainMaterial, check_coverage, check_seed, require_positive
from granflow.dem.templates import DeckTemplate, engine_seeds
from granflow.dem.parsers import parse_dump

#: Thermo lines written per stop check (the log samples the kinetic energy four times per check).
THERMO_PER_CHECK = 4


@dataclasses.dataclass(frozen=True)
class PlaneSetup(GrainMaterial):
    """One inclined-plane system and its protocol. Lengths in grain diameters, times in seconds."""

    thickness: float = 5.0  # nominal R: layers' worth of grains poured [d]
    length: float = 20.0  # footprint along the flow [d]; the paper used 100
    width: float = 10.0  # footprint across [d]; the paper used 20
    seed: int = 1
    base_coverage: float = 0.5  # area fraction of the glued random monolayer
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
        return super().variables() | {"thermo_every": self.steps(self.check_interval) // THERMO_PER_CHECK or 1}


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


class PreparePlane(DeckTemplate):
    """Stage 1: glued base, pour, settle, kick, flow; reads the settled thickness and the flowing state."""

    stage = "prepare"
    deck = "plane_prepare.in"
    title = "granflow inclined plane: prepare"
    base_layer = True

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
        return {
            "measured_thickness": measure_thickness(settled[-1]["columns"], setup),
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


PREPARE = PreparePlane()
PROBE = ProbePlane()


def prepare(setup, run_dir, profile=None):
    """Build, settle, kick and flow the layer; returns a dict with the measured thickness and paths."""
    run_dir = pathlib.Path(run_dir)
    info = PREPARE.execute(setup, run_dir, profile)
    write_json(run_dir / "result.json", info)
    return info


def _calm(kpg_series, setup):
    """True when the last calm_checks samples, one per check_interval, are below ke_stop."""
    samples = np.asarray(kpg_series)[::-1][::THERMO_PER_CHECK][: setup.calm_checks]
    return len(samples) == setup.calm_checks and bool(np.all(samples < setup.ke_stop))


def measure_thickness(columns, setup):
    """Settled thickness counted vertically: mean free-surface height above the base's top. [d]

    The surface is the top of the highest grain in each 1 d x 1 d column of the footprint; the base's
    top is at one diameter.
    """
    d = setup.diameter
    x, y, z = (np.asarray(columns[k]) / d for k in ("x", "y", "z"))
    edges = np.linspace(0.0, setup.length, max(1, int(setup.length)) + 1)
    return float(np.nanmean(column_tops(x, y, z, edges, setup.width)) - 1.0)


def _decelerating(ends, setup):
    """True while the chunk-end kinetic energies still fall: last window below decel_ratio of the one before."""
    n = max(2, round(setup.trend_window / setup.check_interval))
    if len(ends) < 2 * n:
        return False
    return float(np.mean(ends[-n:])) < setup.decel_ratio * float(np.mean(ends[-2 * n:-n]))


def probe(setup, run_dir, theta, restart_in, profile=None, dwell=None, restart_out="end.restart"):
    """Restart from a flowing state at angle theta; run until calm, or until the dwell ends with the
    flow no longer decelerating (a layer still slowing down at the end of a dwell gets another dwell,
    up to `max_dwell` in all, and is called flowing only if it has not stopped by then)."""
    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    dwell = setup.dwell if dwell is None else dwell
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
                   still_decelerating=bool(not stopped and _decelerating(ends, setup)))
    write_json(run_dir / "result.json", dataclasses.asdict(result))
    return result


#: Finest bisection bracket accepted: below it the bracket would chase rounding, not physics. [deg]
MIN_PRECISION = 1e-3


def check_bisection(low, precision, flow_angle):
    """Raise ConfigError unless `low` and `precision` make a bisection that starts and ends."""
    for name, value in (("low", low), ("precision", precision)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{name} = {value!r} must be a finite number of degrees")
    if not MIN_PRECISION <= precision < 90.0:
        raise ConfigError(f"precision = {precision!r} is outside its allowed range [{MIN_PRECISION:g}, 90) deg")
    if not 0.0 <= low < flow_angle:
        raise ConfigError(f"low = {low!r} is outside its allowed range [0, flow_angle = {flow_angle:g}) deg")


def find_stop_angle(setup, run_dir, profile=None, *, low=15.0, precision=0.25, log=None):
    """Bracket theta_stop by bisection on probes restarted from one flowing state.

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

    Returns
    -------
    dict
        theta_stop (bracket centre), bracket [last stopped, first flowing], the probes, the measured
        thickness, wall and simulated times, the engine version.
    """
    check_bisection(low, precision, setup.flow_angle)
    log = log or (lambda line: None)
    profile = profile or EngineProfile()
    run_dir = pathlib.Path(run_dir)
    start = time.perf_counter()
    prep = prepare(setup, run_dir / "prepare", profile)
    log(f"prepared R={prep['measured_thickness']:.2f} d ({prep['n_grains']} grains), "
        f"KE/grain at {setup.flow_angle:g} deg = {prep['ke_end_of_flow']:.3g} m g d")
    if not prep["flowing_at_flow_angle"]:
        raise ConfigError(f"the layer stopped at flow_angle = {setup.flow_angle:g} deg; raise it", run_dir)
    probes = []
    state = {"restart": prep["restart"]}

    def run_probe(theta):
        # Each probe starts from the flowing state closest above it: the end of the lowest probe that
        # flowed (the saved state at flow_angle before any did), as a descent would, without the steps.
        p = probe(setup, run_dir / f"probe-{len(probes) + 1:02d}-{theta:07.3f}", theta, state["restart"], profile)
        if not p.stopped and theta < setup.flow_angle:
            state["restart"] = p.end_state
        probes.append(p)
        log(f"probe {theta:.3f} deg: {'stopped' if p.stopped else 'flowing'} "
            f"(KE/grain {p.ke_final:.3g} m g d, {p.simulated_time:.2f} s simulated)")
        return p.stopped

    lo, hi = float(low), float(setup.flow_angle)
    if not run_probe(lo):
        raise ConfigError(f"the layer still flows at low = {lo:g} deg; lower it", run_dir)
    while hi - lo > precision:
        mid = 0.5 * (lo + hi)
        if run_probe(mid):
            lo = mid
        else:
            hi = mid
    spread = [p.theta for p in probes]
    result = {
        "theta_stop": 0.5 * (lo + hi),
        "bracket_low": lo,
        "bracket_high": hi,
        "measured_thickness": prep["measured_thickness"],
        "n_grains": prep["n_grains"],
        "n_base": prep["n_base"],
        "probes": [dataclasses.asdict(p) for p in probes],
        "probe_angles": spread,
        "simulated_time_probes": sum(p.simulated_time for p in probes),
        "simulated_time_prepare": prep["simulated_time"],
        "wall_time": time.perf_counter() - start,
        "engine_version": prep["engine_version"],
        "setup": setup.to_dict(),
        "precision": precision,
    }
    write_json(run_dir / "stop_angle.json", result)
    return result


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
