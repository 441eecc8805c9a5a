"""A study of one's own grains: one TOML file, from grain properties to their phase diagram.

The file (read with the standard library's tomllib) names the material, the set-ups to run, the
protocol, the engine and the executor, and the output folder; :func:`load` checks every key and
value and refuses a malformed file with its line and key. :func:`run_study` runs the campaigns
(:class:`~granflow.dem.campaign.Campaign`, :class:`~granflow.dem.campaign.HeapCampaign`: resumable,
progress shown), then :func:`analyse` determines mu_eff from the material's own stop angles
(:mod:`granflow.friction`), fits xi and D at it and writes the phase diagram, the angle table and the
report into the study folder. :func:`plan` gives the cost before anything runs.

Sections and keys (all but ``[plane]`` optional)::

    [study]     name, out (folder, relative to the study file; default: the file's folder)
    [material]  diameter [m], density [kg/m^3], youngs [Pa], poisson, restitution, friction, rolling,
                rolling_model, gravity [m/s^2], dt [s]          (defaults: the paper's grains)
    [plane]     R (list, d), seeds, length, width [d], base_coverage, dwell, max_dwell [s], ke_stop,
                flow_angle, low, precision [deg]
    [heap]      rates (list, grains/s), lengths (list, d), seeds, geometry ("box" or "wedge"), width,
                flow_time, feed_length, bed_depth, wedge_angle, initial_angle, exit_height
    [engine]    engine, binary, ranks, launcher, timeout, line_buffered
    [executor]  kind ("local", "submitit", "dask"), workers (local), [executor.options]
    [fit]       mu_eff ("stop-limit", "joint", or a number), bootstrap

A cluster executor is chosen by name from :data:`EXECUTORS`, a fixed registry; nothing named in the
file is imported or evaluated.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import re
import time
import tomllib

from granflow.dem.errors import ConfigError

#: Measured throughput of LIGGGHTS at the paper's grains on this project's 2-core machine, per core
#: (the shipped plane-20x10 campaign: 4.0e6 to 5.3e6 grain-steps/s for R >= 4, two runs at once).
#: Used for wall-time estimates unless --calibrate measures it. [grain-steps/s]
THROUGHPUT_PER_CORE = 4.0e6
#: Modes of the [fit] mu_eff key besides a fixed number.
MU_EFF_MODES = ("stop-limit", "joint")
STUDY_NAME = "study.toml"

_NUMBER, _POSITIVE, _COUNT, _WHOLE, _ANGLE, _TEXT, _BOOL = ("number", "positive number", "integer >= 1",
                                                             "integer >= 0", "angle in [0, 90) deg", "string",
                                                             "boolean")
_MATERIAL = {"diameter": _POSITIVE, "density": _POSITIVE, "youngs": _POSITIVE, "poisson": _NUMBER,
             "restitution": _NUMBER, "friction": _NUMBER, "rolling": _NUMBER, "rolling_model": _TEXT,
             "gravity": _POSITIVE, "dt": _POSITIVE}
_PLANE_SETUP = {"length": _POSITIVE, "width": _POSITIVE, "base_coverage": _POSITIVE, "dwell": _POSITIVE,
                "max_dwell": _POSITIVE, "ke_stop": _POSITIVE, "flow_angle": _ANGLE}
_HEAP_SETUP = {"geometry": _TEXT, "width": _POSITIVE, "flow_time": _POSITIVE, "feed_length": _POSITIVE,
               "bed_depth": _POSITIVE, "wedge_angle": _ANGLE, "initial_angle": _ANGLE, "exit_height": _POSITIVE}
#: Every key a study file may hold: section -> key -> kind of value ("list of ..." for lists).
SCHEMA = {
    "study": {"name": _TEXT, "out": _TEXT},
    "material": _MATERIAL,
    "plane": {"R": "list of positive number", "seeds": "list of integer >= 1", "low": _ANGLE,
              "precision": _POSITIVE} | _PLANE_SETUP,
    "heap": {"rates": "list of positive number", "lengths": "list of positive number",
             "seeds": "list of integer >= 1"} | _HEAP_SETUP,
    "engine": {"engine": _TEXT, "binary": _TEXT, "ranks": _COUNT, "launcher": "list of string",
               "timeout": _POSITIVE, "line_buffered": _BOOL},
    "executor": {"kind": _TEXT, "workers": _COUNT, "options": "table"},
    "fit": {"mu_eff": "number or string", "bootstrap": _WHOLE},
}
REQUIRED = {"plane": ("R",), "heap": ("rates",)}


class StudyError(ConfigError):
    """A study file that cannot be read or run as written; the message names the file, line and key."""


# --------------------------------------------------------------------------------------------------
# Executors: a fixed registry of names, never an import by a name read from a file.


def _local(options, workers):
    if options:
        raise StudyError(f"executor.options: the local executor takes none (got {sorted(options)}); "
                         "use executor.workers")
    return None


def _submitit(options, workers):
    import submitit

    options = dict(options)
    folder = options.pop("folder", None)
    if not isinstance(folder, str) or not folder:
        raise StudyError("executor.options.folder: submitit needs a folder for its logs (a string)")
    cluster = options.pop("cluster", None)
    executor = submitit.AutoExecutor(folder=folder, cluster=cluster)
    executor.update_parameters(**options)
    return executor


def _dask(options, workers):
    from distributed import Client

    unknown = sorted(set(options) - {"address"})
    if unknown or not isinstance(options.get("address"), str):
        raise StudyError(f"executor.options: dask takes one key, address (a scheduler address string); got {sorted(options)}")
    return Client(options["address"]).get_executor()


#: Executor kinds a study may name: name -> (builder(options, workers) -> Executor or None, description).
EXECUTORS = {
    "local": (_local, "a process pool on this machine, executor.workers runs at once"),
    "submitit": (_submitit, "submitit's AutoExecutor (Slurm, or cluster = \"local\"); options: folder, cluster, "
                            "and any of its update_parameters (timeout_min, slurm_partition, cpus_per_task, ...)"),
    "dask": (_dask, "a dask.distributed scheduler at options.address"),
}


def make_executor(kind, options=None, workers=1):
    """The executor a study names, from :data:`EXECUTORS` (None for the local pool)."""
    if kind not in EXECUTORS:
        raise StudyError(f"executor.kind = {kind!r} must be one of {sorted(EXECUTORS)}")
    return EXECUTORS[kind][0](dict(options or {}), workers)


# --------------------------------------------------------------------------------------------------
# The file


@dataclasses.dataclass(frozen=True)
class Study:
    """A checked study file: the campaigns it asks for and how to fit them."""

    path: pathlib.Path
    name: str
    out_dir: pathlib.Path
    plane: object  # granflow.dem.campaign.Campaign
    heap: object  # HeapCampaign or None
    profile: object  # EngineProfile
    executor: str
    executor_options: dict
    workers: int
    mu_eff: object  # "stop-limit", "joint" or a float
    bootstrap: int

    @property
    def campaigns(self):
        return [c for c in (self.plane, self.heap) if c is not None]


def _line_of(text, section, key=None):
    """Line number of `[section]` (or of `key = ` inside it) in the file's text, or None."""
    lines = text.splitlines()
    header = re.compile(rf"^\s*\[\s*{re.escape(section)}\s*\]")
    start = next((i for i, line in enumerate(lines) if header.match(line)), None)
    if start is None:
        return None
    if key is None:
        return start + 1
    pattern = re.compile(rf"^\s*\"?{re.escape(key)}\"?\s*=")
    for i in range(start + 1, len(lines)):
        if re.match(r"^\s*\[", lines[i]):
            break
        if pattern.match(lines[i]):
            return i + 1
    return start + 1


def _where(path, text, section, key=None):
    line = _line_of(text, section, key)
    name = f"{section}.{key}" if key else f"[{section}]"
    return f"{path}" + (f", line {line}" if line else "") + f": {name}"


def _kind_ok(kind, value):
    if kind.startswith("list of "):
        return isinstance(value, list) and bool(value) and all(_kind_ok(kind[8:], v) for v in value)
    number = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return {
        _NUMBER: number, _POSITIVE: number and value > 0, _ANGLE: number and 0 <= value < 90,
        _COUNT: isinstance(value, int) and not isinstance(value, bool) and value >= 1,
        _WHOLE: isinstance(value, int) and not isinstance(value, bool) and value >= 0,
        _TEXT: isinstance(value, str), "string": isinstance(value, str), _BOOL: isinstance(value, bool),
        "table": isinstance(value, dict), "number or string": number or isinstance(value, str),
    }[kind]


def _validate(raw, path, text):
    unknown = sorted(set(raw) - set(SCHEMA))
    if unknown:
        raise StudyError(f"{_where(path, text, unknown[0])} is not a section of a study; known: {sorted(SCHEMA)}")
    for section, table in raw.items():
        if not isinstance(table, dict):
            raise StudyError(f"{path}: {section} must be a [{section}] table")
        for key, value in table.items():
            kind = SCHEMA[section].get(key)
            if kind is None:
                raise StudyError(f"{_where(path, text, section, key)} is not a key of [{section}]; known: "
                                 f"{sorted(SCHEMA[section])}")
            if not _kind_ok(kind, value):
                raise StudyError(f"{_where(path, text, section, key)} = {value!r} must be a {kind}")
    if "plane" not in raw:
        raise StudyError(f"{path}: no [plane] section: a study needs stop angles (plane.R) for mu_eff, xi and D")
    for section, keys in REQUIRED.items():
        for key in keys:
            if section in raw and key not in raw[section]:
                raise StudyError(f"{_where(path, text, section)} lacks {section}.{key}")
    options = raw.get("executor", {}).get("options", {})
    for key, value in options.items():
        if not isinstance(value, (str, int, float, bool)):
            raise StudyError(f"{_where(path, text, 'executor.options', key)} = {value!r} must be a string, number "
                             "or boolean")


def loads(text, path="<study>"):
    """A :class:`Study` from the text of a study file; StudyError names the line and key of a fault."""
    from granflow.dem.campaign import Campaign, HeapCampaign
    from granflow.dem.engine import EngineProfile
    from granflow.dem.heap import HeapSetup
    from granflow.dem.plane import PlaneSetup

    path = pathlib.Path(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from None
    _validate(raw, path, text)

    def build(section, make):
        try:
            return make()
        except ConfigError as exc:
            message = str(exc).splitlines()[0]
            key = next((k for k in raw.get(section, {}) if re.match(rf"(run \S+: )?{re.escape(k)}\b", message)), None)
            raise StudyError(f"{_where(path, text, section, key)}: {message}") from None

    material = raw.get("material", {})
    build("material", lambda: PlaneSetup(**material))
    plane = raw["plane"]
    setup = build("plane", lambda: PlaneSetup(**material, **{k: plane[k] for k in _PLANE_SETUP if k in plane},
                                              **({} if "max_dwell" in plane else
                                                 {"max_dwell": max(PlaneSetup.max_dwell, plane.get("dwell", 1.0))})))
    base = raw.get("study", {})
    out_dir = (path.parent / base.get("out", ".")).resolve()
    engine = dict(raw.get("engine", {}))
    if "launcher" in engine:
        engine["launcher"] = tuple(engine["launcher"])
    profile = build("engine", lambda: EngineProfile(**engine))
    plane_campaign = build("plane", lambda: Campaign(out_dir / "plane", tuple(plane["R"]), tuple(plane.get("seeds", [1])),
                                                     setup, profile, low=plane.get("low", 15.0),
                                                     precision=plane.get("precision", 0.5)))
    heap_campaign = None
    if "heap" in raw:
        heap = raw["heap"]
        heap_setup = build("heap", lambda: HeapSetup(**material, **{k: heap[k] for k in _HEAP_SETUP if k in heap}))
        heap_campaign = build("heap", lambda: HeapCampaign(out_dir / "heap", tuple(heap.get("lengths", [45.0])),
                                                           tuple(heap["rates"]), tuple(heap.get("seeds", [1])),
                                                           heap_setup, profile))
    executor = raw.get("executor", {})
    kind = executor.get("kind", "local")
    if kind not in EXECUTORS:
        raise StudyError(f"{_where(path, text, 'executor', 'kind')} = {kind!r} must be one of {sorted(EXECUTORS)}")
    fit = raw.get("fit", {})
    mu_eff = fit.get("mu_eff", "stop-limit")
    if isinstance(mu_eff, str) and mu_eff not in MU_EFF_MODES:
        raise StudyError(f"{_where(path, text, 'fit', 'mu_eff')} = {mu_eff!r} must be one of {MU_EFF_MODES} or a number")
    if not isinstance(mu_eff, str) and not 0 < mu_eff <= 5:
        raise StudyError(f"{_where(path, text, 'fit', 'mu_eff')} = {mu_eff!r} is outside (0, 5]")
    study = Study(path=path, name=base.get("name", path.parent.name), out_dir=out_dir, plane=plane_campaign,
                  heap=heap_campaign, profile=profile, executor=kind, executor_options=dict(executor.get("options", {})),
                  workers=executor.get("workers", 1), mu_eff=mu_eff if isinstance(mu_eff, str) else float(mu_eff),
                  bootstrap=fit.get("bootstrap", 200))
    for campaign, section in ((plane_campaign, "plane"), (heap_campaign, "heap")):
        if campaign is not None:
            build(section, campaign.check)  # every set-up against its decks
    return study


def load(path):
    """Read and check a study file (see the module's sections); StudyError for a malformed one."""
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: cannot read the study file: {exc}") from None
    return loads(text, path)


# --------------------------------------------------------------------------------------------------
# The plan and its cost


@dataclasses.dataclass(frozen=True)
class PlannedRun:
    """One run of a study and its estimated cost."""

    campaign: str  # "plane" or "heap"
    key: str
    grains: int  # flowing and glued grains the engine integrates
    steps: int  # time steps (plane: preparation plus the bisection's probes at one dwell each)
    max_steps: int  # with every probe at max_dwell (plane); = steps for a heap

    @property
    def grain_steps(self):
        return self.grains * self.steps


def _base_grains(length, width, coverage):
    return round(coverage * length * width / (math.pi / 4.0))


def plan(study):
    """Every run of the study with its grains and steps (estimates from the set-ups' own counts).

    Plane: grains poured plus the glued base; steps of the preparation (settle, kick, flow) plus
    1 + ceil(log2((flow_angle - low) / precision)) bisection probes of one dwell each (up to
    max_dwell each for a decelerating layer). Heap: the initial fill plus the glued base; settle
    and flow steps.
    """
    out = []
    if study.plane is not None:
        c = study.plane
        probes = 1 + max(0, math.ceil(math.log2((c.setup.flow_angle - c.low) / c.precision)))
        for key, s in c.setups.items():
            prepare = s.steps(s.settle_time + s.kick_time + s.flow_time)
            grains = s.n_grains + _base_grains(s.length, s.width, s.base_coverage)
            out.append(PlannedRun("plane", key, grains, prepare + probes * s.steps(s.dwell),
                                  prepare + probes * s.steps(s.max_dwell)))
    if study.heap is not None:
        for key, s in study.heap.setups.items():
            steps = s.steps(s.settle_time + s.flow_time + (s.relax_time if s.geometry == "wedge" else 0.0))
            out.append(PlannedRun("heap", key, s.n_grains + _base_grains(s.length, s.width, s.base_coverage), steps, steps))
    return out


def cores():
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def wall_estimate(runs, workers, ranks, throughput=THROUGHPUT_PER_CORE, n_cores=None):
    """Wall time of `runs` on this machine: grain-steps over the throughput of the cores in use. [s]"""
    used = max(1, min(workers * ranks, n_cores or cores()))
    return sum(r.grain_steps for r in runs) / (throughput * used)


def calibrate(study, folder):
    """Measured throughput of this machine with the study's grains and engine: one tiny timed preparation
    (a 6 d x 6 d, R = 2 layer, 0.12 s simulated) in `folder`. [grain-steps/s per rank]"""
    import dataclasses as dc

    from granflow.dem.plane import PREPARE

    setup = dc.replace(study.plane.setup, thickness=2.0, length=6.0, width=6.0, settle_time=0.05, kick_time=0.02,
                       flow_time=0.05)
    start = time.perf_counter()
    info = PREPARE.execute(setup, pathlib.Path(folder), study.profile)
    wall = info.get("wall_time") or (time.perf_counter() - start)
    grains = info["n_grains"] + info["n_base"]
    return grains * setup.steps(setup.settle_time + setup.kick_time + setup.flow_time) / wall / study.profile.ranks


def describe_plan(study, throughput=THROUGHPUT_PER_CORE, measured=False):
    """The plan as lines of text: what runs, what is done already, the cost in grain-steps and wall time."""
    runs = plan(study)
    lines = [f"study {study.name!r} from {study.path}", f"  output folder: {study.out_dir}",
             f"  engine: {study.profile.engine} ({' '.join(study.profile.argv())}), {study.profile.ranks} rank(s) per run",
             f"  executor: {study.executor}" + (f", {study.workers} worker(s)" if study.executor == "local" else
                                                f" {study.executor_options}")]
    m = study.plane.setup
    lines.append(f"  grains: d = {m.diameter:g} m, density {m.density:g} kg/m^3, E = {m.youngs:g} Pa, nu = {m.poisson:g}, "
                 f"e = {m.restitution:g}, sliding {m.friction:g}, rolling {m.rolling:g} ({m.rolling_model}), dt = {m.dt:g} s")
    lines.append(f"  fit: mu_eff {study.mu_eff if isinstance(study.mu_eff, str) else f'fixed at {study.mu_eff:g}'}, "
                 f"{study.bootstrap} bootstrap refits")
    for campaign in study.campaigns:
        done = len(campaign.setups) - len(campaign.pending(warn=lambda message: None)) if campaign.out_dir.exists() else 0
        mine = [r for r in runs if r.campaign == campaign.kind]
        lines.append(f"  {campaign.kind}: {len(mine)} runs ({done} done already) in {campaign.out_dir}")
        for r in mine:
            lines.append(f"    {r.key:<16} {r.grains:>7d} grains x {r.steps:>8d} steps = {r.grain_steps:.3g} grain-steps"
                         + (f" (up to {r.grains * r.max_steps:.3g})" if r.max_steps != r.steps else ""))
    total = sum(r.grain_steps for r in runs)
    upper = sum(r.grains * r.max_steps for r in runs)
    workers = study.workers if study.executor == "local" else 1
    wall = wall_estimate(runs, workers, study.profile.ranks, throughput)
    source = "measured now (--calibrate)" if measured else "THROUGHPUT_PER_CORE, LIGGGHTS at the paper's grains"
    lines.append(f"  cost: {total:.3g} grain-steps (up to {upper:.3g}); at {throughput:.3g} grain-steps/s per core "
                 f"({source}) on {min(workers * study.profile.ranks, cores())} of {cores()} core(s): about "
                 f"{wall / 3600:.2g} h wall ({wall:.0f} s), up to {wall * upper / total / 3600:.2g} h")
    if study.executor != "local":
        lines.append(f"  (on a cluster: {total / throughput / 3600:.2g} core-hours in all, spread over its jobs)")
    return lines


# --------------------------------------------------------------------------------------------------
# Running, fitting, writing


def run_study(study, log=print):
    """Run the study's campaigns (resumable), then :func:`analyse`. Returns the exit status: 0, or 1
    when some run failed (the others are kept and analysed; rerun to retry the failed ones)."""
    executor = make_executor(study.executor, study.executor_options, study.workers)
    failed = []
    for campaign in study.campaigns:
        campaign.run(executor=executor, workers=study.workers if executor is None else None, log=log)
        failed += [f"{campaign.kind}/{key}" for key in campaign.failed]
    written = analyse(study, log=log)
    log(f"wrote {', '.join(p.name for p in written)} into {study.out_dir}")
    if failed:
        log(f"{len(failed)} runs failed ({', '.join(failed)}); rerun the same command to retry them")
        return 1
    return 0


@dataclasses.dataclass(frozen=True)
class StudyFit:
    """What a study's analysis found: the data, the stop law and mu_eff, the (xi, D) fit and the confrontation."""

    datasets: dict
    summary: list
    law: object  # friction.StopLawFit, or the FitError that refused it
    mu_eff: float
    mu_eff_err: float  # NaN for a fixed mu_eff
    mu_eff_source: str
    params: object  # ModelParameters of the fit (mu_eff and the fitted xi, D)
    fit: object  # FitResult of (xi, D) on the study's data (plane, or plane + heap), or FitError
    sensitivity: dict  # "-1 sigma"/"+1 sigma" -> FitResult at mu_eff -+ its error
    joint: object  # FitResult of (xi, D, mu_eff) pinned by the stop-law limit, FitError, or None
    confrontation: object


def fit_study(study, bootstrap=None):
    """Read the study's tables, determine mu_eff and fit xi and D (see :mod:`granflow.friction`)."""
    from granflow import friction, report
    from granflow.dem.campaign import read_table, summarize
    from granflow.fitting import FitError, fit
    from granflow.parameters import DEFAULT_PARAMETERS

    bootstrap = study.bootstrap if bootstrap is None else bootstrap
    table = study.plane.out_dir / study.plane.table.name
    rows = read_table(table) if table.exists() else []
    if not rows:
        raise StudyError(f"{table}: no stop angles yet; run the study first")
    summary = summarize(rows)
    datasets = {"DEM plane": report.plane_measurements(summary, source=f"{study.name}: inclined plane")}
    if study.heap is not None:
        heap_table = study.heap.out_dir / study.heap.table.name
        heap = report.heap_measurements(read_table(heap_table)) if heap_table.exists() else None
        if heap is not None:
            datasets["DEM heap"] = heap
    data = datasets["DEM plane"] + datasets["DEM heap"] if "DEM heap" in datasets else datasets["DEM plane"]
    try:
        law = friction.fit_stop_law(datasets["DEM plane"])
    except FitError as exc:
        law = exc
    if isinstance(study.mu_eff, float):
        mu, mu_err, source = study.mu_eff, math.nan, "fixed in the study file"
    elif isinstance(law, Exception):
        raise StudyError(f"mu_eff: the stop law cannot be fitted to the stop angles ({law}); add thicker layers "
                         "or fix [fit] mu_eff to a number") from None
    else:
        mu, mu_err, source = law.mu_eff, law.mu_eff_err, "tan theta_stop(R -> inf), from the fitted stop law"
    start = DEFAULT_PARAMETERS.replace(mu_eff=mu)
    joint = None
    if not isinstance(law, Exception):
        try:
            joint = fit(data + friction.limit_point(law), ("xi", "D", "mu_eff"), start, bootstrap=0)
        except FitError as exc:
            joint = exc
    if study.mu_eff == "joint":
        if isinstance(joint, Exception):
            raise StudyError(f"[fit] mu_eff = \"joint\": {joint}; use \"stop-limit\" instead") from None
        mu, mu_err, source = joint.values["mu_eff"], joint.errors["mu_eff"], "joint fit pinned by the stop-law limit"
        start = DEFAULT_PARAMETERS.replace(mu_eff=mu)
    try:
        main = fit(data, ("xi", "D"), start, bootstrap=bootstrap)
    except FitError as exc:
        main = exc
    sensitivity = {}
    if math.isfinite(mu_err) and mu_err > 0:
        for label, sign in (("-1 sigma", -1), ("+1 sigma", +1)):
            try:
                sensitivity[label] = fit(data, ("xi", "D"), start.replace(mu_eff=mu + sign * mu_err))
            except (FitError, ValueError) as exc:
                sensitivity[label] = exc
    params = main.params if not isinstance(main, Exception) else start
    confrontation = report.confront(datasets, params, bootstrap=bootstrap)
    return StudyFit(datasets=datasets, summary=summary, law=law, mu_eff=mu, mu_eff_err=mu_err, mu_eff_source=source,
                    params=params, fit=main, sensitivity=sensitivity, joint=joint, confrontation=confrontation)


def _value(res, name):
    if isinstance(res, Exception):
        return f"refused ({res})"
    return f"{res.values[name]:.4g} ± {res.errors[name]:.2g}" + (" (at its bound)" if name in res.at_bound else "")


def study_markdown(study, result):
    """The study's report: the grains, mu_eff and how it was found, xi and D, then the confrontation."""
    m = study.plane.setup
    law = result.law
    lines = [f"# granflow study: {study.name}", "",
             f"Grains: d = {m.diameter:g} m, density {m.density:g} kg/m³, E = {m.youngs:g} Pa, ν = {m.poisson:g}, "
             f"restitution {m.restitution:g}, sliding friction {m.friction:g}, rolling friction {m.rolling:g} "
             f"({m.rolling_model}); plane {m.length:g} d × {m.width:g} d, engine {study.profile.engine}.", "",
             "## Stop angles", "", "| R nominal [d] | R measured (normal) [d] | θ_stop [deg] | ± [deg] | seeds |",
             "|---|---|---|---|---|"]
    for row in result.summary:
        lines.append(f"| {row['R_nominal']:g} | {row['R_measured']:.2f} | {row['theta_stop']:.2f} | "
                     f"{math.hypot(row['error'], row['seed_std']):.2f} | {row['n_seeds']} |")
    lines += ["", "## mu_eff", ""]
    if isinstance(law, Exception):
        lines.append(f"Stop law: refused ({law}).")
    else:
        v, e = law.values, law.errors
        lines.append(f"Stop law tan θ_stop = tan θ1 + (tan θ2 − tan θ1)/(1 + R/L) on {law.n_points} points "
                     f"(R up to {law.R_max:.3g} d, vertical): θ1 = {v['theta1']:.2f} ± {e['theta1']:.2f}°, "
                     f"θ2 = {v['theta2']:.2f} ± {e['theta2']:.2f}°, L = {v['L']:.3g} ± {e['L']:.2g} d, "
                     f"χ²/dof = {law.reduced_chi2:.2f}" + (f" (errors scaled by {law.scale:.2f})" if law.scale > 1 else "")
                     + (f"; at a bound: {', '.join(law.at_bound)}" if law.at_bound else "") + ".")
    err = f" ± {result.mu_eff_err:.3f}" if math.isfinite(result.mu_eff_err) else ""
    lines += ["", f"**mu_eff = {result.mu_eff:.4f}{err}** (arctan = {math.degrees(math.atan(result.mu_eff)):.2f}°), "
              f"{result.mu_eff_source}. The paper's glass beads: tan 20° = {math.tan(math.radians(20)):.4f}.", ""]
    if result.joint is not None:
        lines.append(f"Cross-check, (xi, D, mu_eff) fitted together with the limit as one more point: "
                     f"mu_eff {_value(result.joint, 'mu_eff')}, xi {_value(result.joint, 'xi')}, D {_value(result.joint, 'D')}.")
        lines.append("")
    lines += ["## xi and D at that mu_eff", "",
              f"xi = {_value(result.fit, 'xi')}, D = {_value(result.fit, 'D')}"
              + ("" if isinstance(result.fit, Exception) else
                 f" (χ²/dof = {result.fit.reduced_chi2:.2f}, RMS {result.fit.rms:.2f}°, {result.fit.n_points} points)") + "."]
    for label, res in result.sensitivity.items():
        lines.append(f"- at mu_eff {label}: xi = {_value(res, 'xi')}, D = {_value(res, 'D')}")
    lines += ["", "The paper's glass beads: mu_eff = tan 20°, xi = 4.7, D = 0.94.", "", "---", ""]
    return "\n".join(lines) + result.confrontation.markdown().replace("# granflow: the model against the data",
                                                                     "# The model against this study's data", 1)


def analyse(study, log=print, bootstrap=None):
    """Fit the study's results and write its products into the study folder; returns the paths written.

    Products: ``phase_diagram.png`` (the model at the fitted parameters with the points and the stop law),
    ``critical_angles.csv`` (theta_sed, theta_ero on a grid of R at the fitted parameters, phi_sol band),
    ``report.md`` and ``fit.json`` (the numbers).
    """
    from matplotlib.figure import Figure

    from granflow import plotting
    from granflow.constants import PHI_SOL_BAND
    from granflow.reproduce import FIT_CURVE_THICKNESSES, TABLE_THICKNESSES, _encode, _write_atomic
    from granflow.tables import angle_table, to_text

    result = fit_study(study, bootstrap)
    study.out_dir.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(6.4, 5.2), layout="constrained")
    ax = plotting.plot_phase_diagram(result.params, ax=fig.add_subplot())
    plotting.plot_stop_angles(result.summary, ax=ax, label=rf"DEM $\theta_{{stop}}$, {study.name}")
    if not isinstance(result.law, Exception):
        r = FIT_CURVE_THICKNESSES
        ax.plot(r, result.law.theta(r), color="0.3", ls="-.", lw=1, label=rf"stop law, $\theta_1$ = {result.law.theta_limit:.2f}°")
    if study.heap is not None:
        from granflow.dem.campaign import read_table
        from granflow.report import usable_heap_rows

        heap_table = study.heap.out_dir / study.heap.table.name
        heap_rows = usable_heap_rows(read_table(heap_table)) if heap_table.exists() else []
        if heap_rows:
            plotting.plot_heap_angles(heap_rows, ax=ax, label=rf"DEM $\theta_{{heap}}$, {study.name}")
    if not isinstance(result.fit, Exception):
        plotting.plot_fit_curves(result.fit, FIT_CURVE_THICKNESSES, ax=ax)
    ax.set_title(f"{study.name}: mu_eff = {result.mu_eff:.3f}", fontsize="small")
    ax.legend(loc="upper right", fontsize="x-small")
    table = to_text(angle_table(TABLE_THICKNESSES, result.params, phi_sols=PHI_SOL_BAND), "csv")
    numbers = {
        "study": study.name, "material": study.plane.setup.to_dict(),
        "mu_eff": result.mu_eff, "mu_eff_err": result.mu_eff_err if math.isfinite(result.mu_eff_err) else None,
        "mu_eff_source": result.mu_eff_source,
        "stop_law": None if isinstance(result.law, Exception) else {"values": result.law.values, "errors": result.law.errors,
                                                                   "reduced_chi2": result.law.reduced_chi2},
        "fit": None if isinstance(result.fit, Exception) else {"values": result.fit.values, "errors": result.fit.errors,
                                                              "reduced_chi2": result.fit.reduced_chi2,
                                                              "n_points": result.fit.n_points},
        "stop_angles": result.summary,
    }
    products = {"phase_diagram.png": _encode(fig), "critical_angles.csv": table.encode(),
                "report.md": study_markdown(study, result).encode(),
                "fit.json": (json.dumps(numbers, indent=2, default=float) + "\n").encode()}
    written = [_write_atomic(study.out_dir / name, data) for name, data in products.items()]
    log(f"mu_eff = {result.mu_eff:.4f}" + (f" ± {result.mu_eff_err:.4f}" if math.isfinite(result.mu_eff_err) else "")
        + f"; xi = {_value(result.fit, 'xi')}, D = {_value(result.fit, 'D')}")
    return written


# --------------------------------------------------------------------------------------------------
# The command


def add_study_parser(subparsers):
    """Add `study FILE [--check] [--calibrate]` to a command's subparsers."""
    p = subparsers.add_parser("study", help="a study of one's own grains from one TOML file: campaigns, mu_eff, "
                              "xi and D, phase diagram, angle table, report", description=__doc__,
                              formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("file", help="the study file (TOML)")
    p.add_argument("--check", action="store_true", help="check the file, print the plan and its cost; run nothing")
    p.add_argument("--calibrate", action="store_true",
                   help="with --check: measure this machine's throughput with one tiny timed engine run")
    p.add_argument("--analyse", action="store_true", help="only fit the finished runs again and rewrite the products")
    p.set_defaults(func=cmd_study)
    return p


def cmd_study(args):
    from granflow.dem.errors import Interrupted

    study = load(args.file)
    if args.calibrate and not args.check:
        raise StudyError("--calibrate goes with --check")
    if args.check:
        throughput, measured = THROUGHPUT_PER_CORE, False
        if args.calibrate:
            import tempfile

            with tempfile.TemporaryDirectory(prefix="granflow-calibrate-") as folder:
                throughput, measured = calibrate(study, folder), True
        print("\n".join(describe_plan(study, throughput, measured)))
        return 0
    if args.analyse:
        analyse(study)
        return 0
    for line in describe_plan(study):
        print(line)
    try:
        return run_study(study)
    except Interrupted as exc:
        import sys

        print(f"granflow: {exc}", file=sys.stderr)
        return 128 + exc.signum
