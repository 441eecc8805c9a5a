"""A study of one's own grains: one TOML file, from grain properties to their phase diagram.

The file (read with the standard library's tomllib) names the material, the set-ups to run, the
protocol, the engine and the executor, and the output folder; :func:`load` checks every key and
value and refuses a malformed file with its line and key. :func:`run_study` runs the campaigns
(:class:`~granflow.dem.campaign.Campaign`, :class:`~granflow.dem.campaign.HeapCampaign`: resumable,
progress shown), then :func:`analyse` determines mu_eff from the material's own stop angles
(:mod:`granflow.friction`), fits xi and D at it and writes the phase diagram, the angle table and the
report into the study folder. :func:`plan` and :func:`describe_plan` give the cost before anything runs.

Sections and keys (all but ``[plane]`` optional)::

    [study]     name, out (folder, relative to the study file; default: the file's folder)
    [material]  diameter [m], density [kg/m^3], youngs [Pa], poisson, restitution, friction, rolling,
                rolling_model, gravity [m/s^2], dt [s]          (defaults: the paper's grains)
    [plane]     R (list, d), seeds, protocol ("converged", "bisection", "descent"), low, precision
                [deg], longest_dwell [s] (converged), rate [deg/s] (descent), length, width [d], base
                ("rsa", "jammed"), base_coverage, flow_angle, kick_angle [deg], settle_time, kick_time,
                flow_time, dwell, max_dwell, check_interval [s], calm_checks, ke_stop [m g d], stop_energy
                ("total": translational plus rotational, the default; "translational": the rule of the
                tables shipped before issue 11)
    [heap]      rates (list, grains/s), lengths (list, d), seeds, geometry ("box" or "wedge"), width,
                feed_length, bed_depth, exit_height [d], base_coverage, settle_time, flow_time [s],
                wedge_angle, initial_angle [deg], freeze_depth [d], freeze_interval [s],
                freeze_line ("linear", the default, or "bins"), base ("rsa", the default, or
                "sealed": no wall under the wedge) and checkpoint_interval [s] (0, the default: the
                flow in one engine run; else a restart each interval, which a stopped run goes on
                from) (wedge)
    [engine]    engine, binary, ranks, launcher, timeout, line_buffered
    [executor]  kind ("local", "submitit", "dask"), workers (local only), [executor.options]
    [fit]       mu_eff ("stop-limit", "joint", or a number), bootstrap

The engine is the file's alone (the GRANFLOW_* variables of the `dem` commands are not read), so that
the file is the record of the study. A cluster executor is chosen by name from :data:`EXECUTORS`, a
fixed registry; nothing named in the file is imported or evaluated.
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
#: The reduced (wedge) heap's throughput relative to THROUGHPUT_PER_CORE, counted as :func:`plan` counts
#: its grains (the initial fill and the glued base): over the 23 shipped reduced-heap runs (L = 45-360 d,
#: 1 and 2 ranks, 2026-12) 2.0e6 to 4.3e6 grain-steps/s per rank, median 3.0e6. Its freezing intervals,
#: mesh wall and the grains that leave the box make it slower per counted grain than the plane. The
#: filled box runs at 3.9e6 to 6.6e6 and keeps 1. [-]
WEDGE_HEAP_SPEED = 0.75
#: Modes of the [fit] mu_eff key besides a fixed number.
MU_EFF_MODES = ("stop-limit", "joint")
#: Largest fixed mu_eff a study file may give. [-]
MAX_MU_EFF = 5.0
STUDY_NAME = "study.toml"

_NUMBER, _POSITIVE, _COUNT, _WHOLE, _ANGLE, _TEXT, _BOOL = ("number", "positive number", "integer >= 1",
                                                             "integer >= 0", "angle in [0, 90) deg", "string",
                                                             "boolean")
_MATERIAL = {"diameter": _POSITIVE, "density": _POSITIVE, "youngs": _POSITIVE, "poisson": _NUMBER,
             "restitution": _NUMBER, "friction": _NUMBER, "rolling": _NUMBER, "rolling_model": _TEXT,
             "gravity": _POSITIVE, "dt": _POSITIVE}
#: [plane] keys that go to the PlaneSetup as they are (the grains come from [material]).
_PLANE_SETUP = {"length": _POSITIVE, "width": _POSITIVE, "base": _TEXT, "base_coverage": _POSITIVE,
                "settle_time": _POSITIVE,
                "kick_angle": _ANGLE, "kick_time": _POSITIVE, "flow_angle": _ANGLE, "flow_time": _POSITIVE,
                "dwell": _POSITIVE, "max_dwell": _POSITIVE, "check_interval": _POSITIVE, "calm_checks": _COUNT,
                "ke_stop": _POSITIVE, "stop_energy": _TEXT}
#: [heap] keys that go to the HeapSetup as they are.
_HEAP_SETUP = {"geometry": _TEXT, "width": _POSITIVE, "base_coverage": _POSITIVE, "settle_time": _POSITIVE,
               "flow_time": _POSITIVE, "feed_length": _POSITIVE, "bed_depth": _POSITIVE, "wedge_angle": _ANGLE,
               "initial_angle": _ANGLE, "exit_height": _POSITIVE, "freeze_depth": _NUMBER,
               "freeze_interval": _POSITIVE, "freeze_line": _TEXT, "base": _TEXT, "checkpoint_interval": _NUMBER}
#: Every key a study file may hold: section -> key -> kind of value ("list of ..." for lists).
SCHEMA = {
    "study": {"name": _TEXT, "out": _TEXT},
    "material": _MATERIAL,
    "plane": {"R": "list of positive number", "seeds": "list of integer >= 1", "protocol": _TEXT, "low": _ANGLE,
              "precision": _POSITIVE, "longest_dwell": _POSITIVE, "rate": _POSITIVE} | _PLANE_SETUP,
    "heap": {"rates": "list of positive number", "lengths": "list of positive number",
             "seeds": "list of integer >= 1"} | _HEAP_SETUP,
    "engine": {"engine": _TEXT, "binary": _TEXT, "ranks": _COUNT, "launcher": "list of string",
               "timeout": _POSITIVE, "line_buffered": _BOOL},
    "executor": {"kind": _TEXT, "workers": _COUNT, "options": "table"},
    "fit": {"mu_eff": "number or string", "bootstrap": _WHOLE},
}
REQUIRED = {"plane": ("R",), "heap": ("rates",)}
#: Names the set-ups' and campaigns' own messages use for a study file's keys (the first one the file holds).
_ALIASES = {"thicknesses": ("R",), "footprint": ("length", "width")}


class StudyError(ConfigError):
    """A study file that cannot be read or run as written; the message names the file, line and key."""


# --------------------------------------------------------------------------------------------------
# Executors: a fixed registry of names, never an import by a name read from a file.


def _check_local(options):
    if options:
        return f"the local executor takes none (got {sorted(options)}); use executor.workers"
    return None


def _check_submitit(options):
    folder = options.get("folder")
    if not isinstance(folder, str) or not folder:
        return "submitit needs options.folder, a folder for its logs (a string)"
    return None


def _check_dask(options):
    unknown = sorted(set(options) - {"address"})
    if unknown or not isinstance(options.get("address"), str):
        return f"dask takes one key, address (a scheduler address string); got {sorted(options)}"
    return None


def _local(options, workers):
    return None


def _submitit(options, workers):
    import submitit

    options = dict(options)
    executor = submitit.AutoExecutor(folder=options.pop("folder"), cluster=options.pop("cluster", None))
    executor.update_parameters(**options)
    return executor


def _dask(options, workers):
    from distributed import Client

    return Client(options["address"]).get_executor()


@dataclasses.dataclass(frozen=True)
class ExecutorKind:
    """One entry of :data:`EXECUTORS`: how to check a study's options (without importing or connecting
    anything) and how to build the executor."""

    check: object  # options -> None, or what is wrong with them
    build: object  # (options, workers) -> concurrent.futures.Executor, or None for the local pool
    package: str  # what build imports ("" for none)
    description: str


#: Executor kinds a study may name.
EXECUTORS = {
    "local": ExecutorKind(_check_local, _local, "",
                          "a process pool on this machine, executor.workers runs at once"),
    "submitit": ExecutorKind(_check_submitit, _submitit, "submitit",
                             "submitit's AutoExecutor (Slurm, or cluster = \"local\"); options: folder, cluster, "
                             "and any of its update_parameters (timeout_min, slurm_partition, cpus_per_task, ...)"),
    "dask": ExecutorKind(_check_dask, _dask, "distributed", "a dask.distributed scheduler at options.address"),
}


def make_executor(kind, options=None, workers=1):
    """The executor a study names, from :data:`EXECUTORS` (None for the local pool).

    Raises
    ------
    StudyError
        An unknown kind, options the kind does not take, or its package not installed.
    """
    if kind not in EXECUTORS:
        raise StudyError(f"executor.kind = {kind!r} must be one of {sorted(EXECUTORS)}")
    entry, options = EXECUTORS[kind], dict(options or {})
    problem = entry.check(options)
    if problem:
        raise StudyError(f"executor.options: {problem}")
    try:
        return entry.build(options, workers)
    except ImportError as exc:
        raise StudyError(f"executor.kind = {kind!r} needs the {entry.package} package ({exc}); "
                         f"install it, or use kind = \"local\"") from None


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


_HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]")
_KEY = re.compile(r"^\s*\"?([A-Za-z0-9_.-]+?)\"?\s*=")


def _line_of(text, section, key=None):
    """Line number of `[section]` (or of `key` inside it) in the file's text, or None.

    A key is found as ``key = ...``, as a table header ``[section.key]``, as a dotted key
    (``options.folder = ...`` under ``[executor]``) or inside an inline table; a key not found (a
    nested table's, or one tomllib built from dotted keys elsewhere) falls back to its section's header.
    """
    lines = [line.split("#", 1)[0] for line in text.splitlines()]
    headers = {}
    for i, line in enumerate(lines):
        match = _HEADER.match(line)
        if match:
            headers.setdefault(match.group(1).replace(" ", "").replace('"', ""), i)
    if key is not None and f"{section}.{key}" in headers:
        return headers[f"{section}.{key}"] + 1
    start, prefix = headers.get(section), ""
    if start is None and "." in section:  # [executor] with options.folder = ..., or options = {folder = ...}
        start, prefix = headers.get(section.split(".")[0]), section.split(".", 1)[1]
    if key is None:
        return None if start is None else start + 1
    names = [re.escape(key)] + ([re.escape(f"{prefix}.{key}")] if prefix else [])
    pattern = re.compile(rf"(^|[{{,\s.])\"?({'|'.join(names)})\"?\s*[=.]")
    for i in range(0 if start is None else start + 1, len(lines)):
        if _HEADER.match(lines[i]):
            if start is not None:
                break
            continue
        if pattern.search(lines[i]):
            return i + 1
    return None if start is None else start + 1


def _where(path, text, section, key=None):
    line = _line_of(text, section, key)
    name = f"{section}.{key}" if key else f"[{section}]"
    return f"{path}" + (f", line {line}" if line else "") + f": {name}"


def _toml_error(path, text, exc):
    """One line for a file tomllib cannot read: the line, the key being written there, tomllib's words."""
    message = str(exc)
    lines = text.splitlines()
    found = re.search(r"at line (\d+), column (\d+)", message)
    if found:
        line, column = int(found.group(1)), int(found.group(2))
    elif "end of document" in message and lines:
        line, column = len(lines), 2
    else:
        return f"{path}: not valid TOML: {message}"
    # The key whose value is being read: on the error's line, or above it when the error is at the start
    # of a line (an unfinished value on the lines before); never across a section header.
    key, section = None, None
    i = line - 1 if column > 1 else line - 2
    own = lines[line - 1] if 0 < line <= len(lines) else ""
    if _HEADER.match(own):
        section = _HEADER.match(own).group(1)
    else:
        while 0 <= i < len(lines) and not _HEADER.match(lines[i]):
            match = _KEY.match(lines[i]) or (re.match(r"^\s*([A-Za-z0-9_-]+)\s*(?!=)\S", lines[i]) if i == line - 1 else None)
            if match:
                key = match.group(1)
                break
            i -= 1
        section = next((_HEADER.match(lines[j]).group(1) for j in range(min(i, len(lines) - 1), -1, -1)
                        if _HEADER.match(lines[j])), None)
    name = ".".join(p for p in (section, key) if p) or "top level"
    at = i + 1 if key is not None else line  # the key's own line; tomllib's position stays in its message
    return f"{path}, line {at}: {name}: not valid TOML: {message}"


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


def _label(kind):
    """A kind of value in words: "a positive number", "a non-empty list of integers >= 1"."""
    if kind.startswith("list of "):
        item = kind[8:]
        plural = {"integer >= 1": "integers >= 1", "string": "strings"}.get(item, item + "s")
        return f"a non-empty list of {plural}"
    return ("an " if kind[0] in "aeiou" else "a ") + kind


def _validate(raw, path, text):
    unknown = sorted(set(raw) - set(SCHEMA))
    if unknown:
        raise StudyError(f"{_where(path, text, unknown[0])} is not a section of a study; known: {sorted(SCHEMA)}")
    for section, table in raw.items():
        if not isinstance(table, dict):
            line = next((i for i, row in enumerate(text.splitlines(), start=1)
                         if re.match(rf"^\s*\"?{re.escape(section)}\"?\s*=", row)), None)
            raise StudyError(f"{path}" + (f", line {line}" if line else "") + f": [{section}]: {section} must be a "
                             f"[{section}] table, not a value")
        for key, value in table.items():
            kind = SCHEMA[section].get(key)
            if kind is None:
                raise StudyError(f"{_where(path, text, section, key)} is not a key of [{section}]; known: "
                                 f"{sorted(SCHEMA[section])}")
            if not _kind_ok(kind, value):
                raise StudyError(f"{_where(path, text, section, key)} = {value!r} must be {_label(kind)}")
    if "plane" not in raw:
        raise StudyError(f"{path}: no [plane] section: a study needs stop angles (plane.R) for mu_eff, xi and D")
    for section, keys in REQUIRED.items():
        for key in keys:
            if section in raw and key not in raw[section]:
                raise StudyError(f"{_where(path, text, section)} lacks {section}.{key}")
    executor = raw.get("executor", {})
    for key, value in executor.get("options", {}).items():
        if not isinstance(value, (str, int, float, bool)):
            raise StudyError(f"{_where(path, text, 'executor.options', key)} = {value!r} must be a string, number "
                             "or boolean")
    kind = executor.get("kind", "local")
    if kind not in EXECUTORS:
        raise StudyError(f"{_where(path, text, 'executor', 'kind')} = {kind!r} must be one of {sorted(EXECUTORS)}")
    if kind != "local" and "workers" in executor:
        raise StudyError(f"{_where(path, text, 'executor', 'workers')}: only the local executor takes workers "
                         f"(a {kind} executor runs every run as its own job)")
    problem = EXECUTORS[kind].check(executor.get("options", {}))
    if problem:
        raise StudyError(f"{_where(path, text, 'executor', 'options')}: {problem}")
    mu_eff = raw.get("fit", {}).get("mu_eff", "stop-limit")
    if isinstance(mu_eff, str) and mu_eff not in MU_EFF_MODES:
        raise StudyError(f"{_where(path, text, 'fit', 'mu_eff')} = {mu_eff!r} must be one of {MU_EFF_MODES} or a number")
    if not isinstance(mu_eff, str) and not 0 < mu_eff <= MAX_MU_EFF:
        raise StudyError(f"{_where(path, text, 'fit', 'mu_eff')} = {mu_eff!r} is outside (0, {MAX_MU_EFF:g}]")
    bootstrap = raw.get("fit", {}).get("bootstrap", 0)
    from granflow.fitting import MAX_BOOTSTRAP

    if bootstrap > MAX_BOOTSTRAP:
        raise StudyError(f"{_where(path, text, 'fit', 'bootstrap')} = {bootstrap!r} is above {MAX_BOOTSTRAP}")


def _faulty_key(message, raw, sections):
    """(section, key) of the study file a set-up's message is about: the first of `sections` that holds
    the key the message starts with; (sections[0], None) when the file holds no such key."""
    words = re.match(r"(run \S+: )?([A-Za-z_]+)\b", message)
    names = _ALIASES.get(words.group(2), (words.group(2),)) if words else ()
    for section in sections:
        for name in names:
            if name in raw.get(section, {}):
                return section, name
    return sections[0], None


def loads(text, path="<study>"):
    """A :class:`Study` from the text of a study file; StudyError names the line and key of a fault."""
    from granflow.dem.campaign import Campaign, HeapCampaign
    from granflow.dem.engine import EngineProfile
    from granflow.dem.heap import HeapSetup
    from granflow.dem.plane import LONGEST_DWELL, PROTOCOLS, PlaneSetup, check_protocol_options

    path = pathlib.Path(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(_toml_error(path, text, exc)) from None
    _validate(raw, path, text)

    def build(sections, make):
        try:
            return make()
        except ConfigError as exc:
            message = str(exc).splitlines()[0]
            section, key = _faulty_key(message, raw, sections)
            raise StudyError(f"{_where(path, text, section, key)}: {message}") from None

    material = raw.get("material", {})
    build(("material",), lambda: PlaneSetup(**material))
    plane = raw["plane"]
    setup = build(("plane", "material"), lambda: PlaneSetup(
        **material, **{k: plane[k] for k in _PLANE_SETUP if k in plane},
        **({} if "max_dwell" in plane else {"max_dwell": max(PlaneSetup.max_dwell, plane.get("dwell", 1.0))})))
    base = raw.get("study", {})
    out_dir = (path.parent / base.get("out", ".")).resolve()
    engine = dict(raw.get("engine", {}))
    if "launcher" in engine:
        engine["launcher"] = tuple(engine["launcher"])
    profile = build(("engine",), lambda: EngineProfile(**engine))
    build(("plane",), lambda: check_protocol_options(plane.get("protocol", PROTOCOLS[0]), set(plane),
                                                     spell=lambda name: f"plane.{name}"))
    plane_campaign = build(("plane",), lambda: Campaign(
        out_dir / "plane", tuple(plane["R"]), tuple(plane.get("seeds", [1])), setup, profile,
        low=plane.get("low", 15.0), precision=plane.get("precision", 0.5), protocol=plane.get("protocol", PROTOCOLS[0]),
        longest_dwell=plane.get("longest_dwell", max(LONGEST_DWELL, setup.dwell)), rate=plane.get("rate", 1.0)))
    heap_campaign = None
    if "heap" in raw:
        heap = raw["heap"]
        heap_setup = build(("heap", "material"), lambda: HeapSetup(
            **material, **{k: heap[k] for k in _HEAP_SETUP if k in heap}))
        heap_campaign = build(("heap",), lambda: HeapCampaign(
            out_dir / "heap", tuple(heap.get("lengths", [45.0])), tuple(heap["rates"]),
            tuple(heap.get("seeds", [1])), heap_setup, profile))
    executor = raw.get("executor", {})
    fit = raw.get("fit", {})
    mu_eff = fit.get("mu_eff", "stop-limit")
    study = Study(path=path, name=base.get("name", path.resolve().parent.name), out_dir=out_dir, plane=plane_campaign,
                  heap=heap_campaign, profile=profile, executor=executor.get("kind", "local"),
                  executor_options=dict(executor.get("options", {})), workers=executor.get("workers", 1),
                  mu_eff=mu_eff if isinstance(mu_eff, str) else float(mu_eff), bootstrap=fit.get("bootstrap", 200))
    for campaign, sections in ((plane_campaign, ("plane", "material")), (heap_campaign, ("heap", "material"))):
        if campaign is not None:
            build(sections, campaign.check)  # every set-up against its decks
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
    done: bool = False  # a readable result is in the study folder already
    speed: float = 1.0  # grain-steps per second relative to THROUGHPUT_PER_CORE's (WEDGE_HEAP_SPEED for one)

    @property
    def grain_steps(self):
        return self.grains * self.steps


def _base_grains(length, width, coverage):
    """Grains of a random sequential adsorption base of this coverage (the count it stops at). [-]"""
    return max(1, round(coverage * length * width / (math.pi / 4.0)))


def bisection_probes(low, high, precision):
    """Probes of one bisection from [low, high] to a bracket at most `precision` wide, the first one at
    `low` included: 1 + ceil(log2((high - low) / precision)). [-]"""
    return 1 + max(0, math.ceil(math.log2((high - low) / precision) - 1e-12))


def _is_done(campaign, spec):
    from granflow.dem.files import read_result

    return read_result(spec["result_path"], campaign.table.required) is not None


def plane_steps(campaign, setup):
    """(estimate, upper) of the time steps of one plane run: its preparation plus its probes. [-]

    - bisection: :func:`bisection_probes` probes of one dwell each (upper: each at max_dwell);
    - converged: the first pass as a bisection, then one pass at twice the dwell, the least that the
      stopping rule takes (its probes: the two ends of the previous bracket widened by the margin,
      then the bisection of that bracket); upper: every pass up to longest_dwell, at max_dwell each;
    - descent: the whole descent from flow_angle to low at the rate (both).

    A probe that stops ends early, at its calm checks, so the estimate errs high for probes that stop
    and low for a decelerating layer that gets more dwells.
    """
    prepare = setup.steps(setup.settle_time + setup.kick_time + setup.flow_time)
    if campaign.protocol == "descent":
        steps = prepare + setup.steps((setup.flow_angle - campaign.low) / campaign.rate)
        return steps, steps
    first = bisection_probes(campaign.low, setup.flow_angle, campaign.precision)
    if campaign.protocol == "bisection":
        return prepare + first * setup.steps(setup.dwell), prepare + first * setup.steps(setup.max_dwell)
    later = 2 + max(0, math.ceil(math.log2(3.0) - 1e-12))  # the ends, then [lo - m, hi + m] (m = precision) halved
    dwells = [setup.dwell * 2.0**k for k in range(1, 64) if setup.dwell * 2.0**k <= campaign.longest_dwell * (1 + 1e-9)]
    estimate = prepare + first * setup.steps(setup.dwell) + (later * setup.steps(dwells[0]) if dwells else 0)
    upper = prepare + first * setup.steps(setup.max_dwell) + sum(
        later * setup.steps(setup.max_dwell * d / setup.dwell) for d in dwells)
    return estimate, upper


def plan(study):
    """Every run of the study with its grains and steps (estimates from the set-ups' own counts).

    Plane: grains poured plus the glued base; steps from :func:`plane_steps` (by protocol). Heap: the
    initial fill plus the glued base; settle and flow steps (and the wedge's relaxation). `done` says
    which runs have a readable result already; nothing is written or moved.
    """
    out = []
    specs = {c.kind: {s["key"]: s for s in c.specs()} for c in study.campaigns}
    if study.plane is not None:
        c = study.plane
        for key, s in c.setups.items():
            # the base the run will glue: RSA stops at its target count (drawing it takes seconds on a large
            # footprint); a jammed base's count is the draw's own
            base = len(s.base_centres()) if s.base == "jammed" else _base_grains(s.length, s.width, s.base_coverage)
            grains = s.n_grains + base
            steps, upper = plane_steps(c, s)
            out.append(PlannedRun("plane", key, grains, steps, upper, _is_done(c, specs["plane"][key])))
    if study.heap is not None:
        c = study.heap
        for key, s in c.setups.items():
            steps = s.steps(s.settle_time + s.flow_time + (s.relax_time if s.geometry == "wedge" else 0.0))
            out.append(PlannedRun("heap", key, s.n_grains + _base_grains(s.length, s.width, s.base_coverage),
                                  steps, steps, _is_done(c, specs["heap"][key]),
                                  speed=WEDGE_HEAP_SPEED if s.geometry == "wedge" else 1.0))
    return out


def cores():
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def wall_estimate(runs, workers, ranks, throughput=THROUGHPUT_PER_CORE, n_cores=None, *, upper=False):
    """Wall time of `runs` on this machine: the runs taken in order by `workers` slots. [s]

    Each run takes its grain-steps over `throughput` times its `ranks` cores times its own `speed`
    (:data:`WEDGE_HEAP_SPEED` for a reduced heap), slowed in proportion when
    the runs at once ask for more cores than `n_cores` (default: this machine's). `upper` uses every
    run's max_steps. Runs are assumed to scale perfectly with ranks; the result is an estimate.
    """
    import heapq

    runs = list(runs)
    if not runs:
        return 0.0
    n_cores = n_cores or cores()
    slots = max(1, min(workers, len(runs)))
    rate = throughput * ranks * min(1.0, n_cores / (slots * ranks))
    free = [0.0] * slots
    for r in runs:
        start = heapq.heappop(free)
        heapq.heappush(free, start + r.grains * (r.max_steps if upper else r.steps) / (rate * r.speed))
    return max(free)


def calibrate(study, folder):
    """Measured throughput of this machine with the study's grains and engine: one tiny timed preparation
    (a 6 d x 6 d, R = 2 layer, 0.12 s simulated) in `folder`. [grain-steps/s per rank]"""
    from granflow.dem.plane import PREPARE

    setup = dataclasses.replace(study.plane.setup, thickness=2.0, length=6.0, width=6.0, settle_time=0.05,
                                kick_time=0.02, flow_time=0.05)
    start = time.perf_counter()
    info = PREPARE.execute(setup, pathlib.Path(folder), study.profile)
    wall = info.get("wall_time") or (time.perf_counter() - start)
    grains = info["n_grains"] + info["n_base"]
    return grains * setup.steps(setup.settle_time + setup.kick_time + setup.flow_time) / wall / study.profile.ranks


#: Set-up fields a campaign's own folder check compares (with its default for folders from before them).
_OWN_CHECK = {"stop_energy"}


def folder_conflicts(study):
    """What the study folder's campaigns were run with that the study file now says otherwise.

    Reads each campaign's campaign.json (nothing is written): the grains and protocol of its set-up,
    the plane's low and precision, the engine. A campaign whose results came from other grains or
    another protocol must not be resumed or fitted as this study's; returns one line per difference.
    """
    from granflow.dem.campaign import PER_RUN, recorded_profile, setup_differs

    lines = []
    for campaign in study.campaigns:
        path = campaign.out_dir / "campaign.json"
        try:
            before = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if not isinstance(before, dict):
            continue
        now = campaign.describe() | {"profile": recorded_profile(campaign.profile)}
        pairs = [(f"{name}", before.get("setup", {}).get(name), value) for name, value in now["setup"].items()
                 if name not in PER_RUN[campaign.kind] | _OWN_CHECK and name in before.get("setup", {})]
        pairs += [(name, before.get(name), now[name]) for name in ("low", "precision", "pile_slope")
                  if name in now and name in before]  # the engine and the protocol: the campaign's own check
        own = [f"{path}: the runs there were made with {name} = {old!r}, the study file says {new!r}; "
               "give this study another [study] out, or restore the value"
               for name, old, new in pairs if old is not None and setup_differs(old, new)]
        lines += own
        try:
            # the campaign's own: the engine, and a plane's protocol and its options (the set-up is said
            # above, in the study's words)
            campaign._check_folder(setup=False)
        except ConfigError as exc:
            text = re.sub(r"--protocol (\w+)", r'plane.protocol = "\1"', str(exc))
            text = re.sub(r"--stop-energy (\w+)", r'plane.stop_energy = "\1"', text)
            lines.append(text.replace("another --out", "another [study] out"))
    return lines


def check_folder(study):
    """Raise StudyError when the study folder holds runs of other grains or another protocol."""
    conflicts = folder_conflicts(study)
    if conflicts:
        raise StudyError(f"{conflicts[0]}" + (f" (and {len(conflicts) - 1} more)" if len(conflicts) > 1 else ""))


def _protocol_words(campaign):
    """The plane protocol in a few words, for the plan."""
    c, s = campaign, campaign.setup
    if c.protocol == "descent":
        return f"descent from {s.flow_angle:g} deg at {c.rate:g} deg/s, down to {c.low:g} deg at most"
    words = (f"bisection [{c.low:g}, {s.flow_angle:g}] deg to {c.precision:g} deg: "
             f"{bisection_probes(c.low, s.flow_angle, c.precision)} probes of {s.dwell:g} s (up to {s.max_dwell:g} s)")
    if c.protocol == "converged":
        words = (f"converged: {words}, then passes at twice the dwell until theta_stop moves by less than "
                 f"{c.precision:g} deg (dwell up to {c.longest_dwell:g} s)")
    return f"{words}; stopped: {s.stop_energy} kinetic energy below {s.ke_stop:g} m g d per grain"


def describe_plan(study, throughput=THROUGHPUT_PER_CORE, measured=False):
    """The plan as lines of text: what runs, what is done already, the cost in grain-steps and wall time.

    Reads the study folder, writes nothing.
    """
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
        mine = [r for r in runs if r.campaign == campaign.kind]
        extra = f"; {_protocol_words(campaign)}" if campaign.kind == "plane" else ""
        lines.append(f"  {campaign.kind}: {len(mine)} runs ({sum(r.done for r in mine)} done already) in "
                     f"{campaign.out_dir}{extra}")
        for r in mine:
            lines.append(f"    {r.key:<16} {r.grains:>7d} grains x {r.steps:>8d} steps = {r.grain_steps:.3g} grain-steps"
                         + (f" (up to {r.grains * r.max_steps:.3g})" if r.max_steps != r.steps else "")
                         + (" done" if r.done else ""))
    total = sum(r.grain_steps for r in runs)
    upper = sum(r.grains * r.max_steps for r in runs)
    todo = [r for r in runs if not r.done]
    workers = study.workers if study.executor == "local" else 1
    used = min(max(1, min(workers, len(runs))) * study.profile.ranks, cores())
    wall = wall_estimate(runs, workers, study.profile.ranks, throughput)
    wall_max = wall_estimate(runs, workers, study.profile.ranks, throughput, upper=True)
    source = "measured now (--calibrate)" if measured else "THROUGHPUT_PER_CORE, LIGGGHTS at the paper's grains"
    if any(r.speed != 1.0 for r in runs):
        source += f"; reduced heaps at {WEDGE_HEAP_SPEED:g} of it, as the shipped ones ran"
    lines.append(f"  cost: {total:.3g} grain-steps (up to {upper:.3g}); at {throughput:.3g} grain-steps/s per core "
                 f"({source}) on {used} of {cores()} core(s): about {wall / 3600:.2g} h wall ({wall:.0f} s), "
                 f"up to {wall_max / 3600:.2g} h")
    if len(todo) != len(runs):
        left = wall_estimate(todo, workers, study.profile.ranks, throughput)
        lines.append(f"  left to run: {len(todo)} runs, {sum(r.grain_steps for r in todo):.3g} grain-steps, "
                     f"about {left / 3600:.2g} h wall ({left:.0f} s)")
    if study.executor != "local":
        core_seconds = sum(r.grain_steps / r.speed for r in runs) / throughput
        lines.append(f"  (on a cluster: {core_seconds / 3600:.2g} core-hours in all, spread over its jobs)")
    for conflict in folder_conflicts(study):
        lines.append(f"  REFUSED: {conflict}")
    return lines


# --------------------------------------------------------------------------------------------------
# Running, fitting, writing


def run_study(study, log=None, command=None):
    """Run the study's campaigns (resumable), then :func:`analyse`. Returns the exit status: 0, or 1
    when some run failed (the others are kept and analysed; rerun to retry the failed ones). `command`
    (the CLI's command line) is what the campaign folders record as made them.

    Raises
    ------
    StudyError
        The study folder holds runs of other grains or another protocol (:func:`folder_conflicts`), the
        executor cannot be built, or (when every run succeeded) the analysis is refused.
    """
    from granflow.dem.campaign import failed_runs, say

    log = log or say
    check_folder(study)
    executor = make_executor(study.executor, study.executor_options, study.workers)
    failed = []
    for campaign in study.campaigns:
        campaign.command = command
        campaign.run(executor=executor, workers=study.workers if executor is None else None, log=log)
        failed += [f"{campaign.kind}/{key}" for key in campaign.failed]
    try:
        written = analyse(study, log=log)
    except StudyError as exc:
        if not failed:
            raise
        log(f"no analysis: {exc}")
    else:
        log(f"wrote {', '.join(p.name for p in written)} into {study.out_dir}")
    if failed:
        log(f"{failed_runs(failed)}; rerun the same command to retry them")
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


def study_rows(campaign, rows, table="the table"):
    """The rows of a campaign table that are this study's runs, checked against the study's set-up.

    Rows of runs the study file no longer asks for (another thickness, rate or seed) are left out.
    A row whose grains or protocol columns differ from the study's set-up is refused: its run was made
    with other grains and cannot be fitted as theirs.

    Raises
    ------
    StudyError
        A row made with other grains or another protocol, naming the column and both values.
    """
    base = campaign.setup.to_dict()
    if campaign.kind == "plane":
        wanted = {(float(r), int(s)) for r in campaign.thicknesses for s in campaign.seeds}
        keep = [row for row in rows if (float(row["R_nominal"]), int(row["seed"])) in wanted]
    else:
        wanted = {(float(length), float(rate), int(s)) for length in campaign.lengths for rate in campaign.rates
                  for s in campaign.seeds}
        keep = [row for row in rows if (float(row["length"]), float(row["rate"]), int(row["seed"])) in wanted]
    from granflow.dem.campaign import PER_RUN, setup_differs

    skip = PER_RUN[campaign.kind]
    if campaign.kind == "plane":
        from granflow.dem.campaign import plane_defaults

        for row in keep:
            full = plane_defaults(row)
            protocol, energy = full["protocol"], full["stop_energy"]
            if protocol != campaign.protocol:
                raise StudyError(f"{table}: the run at {row['R_nominal']:g} d (seed {row['seed']}) is a {protocol} "
                                 f"measurement, the study file asks for {campaign.protocol}: give plane.protocol = "
                                 f"\"{protocol}\" to fit these runs, or another [study] out")
            if energy != campaign.setup.stop_energy:
                raise StudyError(f"{table}: the run at {row['R_nominal']:g} d (seed {row['seed']}) was stopped on "
                                 f"{energy} kinetic energy, the study file asks for {campaign.setup.stop_energy}: give "
                                 f"plane.stop_energy = \"{energy}\" to fit these runs, or another [study] out")
    for row in keep:
        for name, value in row.items():
            if name in base and name not in skip and value is not None and setup_differs(value, base[name]):
                key = row.get("R_nominal", row.get("length"))
                raise StudyError(f"{table}: the run at {key:g} d (seed {row['seed']}) was made with {name} = "
                                 f"{value!r}, the study file says {base[name]!r}; give this study another "
                                 "[study] out, or restore the value")
    return keep


def plane_points(summary, source="granflow study, inclined plane"):
    """The study's stop points from a plane summary: :func:`granflow.report.plane_measurements`, the same
    points Fig. 3 and the report take (statistical and, where known, systematic error in quadrature). [deg, d]"""
    from granflow import report

    return report.plane_measurements(summary, source=source)


def _limit_refusal(law):
    """The FitError of :func:`granflow.friction.check_limit` for `law`, or None."""
    from granflow import friction
    from granflow.fitting import FitError

    try:
        friction.check_limit(law)
    except FitError as exc:
        return exc
    return None


def fit_study(study, bootstrap=None):
    """Read the study's tables, determine mu_eff and fit xi and D (see :mod:`granflow.friction`)."""
    from granflow import friction, report
    from granflow.dem.campaign import read_table, summarize
    from granflow.fitting import FitError, fit
    from granflow.parameters import DEFAULT_PARAMETERS

    bootstrap = study.bootstrap if bootstrap is None else bootstrap
    table = study.plane.out_dir / study.plane.table.name
    rows = study_rows(study.plane, read_table(table) if table.exists() else [], table)
    if not rows:
        raise StudyError(f"{table}: no stop angles of this study's runs yet; run the study first")
    summary = summarize(rows)
    datasets = {"DEM plane": plane_points(summary, source=f"{study.name}: inclined plane")}
    if study.heap is not None:
        heap_table = study.heap.out_dir / study.heap.table.name
        heap_rows = study_rows(study.heap, read_table(heap_table), heap_table) if heap_table.exists() else []
        heap = report.heap_measurements(heap_rows) if heap_rows else None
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
    elif isinstance(_limit_refusal(law), Exception):
        raise StudyError(f"mu_eff: {_limit_refusal(law)}, or fix [fit] mu_eff to a number") from None
    else:
        mu, mu_err, source = law.mu_eff, law.mu_eff_err, "tan theta_stop(R -> inf), from the fitted stop law"
    start = DEFAULT_PARAMETERS.replace(mu_eff=mu)
    joint = None
    if not isinstance(law, Exception) and _limit_refusal(law) is None:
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
             "## Stop angles", "",
             "| R nominal [d] | R measured (normal) [d] | R vertical [d] | θ_stop [deg] | ± statistical [deg] | "
             "± systematic [deg] | ± in the fit [deg] | converged | seeds |",
             "|---|---|---|---|---|---|---|---|---|"]
    points = result.datasets["DEM plane"]
    for row, vertical, err in zip(result.summary, points.R, points.theta_err):
        systematic = row.get("systematic_error")
        lines.append(f"| {row['R_nominal']:g} | {row['R_measured']:.2f} | {vertical:.2f} | {row['theta_stop']:.2f} | "
                     f"{math.hypot(row['error'], row['seed_std']):.2f} | "
                     f"{'unknown' if systematic is None else f'{systematic:.2f}'} | {err:.2f} | "
                     f"{'unknown' if row.get('converged') is None else ('yes' if row['converged'] else 'no')} | "
                     f"{row['n_seeds']} |")
    lines += ["", f"Protocol: {study.plane.protocol}; an unknown systematic part (bisection, descent) counts as 0 "
              "in the fit."]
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
    if isinstance(result.joint, Exception):
        lines += [f"Cross-check, (xi, D, mu_eff) fitted together with the limit as one more point: refused "
                  f"({result.joint}).", ""]
    elif result.joint is not None:
        lines += [f"Cross-check, (xi, D, mu_eff) fitted together with the limit as one more point: "
                  f"mu_eff {_value(result.joint, 'mu_eff')}, xi {_value(result.joint, 'xi')}, "
                  f"D {_value(result.joint, 'D')}.", ""]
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
    ``critical_angles.csv`` (theta_sed, theta_ero on a grid of R at the fitted parameters: the columns
    ``@phi_sol=<the fit's>`` first, then the other end of the paper's phi_sol band at the same xi and D),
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
    # plot_stop_angles draws the summary's settled (normal) thickness at its vertical value, the R the fit saw.
    plotting.plot_stop_angles(result.summary, ax=ax, label=rf"DEM $\theta_{{stop}}$ (vertical R), {study.name}")
    if not isinstance(result.law, Exception):
        r = FIT_CURVE_THICKNESSES
        ax.plot(r, result.law.theta(r), color="0.3", ls="-.", lw=1, label=rf"stop law, $\theta_1$ = {result.law.theta_limit:.2f}°")
    if "DEM heap" in result.datasets:  # the fitted points: interface angle at the vertical R, mean over seeds
        plotting.plot_heap_points(result.datasets["DEM heap"], ax=ax,
                                  label=rf"DEM $\theta_{{heap}}$ (interface, vertical R), {study.name}")
    if not isinstance(result.fit, Exception):
        plotting.plot_fit_curves(result.fit, FIT_CURVE_THICKNESSES, ax=ax)
    ax.set_title(f"{study.name}: mu_eff = {result.mu_eff:.3f}", fontsize="small")
    ax.legend(loc="upper right", fontsize="x-small")
    phi_sols = (result.params.phi_sol,) + tuple(p for p in PHI_SOL_BAND if p != result.params.phi_sol)
    table = to_text(angle_table(TABLE_THICKNESSES, result.params, phi_sols=phi_sols), "csv")
    numbers = {
        "study": study.name, "material": study.plane.setup.to_dict(),
        "mu_eff": result.mu_eff, "mu_eff_err": result.mu_eff_err if math.isfinite(result.mu_eff_err) else None,
        "mu_eff_source": result.mu_eff_source,
        "stop_law": None if isinstance(result.law, Exception) else {"values": result.law.values, "errors": result.law.errors,
                                                                   "reduced_chi2": result.law.reduced_chi2},
        "fit": None if isinstance(result.fit, Exception) else {"values": result.fit.values, "errors": result.fit.errors,
                                                              "reduced_chi2": result.fit.reduced_chi2,
                                                              "n_points": result.fit.n_points},
        "params": {name: getattr(result.params, name) for name in ("mu_eff", "a", "phi_sol", "xi", "D")}
        | {"ansatz": result.params.ansatz if isinstance(result.params.ansatz, str) else repr(result.params.ansatz)},
        "sensitivity": {label: None if isinstance(res, Exception) else {"mu_eff": res.params.mu_eff, "values": res.values,
                                                                        "errors": res.errors}
                        for label, res in result.sensitivity.items()},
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
        check_folder(study)
        return 0
    if args.analyse:
        analyse(study)
        return 0
    for line in describe_plan(study):
        print(line)
    try:
        return run_study(study, command=getattr(args, "command_line", None))
    except Interrupted as exc:
        import sys

        print(f"granflow: {exc}", file=sys.stderr)
        return 128 + exc.signum
