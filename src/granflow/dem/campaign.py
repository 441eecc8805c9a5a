"""Campaigns of DEM runs (inclined plane, heap): parallel, resumable, safe under faults, gathered into
one typed CSV table.

A campaign folder holds `campaign.json` (what was asked), `campaign.lock` (held by the one runner at
work, with its pid), `runs/<key>/` (engine run directories), `results/<key>.json` (written atomically
when a run finishes; a result that reads back whole is what "done" means) and the table
(`stop_angles.csv` or `heap.csv`, gathered from the results as each run finishes). Restarting a
campaign skips every key with a readable result, runs the others (an interrupted plane run of the same job goes on after its
finished stages, :func:`run_job`; any other run starts from scratch), and warns about (and redoes) a
result file that is empty or truncated. Failed runs leave `results/<key>.error.txt`, never a result.

Runs go to a `concurrent.futures.Executor`: a local process pool by default. Any executor with the same
`submit` interface (submitit's AutoExecutor for Slurm or its local mode, dask's Client.get_executor())
can take them unchanged; every path is absolute and each run only needs the shared campaign folder.

Signals: SIGTERM or SIGINT to the runner ends its pool workers and their engine processes (workers also
end by themselves when the runner disappears, even by SIGKILL) and raises
:class:`~granflow.dem.errors.Interrupted` after saving the table of what finished.
"""

from __future__ import annotations

import concurrent.futures
import csv
import ctypes
import dataclasses
import fcntl
import hashlib
import io
import json
import math
import multiprocessing
import os
import pathlib
import shutil
import signal
import sys
import threading
import time
import traceback
import warnings

from granflow.dem.engine import ENGINES, EngineProfile, end_all_engines
from granflow.dem.errors import CampaignBusy, ConfigError, DEMError, Interrupted
from granflow.dem.files import read_result, remove_stale_tmp, write_atomic, write_json
from granflow.dem.plane import (LONGEST_DWELL, PROTOCOLS, PlaneSetup, check_bisection, check_convergence,
                                 check_protocol, check_rate, measure)

LOCK_NAME = "campaign.lock"


# --------------------------------------------------------------------------------------------------
# One measurement per kind of campaign: the function a worker runs, and the deck checks made first.


#: Per kind of campaign, the set-up fields that differ between its runs (not compared on resume).
PER_RUN = {"plane": {"thickness", "seed"}, "heap": {"length", "rate", "seed", "pile_height"}}
#: Set-up fields of how a run is cut into engine runs, not of its physics: a folder's runs may differ in
#: them (as in their rank counts), so they are not compared on resume either. A checkpointed heap differs
#: from one engine run only in its refill's random stream, restarted each segment
#: (docs/guide/dem_heap.rst, "Checkpoints").
RUN_CONTROL = {"checkpoint_interval"}


def absent_setup_value(name, recorded):
    """What a set-up field added after folders were shipped means where a folder's recorded set-up
    lacks it: freezing off (freeze_depth 0, its interval the default) and, with freezing, the freeze
    line flat per bin ("bins", the only one then); the glued base "rsa" (the only one then); the flow
    in one engine run (checkpoint_interval 0). Raises
    KeyError for any other field."""
    if name in HEAP_FREEZE_DEFAULTS:
        return HEAP_FREEZE_DEFAULTS[name]
    if name == "base":
        return "rsa"
    if name == "checkpoint_interval":
        return 0.0
    if name == "freeze_line":
        return "bins" if recorded.get("freeze_depth") else None
    raise KeyError(name)


#: The fields :func:`absent_setup_value` knows.
ABSENT_MEANS_DEFAULT = ("freeze_depth", "freeze_interval", "freeze_line", "base", "checkpoint_interval")


def setup_differs(a, b):
    """Whether two recorded set-up values differ: numbers to 1e-12 relative (as JSON gives them back,
    and as a descent's precision, rate times check interval, carries rounding noise), two NaNs alike,
    a bool only like a bool. The one rule for "same set-up": resuming, compare and sweep use it."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is not type(b) or a != b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if math.isnan(a) or math.isnan(b):
            return not (math.isnan(a) and math.isnan(b))
        return not math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0)
    return a != b


def distinct_values(values):
    """The values that differ by :func:`setup_differs`, each once, in the order first seen."""
    out = []
    for value in values:
        if all(setup_differs(value, seen) for seen in out):
            out.append(value)
    return out


def command_history(recorded, command):
    """The commands that have run into a campaign folder, each once, in the order they first ran, with
    `command` (the one running now; None from Python, which adds nothing).

    A folder grows by resumes that add lengths, rates or seeds at one set-up; campaign.json's `command`
    is the latest, `commands` this list (a folder from before the list, or with an empty one, starts it
    with its `command`).
    """
    history = recorded.get("commands")
    if not isinstance(history, list) or not all(isinstance(c, str) for c in history):
        history = []
    old = recorded.get("command")
    if not history and isinstance(old, str):
        history = [old]
    return history if command is None or command in history else [*history, command]


def recorded_profile(profile):
    """The engine profile as campaign.json records it: the family's own executables by name.

    The engine family's default binary and launcher resolve to absolute paths on the machine that ran
    (a virtual environment's lmp, /usr/bin/mpirun.openmpi): that path says nothing about the run and
    would not hold on another machine, so it is recorded as the executable's name. What the user gave
    (--binary, GRANFLOW_LAUNCHER, a config file) is recorded as given.
    """
    out = dataclasses.asdict(profile) | {"launcher": list(profile.launcher)}
    family = profile.family
    if profile.binary == family.binary:
        out["binary"] = os.path.basename(profile.binary)
    if tuple(profile.launcher) == tuple(family.launcher):
        out["launcher"] = [os.path.basename(family.launcher[0]), *family.launcher[1:]]
    return out


def _measure_plane(spec, run_dir, profile, log, resume=False):
    setup = PlaneSetup(**spec["setup"])
    return measure(setup, run_dir, profile, protocol=spec.get("protocol", "bisection"), low=spec["low"],
                   precision=spec["precision"], longest_dwell=spec.get("longest_dwell", LONGEST_DWELL),
                   rate=spec.get("rate", 1.0), log=log, resume=resume)


def _measure_heap(spec, run_dir, profile, log, resume=False):
    from granflow.dem.heap import HeapSetup, heap_experiment

    setup = HeapSetup(**spec["setup"])
    segments = f", in {len(setup.segments)} segments" if setup.checkpoint_interval else ""
    log(f"heap L={setup.length:g} d, Q={setup.rate:g} grains/s: running {setup.settle_time + setup.flow_time:g} s"
        f"{segments}")
    result = heap_experiment(setup, run_dir, profile, resume=resume, log=log if setup.checkpoint_interval else None)
    log(heap_headline(result))
    return result


def heap_headline(result):
    """One line on a finished heap run: its angle, thickness and steady start where it gives a point;
    else why it does not (:func:`granflow.report.heap_unusable_reasons`), and for one never steady,
    how to lengthen it, instead of a line of NaNs."""
    from granflow.report import heap_unusable_reasons

    reasons = heap_unusable_reasons(result)
    if reasons == ["never steady"]:
        setup = result.get("setup") if isinstance(result.get("setup"), dict) else {}
        flow = setup.get("flow_time")
        within = f" in its {flow:g} s of flow" if isinstance(flow, (int, float)) else ""
        how = ("reads its segments back and runs only the new ones" if setup.get("checkpoint_interval")
               else "runs it again from the start (it is one engine run: --checkpoint-interval makes a run lengthenable)")
        return f"not usable: never steady{within}; its command with a longer --flow-time {how}"
    line = (f"theta_heap = {result['theta_heap']:.2f} deg, R = {result['R']:.2f} d, steady from "
            f"{result['steady_start']:.2f} s, intermittent = {result['intermittent']}")
    return line + (f"; not usable: {'; '.join(reasons)}" if reasons else "")


def _check_plane(setup, profile):
    from granflow.dem.plane import DESCENT, PREPARE, PROBE

    PREPARE.check(setup, profile)
    PROBE.check(setup, profile)
    DESCENT.check(setup, profile)


def _check_heap(setup, profile):
    from granflow.dem.heap import HEAP, WEDGE_HEAP, WEDGE_HEAP_CONTINUE, check_segment_refill

    HEAP.check(setup, profile)
    check_segment_refill(setup, profile.engine)
    if setup.geometry == "wedge":
        WEDGE_HEAP.check(setup, profile, segment=setup.segments[0])
    if len(setup.segments) > 1:
        WEDGE_HEAP_CONTINUE.check(setup, profile, segment=setup.segments[1])


MEASUREMENTS = {"plane": _measure_plane, "heap": _measure_heap}
DECK_CHECKS = {"plane": _check_plane, "heap": _check_heap}


def job_key(thickness, seed):
    return f"R{thickness:g}-s{seed}"


#: Kinds of run whose finished stages an interrupted run's rerun reads back: a plane run's prepare and
#: probes, a checkpointed heap's segments (a heap without checkpoints is one engine run and starts again).
RESUMABLE = ("plane", "heap")


#: The line a resumed run's progress.log gets first.
RESUMING = "resuming the interrupted run"


def _job_record(spec):
    """What job.json holds: the run's spec without the attempt id (which every rerun changes) and the
    engine timeout (a rerun may give a longer one; it changes no stage)."""
    record = {k: v for k, v in spec.items() if k != "attempt"}
    if isinstance(record.get("profile"), dict):
        record["profile"] = {k: v for k, v in record["profile"].items() if k != "timeout"}
    return json.loads(json.dumps(record, sort_keys=True))


def resumes(record):
    """Whether a job (its spec, or the job.json it wrote) is of a kind that resumes: a plane run, or a
    checkpointed heap (:data:`RESUMABLE`)."""
    if not isinstance(record, dict) or record.get("kind") not in RESUMABLE:
        return False
    setup = record.get("setup")
    return record["kind"] != "heap" or bool(isinstance(setup, dict) and setup.get("checkpoint_interval"))


def resumable_job(spec):
    """True when the run directory holds an interrupted run of this very job (its job.json equals the
    spec), or a checkpointed heap's run of it with a flow of another length (:func:`other_flow`), of a kind that
    resumes (:func:`resumes`): then :func:`run_job` keeps it."""
    if not resumes(spec):
        return False
    try:
        recorded = json.loads((pathlib.Path(spec["run_dir"]) / "job.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return recorded == _job_record(spec) or other_flow(recorded, spec) is not None


def shorter_flow(result, spec):
    """The flow_time [s] of a finished `result` where `spec` is a checkpointed heap job of a longer flow,
    else None: such a run is lengthened (:meth:`HeapCampaign.pending`). Only the flow counts, the
    folder's set-up check compared the rest; a one-run heap's result is lengthened by a run from the
    start, a checkpointed one's by the segments after its own (:func:`other_flow`)."""
    wanted = spec.get("setup")
    if spec.get("kind") != "heap" or not isinstance(wanted, dict) or not wanted.get("checkpoint_interval"):
        return None
    try:
        before, after = float(result["setup"]["flow_time"]), float(wanted["flow_time"])
    except (KeyError, TypeError, ValueError):
        return None
    return before if before < after else None


def other_flow(recorded, spec):
    """The flow_time [s] of `recorded`, a run folder's job.json, where it is the checkpointed heap job
    `spec` but for the flow's length, else None. Its run folder is then kept: its segments of the
    same steps are the same engine runs whatever the flow (:func:`granflow.dem.heap.run_segments`
    reads them back), so a longer flow goes on after them and a shorter one reads back its own."""
    wanted = _job_record(spec)
    if wanted.get("kind") != "heap" or not isinstance(recorded, dict):
        return None
    old, new = recorded.get("setup"), wanted.get("setup")
    if not (isinstance(old, dict) and isinstance(new, dict) and new.get("checkpoint_interval")):
        return None
    try:
        before, after = float(old["flow_time"]), float(new["flow_time"])
    except (KeyError, TypeError, ValueError):
        return None
    if before == after:
        return None

    def rest(record):
        return {k: v for k, v in record.items() if k != "setup"} | {
            "setup": {k: v for k, v in record["setup"].items() if k != "flow_time"}}

    return before if rest(recorded) == rest(wanted) else None


def job_digest(record):
    """A short fingerprint of a job (its spec or the job.json it wrote): campaign.json keeps one per run
    of its command (`jobs`), so that :func:`campaign_status` can say whether a stopped run's job.json is
    that command's job, i.e. whether a rerun of the command resumes it, without the spec's set-up."""
    text = json.dumps(_job_record(record), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def job_differences(spec):
    """What keeps an interrupted run in `spec`'s run directory from resuming as this job: the names of
    the job.json entries that differ from the spec (a set-up's or the engine profile's field as
    "setup.<name>", "profile.<name>"), sorted; [] where it would resume, None where there is no job.json
    that reads (no earlier run, or one from before job.json)."""
    recorded = _read_json(pathlib.Path(spec["run_dir"]) / "job.json")
    if not isinstance(recorded, dict):
        return None
    wanted = _job_record(spec)
    missing = object()  # an entry one side lacks differs, even from None
    names = set()
    for key in set(recorded) | set(wanted):
        old, new = recorded.get(key, missing), wanted.get(key, missing)
        if isinstance(old, dict) and isinstance(new, dict):
            names |= {f"{key}.{k}" for k in set(old) | set(new) if old.get(k, missing) != new.get(k, missing)}
        elif old != new:
            names.add(key)
    return sorted(names)


def say(line):
    """Print one line of a campaign's progress in one write. The runs going at once and the runner share
    the terminal, and with unbuffered output (PYTHONUNBUFFERED) print writes the newline apart, which let
    their lines run together."""
    sys.stdout.write(f"{line}\n")
    sys.stdout.flush()


def failed_runs(keys):
    """'1 run failed (R2-s1)', '2 runs failed (R2-s1, R6-s1)': the runs a campaign or study lost."""
    return f"{len(keys)} {'run' if len(keys) == 1 else 'runs'} failed ({', '.join(keys)})"


def run_job(spec):
    """Run one measurement of a campaign; module-level so any executor can pickle it. Returns the result.

    A run directory that holds an interrupted run of the same job (:func:`resumable_job`) is kept, and
    the measurement reads back the stages that finished there (a plane run's prepare and probes: their
    inputs are compared stage by stage, see :meth:`granflow.dem.templates.DeckTemplate.finished`) and
    goes on from the first that did not (a checkpointed heap's run of a shorter flow, after its last
    segment: :func:`other_flow`); any other run directory is emptied first and the run starts from
    scratch. The result is written atomically.
    """
    profile = EngineProfile(**spec["profile"])
    key = spec["key"]
    run_dir = pathlib.Path(spec["run_dir"])
    resume = resumable_job(spec)
    before = other_flow(_read_json(run_dir / "job.json"), spec) if resume else None
    if run_dir.exists() and not resume:
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(run_dir / "job.json", _job_record(spec))
    progress = run_dir / "progress.log"

    def log(line):
        with open(progress, "a") as fh:
            fh.write(line + "\n")
        say(f"  {key}: {line}")

    if resume:
        log(f"{RESUMING}: its finished stages are read back" + (
            "" if before is None else f" (its run folder's flow was {before:g} s, this run's is "
                                      f"{spec['setup']['flow_time']:g} s)"))
    result = MEASUREMENTS[spec["kind"]](spec, run_dir, profile, log, resume=resume)
    result["key"] = key
    result["ranks"] = profile.ranks
    result["engine"] = profile.engine
    result = relative_paths(result, run_dir.parent.parent)
    write_json(pathlib.Path(spec["result_path"]), result)
    return result


def relative_paths(result, base):
    """The result with run-directory paths written relative to the campaign folder (no machine paths)."""
    base = pathlib.Path(base).resolve()

    def rel(path):
        try:
            return str(pathlib.Path(path).resolve().relative_to(base))
        except ValueError:
            return str(path)

    out = dict(result)
    if "probes" in out:
        out["probes"] = [dict(p, run_dir=rel(p["run_dir"]), **({"end_state": rel(p["end_state"])} if p.get("end_state") else {}))
                         for p in result["probes"]]
    return out


# --------------------------------------------------------------------------------------------------
# Tables: one type for every kind of campaign, written atomically, read back typed.


@dataclasses.dataclass(frozen=True)
class ResultTable:
    """A campaign's CSV table: its file name, columns, how a result becomes a row, and the row order.

    `required` are the result keys a readable result must have (a result without them is redone).
    """

    name: str
    columns: tuple
    row: object
    order: object
    required: tuple = ()

    def rows(self, results):
        return sorted((self.row(r) for r in results), key=self.order)

    def write(self, path, rows):
        """Write rows as CSV, atomically."""
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=self.columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        write_atomic(path, buffer.getvalue())


SETUP_COLUMNS = ("length", "width", "base", "base_coverage", "dwell", "ke_stop", "stop_energy", "check_interval",
                 "calm_checks", "flow_angle", "flow_time", "kick_angle", "friction", "rolling", "rolling_model", "restitution",
                 "youngs", "poisson", "density", "diameter", "dt")
CSV_NAME = "stop_angles.csv"
#: What a plane row says about its measurement (the protocol, both error parts, the thickness's
#: spread and vertical value, the base's coverage); tables and results from before these columns get
#: them from :func:`plane_defaults`.
MEASUREMENT_COLUMNS = ("protocol", "statistical_error", "systematic_error", "converged", "dwell_final",
                       "longest_dwell", "rate", "R_vertical", "thickness_std", "base_fraction")
CSV_COLUMNS = ("R_nominal", "seed", "R_measured", "theta_stop", "bracket_low", "bracket_high", "precision",
               *MEASUREMENT_COLUMNS, "n_probes", "n_grains", "n_base", "simulated_time", "wall_time", "ranks",
               "engine", "engine_version") + SETUP_COLUMNS


def plane_defaults(row):
    """A plane row (or result) completed with what rows from before the protocol columns leave out.

    Every shipped measurement before them was one bisection at one dwell on an RSA base, with
    "stopped" judged on the translational kinetic energy alone, so:
    protocol "bisection"; statistical_error half the bracket's width; systematic_error and converged
    None (unknown: not measured); dwell_final the dwell (None for a descent, which has none);
    longest_dwell and rate None (not used);
    R_vertical = R_measured / cos(theta_stop) (:func:`granflow.units.vertical_thickness`); thickness_std
    None (not measured); base "rsa"; stop_energy "translational" (kpg counted the rotational part
    only from issue 11 on, when the set-up began to record it); base_fraction from n_base, length and
    width. Values present are kept. Works on typed rows (:func:`read_table`) and on result dicts (whose thickness is
    `measured_thickness` and whose set-up is under `setup`).
    """
    from granflow.units import vertical_thickness

    out = dict(row)
    setup = row.get("setup") or row
    low, high = _num(row.get("bracket_low")), _num(row.get("bracket_high"))
    measured = _num(row.get("R_measured", row.get("measured_thickness")))
    theta = _num(row.get("theta_stop"))
    n_base, length, width = _num(row.get("n_base")), _num(setup.get("length")), _num(setup.get("width"))
    defaults = {
        "protocol": "bisection",
        "statistical_error": 0.5 * (high - low) if None not in (low, high) else None,
        "systematic_error": None, "converged": None,
        # a descent has no dwell (the angle falls continuously); a bisection's is the set-up's
        "dwell_final": None if row.get("protocol") == "descent" else _num(setup.get("dwell")),
        "longest_dwell": None, "rate": None,
        "R_vertical": float(vertical_thickness(measured, theta)) if None not in (measured, theta) else None,
        "thickness_std": None, "base": "rsa", "stop_energy": "translational",
        "base_fraction": n_base * math.pi / 4.0 / (length * width) if None not in (n_base, length, width) else None,
    }
    for name, value in defaults.items():
        if name in _SETUP_DEFAULTS and "setup" in row:
            out["setup"] = dict(out["setup"], **{name: out["setup"].get(name, value)})
        elif out.get(name) is None:
            out[name] = value
    return out


#: Set-up fields that results from before them lack (filled under a result's `setup` by plane_defaults).
_SETUP_DEFAULTS = ("base", "stop_energy")


def _num(value):
    """A table cell or result value as a float; None where it is missing or not a number."""
    try:
        return None if value is None or isinstance(value, bool) else float(value)
    except (TypeError, ValueError):
        return None


def _row(result):
    result = plane_defaults(result)
    setup = result["setup"]
    row = {
        "R_nominal": setup["thickness"], "seed": setup["seed"], "R_measured": result["measured_thickness"],
        "theta_stop": result["theta_stop"], "bracket_low": result["bracket_low"],
        "bracket_high": result["bracket_high"], "precision": result["precision"],
        "n_probes": len(result["probes"]), "n_grains": result["n_grains"], "n_base": result["n_base"],
        "simulated_time": result["simulated_time_probes"] + result["simulated_time_prepare"],
        "wall_time": result["wall_time"], "ranks": result.get("ranks", 1),
        "engine": result.get("engine", "liggghts"), "engine_version": result["engine_version"],
    }
    row.update({name: result[name] for name in MEASUREMENT_COLUMNS})
    row.update({name: setup[name] for name in SETUP_COLUMNS})
    return row


HEAP_CSV_NAME = "heap.csv"
#: Heap tables and results from before freezing: every grain free (the set-up's defaults).
HEAP_FREEZE_DEFAULTS = {"freeze_depth": 0.0, "freeze_interval": 0.25}
HEAP_SETUP_COLUMNS = ("geometry", "bed_depth", "wedge_angle", "initial_angle", "exit_height", "freeze_depth",
                      "freeze_interval", "freeze_line",
                      "pile_height", "feed_length", "feed_velocity", "settle_time", "flow_time", "base",
                      "base_coverage",
                      "friction", "rolling", "rolling_model", "restitution", "youngs", "poisson", "density",
                      "diameter", "dt")
HEAP_COLUMNS = ("length", "width", "rate", "rate_per_width", "seed", "steady", "steady_start", "intermittent",
                "theta_heap", "theta_heap_std", "theta_surface", "theta_surface_std", "theta_interface",
                "theta_interface_err", "parallel", "guard_distance", "guard_ok", "usable",
                "R", "R_std", "R_inflection", "R_vertical", "R_inflection_vertical",
                "inserted", "inserted_rate", "left_the_box", "simulated_time", "wall_time", "ranks", "segments",
                "engine", "engine_version") + HEAP_SETUP_COLUMNS


def _heap_row(result):
    row = {name: result.get(name) for name in HEAP_COLUMNS if name not in HEAP_SETUP_COLUMNS}
    row["ranks"] = result.get("ranks", 1)
    row["segments"] = result.get("segments", 1)  # engine runs of the flow: more than 1 where checkpointed
    row["engine"] = result.get("engine", "liggghts")  # results from before the column: LIGGGHTS, the only engine then
    # Results from before the reduced heap carry no geometry: they are filled boxes.
    defaults = {"geometry": "box", "bed_depth": None, "wedge_angle": None, "initial_angle": None, "exit_height": None,
                "base": absent_setup_value("base", result["setup"]), **HEAP_FREEZE_DEFAULTS}
    row.update({name: result["setup"].get(name, defaults.get(name)) for name in HEAP_SETUP_COLUMNS})
    if "freeze_line" not in result["setup"]:
        row["freeze_line"] = absent_setup_value("freeze_line", result["setup"])
    return row


#: Per kind of campaign, its table.
TABLES = {
    "plane": ResultTable(CSV_NAME, CSV_COLUMNS, _row, lambda r: (r["R_nominal"], r["seed"]),
                         required=("setup", "theta_stop", "bracket_low", "bracket_high", "measured_thickness",
                                   "probes", "n_grains", "n_base", "simulated_time_probes",
                                   "simulated_time_prepare", "wall_time", "engine_version", "precision")),
    "heap": ResultTable(HEAP_CSV_NAME, HEAP_COLUMNS, _heap_row, lambda r: (r["length"], r["rate"], r["seed"]),
                        required=("setup", "length", "width", "rate", "seed", "steady", "wall_time",
                                  "engine_version")),
}

_BOOL_COLUMNS = {"steady", "intermittent", "parallel", "guard_ok", "usable", "converged"}
_INT_COLUMNS = {"seed", "n_probes", "n_grains", "n_base", "ranks", "calm_checks", "inserted", "left_the_box",
                "segments"}
_STR_COLUMNS = {"engine", "engine_version", "rolling_model", "key", "geometry", "protocol", "base", "stop_energy",
                "freeze_line"}


def _typed(name, text):
    """A table cell back to its type: bool, int, float, str; an empty cell is None."""
    if text is None or text == "" or text == "None":
        return None
    if name in _STR_COLUMNS:
        return text
    if name in _BOOL_COLUMNS or text in ("True", "False"):
        if text not in ("True", "False"):
            raise ValueError(f"column {name}: {text!r} is not True or False")
        return text == "True"
    if name in _INT_COLUMNS:
        value = float(text)
        if not value.is_integer():
            raise ValueError(f"column {name}: {text!r} is not a whole number")
        return int(value)
    try:
        return float(text)
    except ValueError:
        return text


def read_table(path):
    """Rows of a gathered campaign table (stop_angles.csv, heap.csv) with their types.

    Booleans are bool (steady, intermittent, converged), counts and seeds int, names str, every other
    column float; an empty cell is None. A plane table from before the protocol columns gets them from
    :func:`plane_defaults` (protocol "bisection", systematic_error None: unknown); a heap table from
    before freezing gets :data:`HEAP_FREEZE_DEFAULTS` (no freezing), and one from before the freeze line
    or the base was recorded the line and the base it ran (:func:`absent_setup_value`). Raises ValueError
    naming the file and row for a cell of the wrong type.
    """
    path = pathlib.Path(path)
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        rows = []
        for number, raw in enumerate(reader, start=2):
            try:
                rows.append({name: _typed(name, text) for name, text in raw.items()})
            except ValueError as exc:
                raise ValueError(f"{path}, line {number}: {exc}") from None
        header = set(reader.fieldnames or ())
    if {"R_nominal", "theta_stop"} <= header and not set(CSV_COLUMNS) <= header:
        rows = [{name: r.get(name) for name in (*CSV_COLUMNS, *r)} for r in map(plane_defaults, rows)]
    if {"theta_heap", "rate"} <= header:
        missing = {k: v for k, v in HEAP_FREEZE_DEFAULTS.items() if k not in header}
        rows = [r | missing for r in rows]
        if "freeze_line" not in header:
            rows = [r | {"freeze_line": absent_setup_value("freeze_line", r)} for r in rows]
        if "base" not in header:
            rows = [r | {"base": absent_setup_value("base", r)} for r in rows]
    return rows


def gather(out_dir, kind="plane", warn=None):
    """Collect every readable result of a campaign into its CSV table (written atomically); returns the
    rows, typed as :func:`read_table` gives them. An unreadable result is left out with a warning."""
    out_dir = pathlib.Path(out_dir)
    table = TABLES[kind]
    results = []
    for path in sorted((out_dir / "results").glob("*.json")):
        result = read_result(path, table.required)
        if result is None:
            (warn or _warn)(f"{path} is empty, truncated or incomplete: left out of the table")
            continue
        results.append(result)
    rows = table.rows(results)
    table.write(out_dir / table.name, rows)
    return read_table(out_dir / table.name)


def _warn(message):
    warnings.warn(message, RuntimeWarning, stacklevel=3)


def completed(futures, poll=5.0):
    """Yield futures as they finish: concurrent.futures ones directly, others (submitit jobs, dask
    futures) by polling .done(), first every 0.05 s and then more slowly, up to every `poll` s."""
    if all(isinstance(f, concurrent.futures.Future) for f in futures):
        yield from concurrent.futures.as_completed(futures)
        return
    waiting, pause = list(futures), min(0.05, poll)
    while waiting:
        ready = [f for f in waiting if f.done()]
        for f in ready:
            waiting.remove(f)
            yield f
        if waiting and not ready:
            time.sleep(pause)
            pause = min(poll, pause * 1.5)


def summarize(rows):
    """One line per nominal thickness: mean over seeds, the statistical and the systematic error apart.

    Returns a list of dicts with R_nominal, R_measured (mean), theta_stop (mean of the seeds' values),
    seed_std (sample standard deviation over seeds, 0 for one seed), low / high (union of the brackets),
    error (half the width of that union), n_seeds, and:

    - statistical_error: sqrt(error^2 + seed_std^2), what the seeds and the brackets leave
      (:func:`granflow.report.plane_measurements` adds the systematic part in quadrature where it is
      known, for the error bar); [deg]
    - systematic_error: the largest of the seeds' (what the observation time still moved, for the
      converged protocol), None when any seed's is unknown (bisection, descent, old tables); [deg]
    - converged: whether every seed converged, None when any is unknown;
    - protocol (the seeds' one, or their names joined by "+"), R_vertical and thickness_std (means; None
      where unknown), base. [deg, d]

    Rows may be typed (:func:`read_table`) or text; missing protocol columns take
    :func:`plane_defaults`'s values.
    """
    out = []
    for r_nom in sorted({float(r["R_nominal"]) for r in rows}):
        group = [plane_defaults(r) for r in rows if float(r["R_nominal"]) == r_nom]
        theta = [float(r["theta_stop"]) for r in group]
        low = min(float(r["bracket_low"]) for r in group)
        high = max(float(r["bracket_high"]) for r in group)
        mean = sum(theta) / len(theta)
        std = (sum((t - mean) ** 2 for t in theta) / (len(theta) - 1)) ** 0.5 if len(theta) > 1 else 0.0
        systematic = [_num(r["systematic_error"]) for r in group]
        converged = [r["converged"] if isinstance(r["converged"], bool) else
                     {"True": True, "False": False}.get(r["converged"]) for r in group]
        out.append({
            "R_nominal": r_nom, "R_measured": sum(float(r["R_measured"]) for r in group) / len(group),
            "theta_stop": mean, "seed_std": std, "low": low, "high": high, "error": 0.5 * (high - low),
            "n_seeds": len(group), "statistical_error": math.hypot(0.5 * (high - low), std),
            "systematic_error": None if None in systematic else max(systematic),
            "converged": None if None in converged else all(converged),
            "protocol": "+".join(sorted({str(r["protocol"]) for r in group})),
            "R_vertical": _mean_or_none(r["R_vertical"] for r in group),
            "thickness_std": _mean_or_none(r["thickness_std"] for r in group),
            "base": "+".join(sorted({str(r["base"]) for r in group})),
        })
    return out


def _mean_or_none(values):
    values = [_num(v) for v in values]
    return None if not values or None in values else sum(values) / len(values)


# --------------------------------------------------------------------------------------------------
# Process hygiene: the folder's lock, the pool's workers tied to the runner, signals.


def runner_pid(folder):
    """The pid of the runner holding `folder`'s campaign.lock, or None where no runner holds it.

    Probes with a shared, non-blocking lock that is let go at once: it never blocks a runner, and
    writes nothing.
    """
    path = pathlib.Path(folder) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            text = os.pread(fd, 64, 0).decode(errors="replace").strip()
            return int(text) if text.isdigit() else -1
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _planned_keys(recorded):
    """The run keys a campaign.json asks for (empty when it names none)."""
    seeds = recorded.get("seeds") or []
    if recorded.get("kind") == "heap":
        return [f"L{length:g}-Q{rate:g}-s{seed}" for length in recorded.get("lengths") or []
                for rate in recorded.get("rates") or [] for seed in seeds]
    return [job_key(float(r), seed) for r in recorded.get("thicknesses") or [] for seed in seeds]


#: The shortest engine run whose loop time :func:`_recent_pace` takes into the pace of what follows. [steps]
PACE_MIN_STEPS = 1000
#: The wall time of the latest engine runs :func:`_recent_pace` averages over, at least: a frozen heap's
#: flow interval takes minutes, so one slowed by other work beside it (a test suite) weighs little. [s]
PACE_WINDOW = 600.0


def _tail(path, size=65536):
    try:
        with open(path, "rb") as fh:
            fh.seek(max(0, path.stat().st_size - size))
            return fh.read().decode(errors="replace").splitlines()
    except OSError:
        return []


def _last_step(path):
    """The step of the last thermo line (:func:`~granflow.dem.parsers.thermo_step`) in the tail of an
    engine's output file, or None."""
    from granflow.dem.parsers import thermo_step

    for line in reversed(_tail(path)):
        step = thermo_step(line)
        if step is not None:
            return step
    return None


#: How far back `dem status` looks for the change of the grains in a heap's box. [s]
BALANCE_WINDOW = 0.1


def _grains_balance(lines, dt, window=BALANCE_WINDOW):
    """(grains in the box, their change per simulated second) from a heap deck's thermo lines
    (step, atoms, flowing grains, ...): between the last line and the one about `window` before it
    (the earliest the lines hold if they reach back less far). None without two lines apart. [-, 1/s]

    A steady heap loses what it is fed: the change is near zero. An eroding one (started steeper than
    its steady angle) loses grains, a building one (started shallower) gains them.
    """
    from granflow.dem.parsers import thermo_step

    rows = []
    for line in lines:
        words = line.split()
        step = thermo_step(line)
        if step is not None and len(words) >= 3 and words[1].isdigit():  # the deck's atoms column
            try:
                rows.append((step, float(words[2])))
            except ValueError:
                continue
    if len(rows) < 2:
        return None
    step, grains = rows[-1]
    back = [r for r in rows if r[0] <= step - window / dt]
    first = back[-1] if back else rows[0]
    if first[0] >= step:
        return None
    return grains, (grains - first[1]) / ((step - first[0]) * dt)


#: The most of an engine's output :func:`_loop_runs` reads back, from its end. [bytes]
PACE_MAX_READ = 1 << 24


def _loop_runs(path, wanted=PACE_WINDOW):
    """(steps, loop time [s], last step or None) of the engine runs of at least PACE_MIN_STEPS steps that
    an engine's output reports ("Loop time of T on P procs for N steps", both engines; the last step is
    that of the thermo line before it, :func:`~granflow.dem.parsers.parse_timing`), latest first: the latest ones whose
    loop times add up to `wanted`, or all the output holds. The output is read back from its end in
    growing pieces, up to PACE_MAX_READ (a long run's thermo lines push the last loop line far back)."""
    from granflow.dem.parsers import parse_timing

    size = 65536
    while True:
        runs = [(run["steps"], run["loop"], run["last_step"])
                for run in reversed(parse_timing("\n".join(_tail(path, size)) + "\n"))
                if run["steps"] >= PACE_MIN_STEPS and run["loop"] > 0.0]
        if sum(loop for _, loop, _ in runs) >= wanted:
            return runs
        try:
            whole = size >= path.stat().st_size
        except OSError:
            return runs
        if whole or size >= PACE_MAX_READ:
            return runs
        size *= 8


def _recent_pace(paths, window=PACE_WINDOW, since=None):
    """Steps per wall second of the latest finished engine runs in the outputs at `paths` (latest output
    first), over the latest of them whose loop times add up to `window` [s] (all there are if less);
    None before one has finished. With `since` [step], only the runs that began at or after it count
    (a run whose last step is not known counts): the flow's pace without the bed's settling before it."""
    steps = loop = 0.0
    for path in paths:
        for n, seconds, last in _loop_runs(path, window - loop):
            if since is not None and last is not None and last - n < since:
                return steps / loop if loop > 0.0 else None
            steps, loop = steps + n, loop + seconds
            if loop >= window:
                return steps / loop
    return steps / loop if loop > 0.0 else None


def _engine_progress(run_dir):
    """A heap run's progress from its deck's step counts and its engine's output, as a dict; None if
    unknown: step (the last one logged), steps (in all), flow_from (the step its flow begins after: the
    bed's settling and relaxing come first), pace [steps/s or None], pace_before_flow (True where the
    flow has begun and the pace is still that of the runs before it) and, during the flow, grains and
    grains_rate (:func:`_grains_balance`, where the thermo lines give them).
    A checkpointed heap's totals are its first segment's settle and relax (its params) and its job's
    flow_time (job.json: no segment records the whole flow's, which a rerun may lengthen), its step (the
    restart keeps the step count) in its latest segment's logs.

    Reads the engine's log and its captured stdout and takes the more advanced: with several MPI ranks
    the engine flushes its log rarely, its stdout as it goes. The pace [steps/s] is the latest finished
    engine runs' over PACE_WINDOW of their wall time (:func:`_recent_pace`; a frozen heap's flow runs in
    intervals, each one reported), None before one: the settling of a full pour is slower per step than
    the flow, so the average since the start misleads, and once a flow run has finished the pace is the
    flow's runs' alone (the bed's settling and relaxing left out).
    """
    from granflow.dem.engine import ENGINES, STDOUT_NAME
    from granflow.dem.heap import segment_folders

    # A checkpointed heap: settle and relax in its first segment's params, the flow in its job.json;
    # step and pace in its latest segment that logged any (the one just begun may not have yet), the
    # pace from an earlier one if need be.
    segments = segment_folders(run_dir)
    params = (segments[0] if segments else run_dir) / "params.json"
    try:
        deck = json.loads(params.read_text())["deck"]
        flow = int(deck["flow_steps"])
        if segments:
            job = json.loads((run_dir / "job.json").read_text())["setup"]
            flow = max(1, round(float(job["flow_time"]) / float(job["dt"])))
        total = sum(int(deck[k]) for k in ("settle_steps", "relax_steps")) + flow
    except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
        return None
    names = sorted({family.log_name for family in ENGINES.values()} | {STDOUT_NAME})
    logged = []  # (folder, its most advanced output's name, that output's last step), latest first
    for folder in reversed(segments) if segments else [run_dir]:
        found = [(step, name) for step, name in ((_last_step(folder / n), n) for n in names) if step is not None]
        if found:
            step, name = max(found)
            logged.append((folder, name, step))
    if not logged:
        return None
    folder, name, step = logged[0]
    flow_from = total - flow
    out = {"step": step, "steps": total, "flow_from": flow_from}
    outputs = [f / n for f, n, _ in logged]
    if step > flow_from:
        # the flow's runs alone once one has finished: the settling before it is slower per step
        out["pace"] = _recent_pace(outputs, since=flow_from)
        out["pace_before_flow"] = out["pace"] is None
        try:
            balance = _grains_balance(_tail(folder / name), float(deck["dt"]))
        except (KeyError, TypeError, ValueError):
            balance = None
        if balance is not None:
            out["grains"], out["grains_rate"] = balance
    if out.get("pace") is None:
        out["pace"] = _recent_pace(outputs)
    return out


def _logged_progress(run_dir):
    """What a running run's progress.log says (:func:`run_job` writes it): its last line (`last`), the
    probes it has run (`probes`, a plane run's), and, for a run whose engine progress is not read (a
    plane run's), `elapsed` since its preparation began [s]; a plane run still preparing says so. A
    resumed run (`resumed` True) counts from its rerun: the probes logged since (the ones read back
    are logged again), elapsed since the rerun began (its job.json). Empty for a run with neither."""
    out = {}
    lines = [line for line in _tail(run_dir / "progress.log") if line.strip()]
    resumed = [i for i, line in enumerate(lines) if line.startswith(RESUMING)]
    if resumed:  # a rerun logs the stages it reads back again: count from its start, time this runner
        lines, out["resumed"] = lines[resumed[-1] + 1:], True
    try:
        started = run_dir / ("job.json" if resumed else "prepare/params.json")
        out["elapsed"] = max(0.0, time.time() - started.stat().st_mtime)
    except OSError:
        pass
    if lines:
        out |= {"last": lines[-1].strip(), "probes": sum(line.startswith("probe ") for line in lines)}
    elif out:
        out |= {"last": "preparing the layer (settle, kick, flow)", "probes": 0}
    return out


def campaign_status(folder):
    """Where a campaign folder stands, read from its files alone (nothing is written, nothing waits).

    Returns
    -------
    dict
        folder, kind, command, runner (the pid holding the folder, or None), and runs: one dict per run
        campaign.json asks for (and any other the folder holds: a result, a failure or a run folder of an
        earlier command, marked earlier_command), in order, with key, state ("done",
        "failed", "running" when a runner holds the folder and the run has started, "waiting" when a
        runner holds the folder but the run was stopped before it took it (its job.json is older than
        the lock: the runner has not reached it yet), "stopped" when it started but no runner holds the
        folder now, "to lengthen" for a checkpointed heap whose result
        has a shorter flow than the command's, with lengthens_from its flow_time [s], "to run"), for a
        finished heap run usable (whether its result is a point) and, where not, not_usable (why:
        :func:`granflow.report.heap_unusable_reasons`), for a stopped or waiting run that resumes
        (:func:`resumable_job`) finished_stages (what a rerun reads back, if its inputs are unchanged:
        for a checkpointed heap the segments :func:`granflow.dem.heap.readable_segments` counts; a
        stopped run without it is redone from scratch), unread_stages where stages finished but the
        rerun reads none of them back, unreadable_result (True where its result file does not read as
        a result: it is not done, and a rerun sets the file aside), and same_job (False where its
        job.json is not the job campaign.json's command asks for, so that a rerun of that command
        starts it anew; absent where campaign.json does not say), and for a running
        heap run step, steps, flow_from, elapsed [s] (since its deck was written) and pace [steps/s, the latest
        finished engine runs', or None: :func:`_recent_pace`] where its engine log says, and during the
        flow pace_before_flow, grains (in the box) and grains_rate (their change per simulated second):
        :func:`_engine_progress`; for a
        running run that has logged progress, last (its progress log's last line), probes (a plane
        run's so far) and a plane run's elapsed [s].

    Raises
    ------
    ValueError
        `folder` holds no readable campaign.json.
    """
    folder = pathlib.Path(folder)
    if not (folder / "campaign.json").is_file():
        raise ValueError(f"{folder}: not a campaign folder (no campaign.json)")
    try:
        recorded = json.loads((folder / "campaign.json").read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{folder}/campaign.json does not read: {exc}") from None
    if not isinstance(recorded, dict):
        raise ValueError(f"{folder}: campaign.json is not a campaign description")
    runner = runner_pid(folder)
    results, runs = folder / "results", folder / "runs"
    keys = _planned_keys(recorded)
    planned = set(keys)
    found = {p.name[:-len(".json")] for p in results.glob("*.json")} if results.is_dir() else set()
    found |= {p.name[:-len(".error.txt")] for p in results.glob("*.error.txt")} if results.is_dir() else set()
    found |= {p.name for p in runs.iterdir() if p.is_dir()} if runs.is_dir() else set()  # an earlier command's
    keys += sorted(found - set(keys))
    out = []
    for key in keys:
        run = {"key": key}
        if planned and key not in planned:
            run["earlier_command"] = True  # a run folder or result of another command into the folder
        run_dir = runs / key
        result_here = (results / f"{key}.json").exists()
        if result_here and not _reads_as_result(results / f"{key}.json", recorded):
            run["unreadable_result"] = True  # the runner sets it aside and runs the run again (pending)
            result_here = False
        before = (_result_flow_shorter(results / f"{key}.json", recorded)
                  if key in planned and result_here else None)
        if before is not None:
            run["lengthens_from"] = before
        started = before is not None and _started_since(run_dir, results / f"{key}.json")
        if result_here and before is None:
            run["state"] = "done"
            if recorded.get("kind") == "heap":
                _add_usability(run, results / f"{key}.json")
        elif _failed_last(results / f"{key}.error.txt", run_dir):
            run["state"] = "failed"
            _rerun_reads_back(run, run_dir, recorded)
        elif before is not None and not (started and runner is not None):
            run["state"] = "to lengthen"  # its result stands until the lengthened run replaces it
            if run_dir.is_dir():
                _rerun_reads_back(run, run_dir, recorded)
        elif run_dir.is_dir() and any(run_dir.iterdir()):
            # The runner runs what campaign.json asks for: another command's run folder is not its own.
            active = runner is not None and (key in planned or not planned)
            # "waiting": the runner has not reached it yet, and goes on with it in turn
            run["state"] = ("stopped" if not active else "waiting" if _stopped_before_runner(run_dir, folder)
                            else "running")
            if run["state"] != "running":
                _rerun_reads_back(run, run_dir, recorded)
            if run["state"] == "running":
                progress = _engine_progress(run_dir)
                if progress is not None:
                    run.update(progress)
                    # A resumed checkpointed heap's time since its start would mislead; its bed is made in
                    # its first segment, from that segment's start.
                    params = run_dir / "params.json"
                    if (run_dir / "segment-01").is_dir():
                        params = run_dir / "segment-01" / "params.json" if run["step"] <= run["flow_from"] else None
                    if params is not None:
                        run["elapsed"] = max(0.0, time.time() - params.stat().st_mtime)
                run.update(_logged_progress(run_dir))
        elif (results / f"{key}.error.txt").exists():
            run["state"] = "failed"
        else:
            run["state"] = "to run"
        out.append(run)
    return {"folder": str(folder), "kind": recorded.get("kind", "plane"), "command": recorded.get("command"),
            "runner": runner, "runs": out}


def _reads_as_result(path, recorded):
    """Whether the result file at `path` reads as its campaign's runner reads it (with the columns its
    kind requires); one that does not is set aside and redone by the next run of the command."""
    table = TABLES.get(recorded.get("kind", "plane"))
    return table is None or read_result(path, table.required) is not None


def _add_usability(run, path):
    """Add to a finished heap run's status whether its result is a point (usable) and, where it is not,
    why (not_usable: :func:`granflow.report.heap_unusable_reasons`, as Fig. 3 and the tables judge it)."""
    from granflow.report import heap_unusable_reasons

    reasons = heap_unusable_reasons(_read_json(path))  # it reads as a heap result: _reads_as_result
    run["usable"] = not reasons
    if reasons:
        run["not_usable"] = reasons


def _result_flow_shorter(path, recorded):
    """The flow_time [s] of the result at `path` where the folder's command (campaign.json) asks a
    checkpointed heap's longer one, so that its rerun lengthens the run; else None."""
    return shorter_flow(_read_json(path), {"kind": recorded.get("kind"), "setup": recorded.get("setup")})


def _stopped_before_runner(run_dir, folder):
    """Whether a started run was last (re)started before the runner now holding the folder took it: its
    job.json, which every start writes (:func:`run_job`), is older than the lock the runner wrote its
    pid into. Such a run was stopped, and the runner has not reached it yet. False where either file is
    missing (folders from before job.json: the run counts as running, as it did)."""
    try:
        return (run_dir / "job.json").stat().st_mtime < (pathlib.Path(folder) / LOCK_NAME).stat().st_mtime
    except OSError:
        return False


def _started_since(run_dir, result_path):
    """Whether the run folder's job.json was written after the result (a rerun has begun on it)."""
    try:
        return (run_dir / "job.json").stat().st_mtime > result_path.stat().st_mtime
    except OSError:
        return False


def _rerun_reads_back(run, run_dir, recorded):
    """Add to a stopped or failed run's status what a rerun of the folder's command keeps of it: its
    finished_stages where its job resumes, and `same_job` (whether its job.json is the command's job, by
    campaign.json's `jobs`; absent where the folder does not say: older folders, another command's runs)."""
    job = _read_json(run_dir / "job.json")
    if not isinstance(job, dict):
        return
    job = {"kind": recorded.get("kind", "plane")} | job
    if not resumes(job):
        return
    records = _finished_stages(run_dir)
    readable = _readable_heap_segments(job, run_dir, recorded)
    run["finished_stages"] = records if readable is None else readable
    if records and not run["finished_stages"]:
        run["unread_stages"] = records  # finished, but none is one the rerun reads back
    jobs = recorded.get("jobs")
    if isinstance(jobs, dict) and isinstance(jobs.get(run["key"]), str):
        run["same_job"] = job_digest(job) == jobs[run["key"]]
        planned = _under_planned_flow(job.get("setup"), recorded)
        if not run["same_job"] and planned != job.get("setup"):
            # A checkpointed heap's run of another flow: the command's job but for it, which it goes on in.
            other = job | {"setup": planned}
            if job_digest(other) == jobs[run["key"]] and other_flow(job, other) is not None:
                run["same_job"] = True


def _under_planned_flow(setup, recorded):
    """A job's set-up dict with the flow_time of the folder's command (campaign.json's set-up), where
    both are there; else `setup` itself."""
    planned = recorded.get("setup")
    if isinstance(setup, dict) and isinstance(planned, dict) and "flow_time" in planned:
        return setup | {"flow_time": planned["flow_time"]}
    return setup


def _readable_heap_segments(job, run_dir, recorded):
    """How many segments a rerun of the folder's command reads back from a checkpointed heap's run
    folder (:func:`granflow.dem.heap.readable_segments`, under campaign.json's flow_time: a lengthened
    run's restart-less last segment of its shorter flow runs again); None for another kind of run, or
    where the job's set-up or engine does not read."""
    from granflow.dem.heap import HeapSetup, readable_segments

    setup = _under_planned_flow(job.get("setup"), recorded)
    if job.get("kind") != "heap" or not isinstance(setup, dict) or not setup.get("checkpoint_interval"):
        return None
    try:
        profile = EngineProfile(**job["profile"]) if isinstance(job.get("profile"), dict) else None
        return readable_segments(HeapSetup(**setup), run_dir, profile)
    except (ConfigError, TypeError, ValueError, KeyError):
        return None


def _count(n, noun):
    """'1 probe', '2 probes': a count and its noun, plural unless the count is one."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _failed_last(error, run_dir):
    """Whether a run's last attempt failed: its error file is there, and its run folder is gone or has
    logged nothing since (a rerun's first line in progress.log comes after the error it retries; while
    a runner works on the others, a failed run waits for the next rerun)."""
    try:
        failed_at = error.stat().st_mtime
    except OSError:
        return False
    progress = run_dir / "progress.log"
    try:
        return (progress if progress.exists() else run_dir).stat().st_mtime <= failed_at
    except OSError:
        return True  # no run folder: nothing ran since


def _read_json(path):
    """A JSON file's content, or None where it is missing or does not read."""
    try:
        return json.loads(pathlib.Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None


def _finished_stages(run_dir):
    """How many stages of a resumable run finished in `run_dir` (a plane run's prepare and probes, a
    checkpointed heap's segments: their result.json)."""
    return sum(1 for path in run_dir.rglob("result.json")
               if path.parent != run_dir and read_result(path) is not None)  # stage folders' only


def status_text(status):
    """:func:`campaign_status` as lines: a summary (with a heap folder's usable count), then one line
    per run not done and per finished heap run that is not usable."""
    counts = {}
    for run in status["runs"]:
        counts[run["state"]] = counts.get(run["state"], 0) + 1
    order = ("done", "running", "waiting", "stopped", "to lengthen", "to run", "failed")
    parts = [f"{counts[s]} {s}" for s in order if s in counts]
    judged = [run for run in status["runs"] if "usable" in run]
    if judged:  # a heap folder's finished runs: how many give a point
        parts[0] += f", {sum(run['usable'] for run in judged)} of them usable"
    summary = ", ".join(parts) or "no runs"
    runner = f"runner pid {status['runner']}" if status["runner"] is not None else "no runner"
    lines = [f"{status['folder']}: {status['kind']}, {len(status['runs'])} runs: {summary} ({runner})"]
    for run in status["runs"]:
        if run["state"] == "done":
            if run.get("not_usable"):
                lines.append(f"  {run['key']}: done, not usable: {'; '.join(run['not_usable'])}")
            continue
        text = f"  {run['key']}: {run['state']}"
        if run.get("unreadable_result"):
            text += (" (its result file is empty, truncated or incomplete: a rerun of the command sets it "
                     "aside and runs it again)")
        if run["state"] == "to lengthen":
            text += (f" (its result, which stands till then, has {run['lengthens_from']:g} s of flow; the "
                     "command asks a longer one)")
            if "finished_stages" not in run:
                text += "; no segment of it is here: a rerun of its command runs it from the start"
        if "step" in run and run["steps"] > 0:
            share = min(1.0, run["step"] / run["steps"])
            text += f", step {run['step']} of {run['steps']} ({share:.0%})"
            flow_from = run.get("flow_from")
            making_bed = flow_from and run["step"] <= flow_from and not run.get("pace")
            if making_bed or run.get("pace_before_flow"):
                # Its bed settles slower per step than its flow runs: no estimate of the whole run yet.
                if making_bed and run["step"] > 0 and "elapsed" in run:
                    text += (f", making its bed (its first {flow_from} steps): about "
                             f"{run['elapsed'] * (flow_from - run['step']) / run['step'] / 60.0:.0f} min left of it")
                text += "; the whole run's time left shows once its flow has run an interval"
            elif run.get("pace"):
                text += f", about {max(0, run['steps'] - run['step']) / run['pace'] / 60.0:.0f} min left at its recent pace"
            elif share > 0.02 and "elapsed" in run:
                text += f", about {run['elapsed'] * (1.0 - share) / share / 60.0:.0f} min left"
            if "grains" in run:
                text += (f"; {run['grains']:.0f} grains in the box, {run['grains_rate']:+.0f} per simulated s "
                         f"over the last {BALANCE_WINDOW:g} s (near 0 once steady)")
        elif run["state"] == "waiting":
            n = run.get("finished_stages", 0)
            text += " (stopped before this runner took the folder; it has not reached it yet)"
            if run.get("same_job") is False or not n:
                text += ": it starts it again in turn"
            else:
                text += f": in turn it goes on after its {_count(n, 'finished stage')}"
        elif "finished_stages" in run:
            n = run["finished_stages"]
            if not n and run.get("unread_stages"):
                text += (f"; a rerun starts it again (none of its {_count(run['unread_stages'], 'finished stage')} "
                         "is one the rerun reads back)")
            elif not n:
                text += "; a rerun starts it again (no stage had finished)"
            elif run.get("same_job") is False:
                text += (f"; a rerun of its command starts it anew: it ran with another job than the command's "
                         f"(its {_count(n, 'finished stage')} would not be read back; the rerun's log names "
                         f"what differs)")
            elif run.get("earlier_command"):
                text += (f"; not in the folder's last command: a rerun of the command that ran it goes on "
                         f"after its {_count(n, 'finished stage')}")
            else:
                text += f"; a rerun of its command goes on after its {_count(n, 'finished stage')}"
        elif "last" in run:
            if "elapsed" in run:
                text += f" for {run['elapsed'] / 60.0:.0f} min{' since it was resumed' if run.get('resumed') else ''}"
            if run["probes"]:
                text += f", {_count(run['probes'], 'probe')} so far"
            text += f"; last: {run['last']}"
        lines.append(text)
    return "\n".join(lines)


class CampaignLock:
    """An exclusive lock on a campaign folder (fcntl.flock on campaign.lock, which holds the pid)."""

    def __init__(self, folder):
        self.folder = pathlib.Path(folder)
        self.path = self.folder / LOCK_NAME
        self._fd = None

    def acquire(self):
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise CampaignBusy(f"campaign folder {self.folder} is in use by another runner (pid {holder}); "
                               "wait for it to end or stop it") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        os.fsync(fd)
        os.set_inheritable(fd, False)
        self._fd = fd
        return self

    def release(self):
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


_PR_SET_PDEATHSIG = 1


def _worker_init(parent_pid):
    """Pool worker set-up: die with the runner (kernel parent-death signal and a watchdog on its pid),
    and on SIGTERM end the engine it started before exiting."""

    def on_term(signum, frame):
        end_all_engines()
        os._exit(128 + signum)

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass  # not Linux: the watchdog below still ends the worker

    def watchdog():
        while True:
            if os.getppid() != parent_pid:
                end_all_engines()
                os._exit(1)
            time.sleep(0.5)

    if os.getppid() != parent_pid:  # the runner died before the worker started
        os._exit(1)
    threading.Thread(target=watchdog, name="granflow-watchdog", daemon=True).start()


def _end_pool(executor, grace=8.0):
    """Terminate a process pool's workers (each ends its engine first) and wait for them."""
    processes = list(getattr(executor, "_processes", {}).values()) if executor is not None else []
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    deadline = time.monotonic() + grace
    for proc in processes:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)
    executor.shutdown(wait=False, cancel_futures=True)


class _Signals:
    """While active, SIGTERM and SIGINT raise Interrupted in the main thread."""

    def __enter__(self):
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._old[sig] = signal.signal(sig, self._raise)
        return self

    @staticmethod
    def _raise(signum, frame):
        raise Interrupted(signum)

    def __exit__(self, *exc):
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


def _check_positive_int(name, value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{name} = {value!r} must be an integer >= 1")


def _check_values(name, values, positive=True):
    values = tuple(values)
    if not values:
        raise ConfigError(f"{name}: give at least one value")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
            raise ConfigError(f"{name}: {v!r} must be a positive finite number")
    if len(set(values)) != len(values):
        raise ConfigError(f"{name}: {list(values)} has repeated values")
    return values


# --------------------------------------------------------------------------------------------------
# The runner, shared by every kind of campaign.


class Runner:
    """What plane and heap campaigns share: validation, job specs, resuming, the lock, the executor
    loop with signal handling, the table. A subclass sets `kind`, builds `self.setups` (key -> set-up)
    and says `options`, `describe` and `headline`.

    `command`, None unless set (the CLI sets the command line that runs it), is recorded in
    campaign.json with every command that has run into the folder (:func:`command_history`)."""

    kind = ""
    command = None

    def options(self):
        return {}

    def describe(self):
        return {}

    @property
    def table(self):
        return TABLES[self.kind]

    def check(self):
        """Every set-up against its decks, before anything runs (ConfigError on the first that cannot run)."""
        for key, setup in self.setups.items():
            try:
                DECK_CHECKS[self.kind](setup, self.profile)
            except ConfigError as exc:
                raise ConfigError(f"run {key}: {exc}") from None

    def specs(self):
        return [{
            "key": key, "kind": self.kind, "setup": setup.to_dict(), "profile": dataclasses.asdict(self.profile),
            "run_dir": str(self.out_dir / "runs" / key), "result_path": str(self.out_dir / "results" / f"{key}.json"),
        } | self.options() for key, setup in self.setups.items()]

    def _check_same_engine(self):
        """ConfigError if this folder's campaign.json says it was run with another engine (one table, one engine)."""
        try:
            before = json.loads((self.out_dir / "campaign.json").read_text())["profile"]["engine"]
        except (OSError, ValueError, KeyError, TypeError):
            return
        if before != self.profile.engine:
            raise ConfigError(f"campaign folder {self.out_dir} was run with engine = {before!r}, not "
                              f"{self.profile.engine!r}: use another --out for another engine")

    def _check_same_setup(self):
        """ConfigError if this folder's campaign.json records another set-up (a time step, the grains, a
        footprint...) than this campaign's: resuming would mix two set-ups in one table. Fields set run
        by run (:data:`PER_RUN`), run control (:data:`RUN_CONTROL`) and those the folder does not record
        (older folders) are not compared,
        except those of :data:`ABSENT_MEANS_DEFAULT`, which the folder ran at their default; the plane's
        stop_energy has its own check, with its default for older folders. A folder whose campaign.json
        records no set-up (round 1's) is compared with the set-up its first readable result records."""
        recorded = self._recorded().get("setup")
        if not isinstance(recorded, dict):
            recorded = next(iter(self._result_setups()), None)
        if not isinstance(recorded, dict):
            return
        for name, value in self.setup.to_dict().items():
            if name in PER_RUN[self.kind] or name in RUN_CONTROL or name == "stop_energy":
                continue
            if name not in recorded:
                # A field newer than the folder: the folder ran as absent_setup_value says (freezing off;
                # with freezing, the freeze line flat per bin).
                if name in ABSENT_MEANS_DEFAULT and setup_differs(absent_setup_value(name, recorded), value):
                    hint = (" (give --freeze-line bins to resume it)" if name == "freeze_line" else "")
                    raise ConfigError(f"campaign folder {self.out_dir} was run before {name} existed (as "
                                      f"{absent_setup_value(name, recorded)!r}), not {value!r}: use another "
                                      f"--out{hint}")
                continue
            if setup_differs(recorded[name], value) and not self._lengthens(name, recorded[name], value):
                raise ConfigError(f"campaign folder {self.out_dir} was run with {name} = {recorded[name]!r}, not "
                                  f"{value!r}: give the same value to resume it{self._change_hint(name)}, or use "
                                  "another --out")

    def _result_setups(self):
        """The set-up every readable result of the folder records (results/*.json, by name)."""
        found = []
        for path in sorted((self.out_dir / "results").glob("*.json")):
            result = read_result(path, ("setup",))
            if result is not None and isinstance(result["setup"], dict):
                found.append(result["setup"])
        return found

    def _lengthens(self, name, recorded, value):
        """Whether the set-up field `name`, `recorded` in the folder, may become `value` in it (a
        checkpointed heap's flow_time may grow: :class:`HeapCampaign`)."""
        return False

    def _readable_stages(self, spec):
        """How many finished stages a resumed run of `spec` goes on after (its stage folders' records)."""
        return _finished_stages(pathlib.Path(spec["run_dir"]))

    def _change_hint(self, name):
        """What else than the same value the folder takes for the field `name` (text after the refusal's
        "give the same value to resume it")."""
        return ""

    def _check_folder(self, setup=True):
        """ConfigError if this folder was started with what its one table cannot mix: the engine, and
        (`setup`) the set-up."""
        self._check_same_engine()
        if setup:
            self._check_same_setup()

    def _recorded(self):
        """This folder's campaign.json, or {} when there is none (or it does not read)."""
        try:
            recorded = json.loads((self.out_dir / "campaign.json").read_text())
        except (OSError, ValueError):
            return {}
        return recorded if isinstance(recorded, dict) else {}

    def pending(self, warn=None):
        """Specs without a readable result. An unreadable result file is set aside (as
        `<key>.json.unreadable`) with a warning naming it, and its run is done again."""
        todo = []
        for spec in self.specs():
            path = pathlib.Path(spec["result_path"])
            if not path.exists():
                todo.append(spec)
                continue
            if read_result(path, self.table.required) is None:
                (warn or _warn)(f"{path} is empty, truncated or incomplete: its run is done again")
                os.replace(path, path.with_name(path.name + ".unreadable"))
                todo.append(spec)
        return todo

    def run(self, executor=None, workers=None, log=say):
        """Run what is not done yet; returns the gathered rows (typed).

        Failures are reported and listed in `self.failed`, never recorded as results. SIGTERM/SIGINT end
        the pool (workers and engines), save the table, and raise Interrupted.

        Raises
        ------
        ConfigError
            A bad option (workers, a set-up the decks cannot run), before anything runs.
        CampaignBusy
            Another runner holds the folder.
        SetupError, Interrupted
        """
        if executor is None:
            _check_positive_int("workers", 1 if workers is None else workers)
        self.check()
        self.profile.check()
        self.failed = []
        with CampaignLock(self.out_dir), _Signals():
            self._check_folder()
            results = self.out_dir / "results"
            results.mkdir(parents=True, exist_ok=True)
            remove_stale_tmp(results)
            recorded = self._recorded()
            command = self.command if self.command is not None else recorded.get("command")
            write_json(self.out_dir / "campaign.json", self.describe() | {
                "kind": self.kind, "profile": recorded_profile(self.profile),
                "command": command, "commands": command_history(recorded, self.command),
                "jobs": {spec["key"]: job_digest(spec) for spec in self.specs()},
            })
            warn = (lambda message: log(f"warning: {message}"))
            todo = self.pending(warn)
            total = len(self.setups)
            done = total - len(todo)
            log(f"campaign {self.out_dir}: {_count(total, 'run')}, {done} already done, {len(todo)} to run")
            for spec in todo:
                run_dir = pathlib.Path(spec["run_dir"])
                done_before = read_result(pathlib.Path(spec["result_path"]), self.table.required)
                before = shorter_flow(done_before, spec) if done_before is not None else None
                if before is not None:
                    text = f"  {spec['key']}: its flow is lengthened from {before:g} s to {spec['setup']['flow_time']:g} s"
                    n = _finished_stages(run_dir) if run_dir.is_dir() else 0
                    if resumable_job(spec):
                        kept = self._readable_stages(spec)
                        text += (f"; goes on after its {_count(kept, 'finished stage')}" if kept else
                                 "; none of its segments is this flow's: it runs from the start")
                    elif n and resumes(spec):
                        changed = [c for c in (job_differences(spec) or []) if c != "setup.flow_time"]
                        why = f"ran with other {', '.join(changed)}" if changed else "has no job.json that reads"
                        text += f"; its run folder {why}: it runs from the start ({_count(n, 'finished stage')} not read back)"
                    else:
                        text += "; no segment of it is here to go on from: it runs from the start"
                    log(text)
                elif resumable_job(spec):
                    n = self._readable_stages(spec)
                    log(f"  {spec['key']}: interrupted; goes on after its {_count(n, 'finished stage')}")
                elif resumes(spec) and run_dir.is_dir() and (n := _finished_stages(run_dir)):
                    # Say so before its finished stages go: a changed --ranks, say, starts it anew.
                    changed = job_differences(spec)
                    why = f"ran with other {', '.join(changed)}" if changed else "has no job.json that reads"
                    log(f"  {spec['key']}: its interrupted run {why}: it starts anew "
                        f"({_count(n, 'finished stage')} not read back)")
            own = executor is None and bool(todo)
            if own:
                context = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
                executor = concurrent.futures.ProcessPoolExecutor(
                    max_workers=workers or 1, mp_context=context, initializer=_worker_init,
                    initargs=(os.getpid(),))
            futures = {}
            try:
                start = time.perf_counter()
                # A fresh attempt id: executors that cache by argument (dask's pure tasks) run a rerun anew.
                attempt = f"{os.getpid()}-{time.time_ns()}"
                futures = {executor.submit(run_job, spec | {"attempt": attempt}): spec for spec in todo}
                finished = 0
                for future in completed(futures):
                    spec = futures[future]
                    finished += 1
                    left = (time.perf_counter() - start) / finished * (len(todo) - finished)
                    try:
                        result = future.result()
                    except Exception as exc:  # a failed run, a lost worker, a cluster job that died
                        self._record_failure(spec, exc)
                        log(f"[{done + finished}/{total}] {spec['key']} FAILED: {_one_line(exc)}")
                        continue
                    log(f"[{done + finished}/{total}] {spec['key']}: {self.headline(result)}; "
                        f"about {left:.0f} s left")
                    if finished < len(todo):  # the table follows each result: plot it while the rest run
                        try:
                            gather(self.out_dir, self.kind, warn)
                        except Exception as exc:  # the runs go on; the end gathers again, and says so there
                            log(f"warning: the table was not rewritten after {spec['key']}: {_one_line(exc)}")
            except BaseException:
                if own:
                    _end_pool(executor)
                else:
                    for future in futures:
                        future.cancel()
                own = False
                gather(self.out_dir, self.kind, warn)
                raise
            finally:
                if own:
                    executor.shutdown()
            rows = gather(self.out_dir, self.kind, warn)
        if self.failed:
            log(f"{failed_runs(self.failed)}; rerun the same command to retry them")
        return rows

    def _record_failure(self, spec, exc):
        self.failed.append(spec["key"])
        if isinstance(exc, DEMError):
            text = exc.details()
        else:
            text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        write_atomic(pathlib.Path(spec["result_path"]).with_suffix(".error.txt"), text + "\n")


def _one_line(exc):
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}" if not isinstance(exc, DEMError) else text[0]


@dataclasses.dataclass
class Campaign(Runner):
    """Stop angles for every (thickness, seed) pair with one base set-up.

    Attributes
    ----------
    out_dir : path
    thicknesses : sequence of float
        Nominal R values. [d]
    seeds : sequence of int
    setup : PlaneSetup
        Everything but thickness and seed.
    profile : EngineProfile
    low, precision : float
        Bisection's lower angle and final bracket width (the descent's lowest angle; its bracket is
        set by its rate). [deg]
    protocol : str
        One of :data:`granflow.dem.plane.PROTOCOLS`: "converged" (the default: dwell doubled until
        theta_stop holds, :func:`granflow.dem.plane.converged_stop_angle`), "bisection" (one dwell, as
        the tables shipped before it) or "descent" (the paper's, at `rate`).
    longest_dwell : float
        Converged: the longest dwell a pass may have. [s]
    rate : float
        Descent: how fast the angle falls. [deg/s]

    A folder keeps its protocol (and the descent's rate, the converged longest dwell) and its set-up's
    `stop_energy`: a folder run with another is refused, so that one table holds one measurement.
    Folders from before the protocol was recorded hold bisections, and from before stop_energy was
    recorded translational ones (:func:`plane_defaults`).
    """

    out_dir: pathlib.Path
    thicknesses: tuple
    seeds: tuple
    setup: PlaneSetup = dataclasses.field(default_factory=PlaneSetup)
    profile: EngineProfile = dataclasses.field(default_factory=EngineProfile)
    low: float = 15.0
    precision: float = 0.5
    protocol: str = PROTOCOLS[0]
    longest_dwell: float = LONGEST_DWELL
    rate: float = 1.0
    kind = "plane"

    def __post_init__(self):
        self.out_dir = pathlib.Path(self.out_dir).resolve()
        self.thicknesses = _check_values("thicknesses", self.thicknesses)
        self.seeds = tuple(self.seeds)
        if not self.seeds:
            raise ConfigError("seeds: give at least one seed")
        check_bisection(self.low, self.precision, self.setup.flow_angle)
        check_protocol(self.protocol)
        if self.protocol == "converged":
            check_convergence(self.longest_dwell, None, self.setup.dwell)
        if self.protocol == "descent":
            check_rate(self.rate)
        # Building every set-up validates every parameter before anything runs.
        self.setups = {job_key(r, s): dataclasses.replace(self.setup, thickness=float(r), seed=s)
                       for r in self.thicknesses for s in self.seeds}
        if len(self.setups) != len(self.thicknesses) * len(self.seeds):
            raise ConfigError(f"seeds: {list(self.seeds)} has repeated values")

    def _protocol_options(self):
        """The options that make this campaign's measurement what it is (a folder keeps them)."""
        return {"protocol": self.protocol} | (
            {"longest_dwell": float(self.longest_dwell)} if self.protocol == "converged" else
            {"rate": float(self.rate)} if self.protocol == "descent" else {})

    def options(self):
        return {"low": self.low, "precision": self.precision} | self._protocol_options()

    def describe(self):
        return {"thicknesses": list(self.thicknesses), "seeds": list(self.seeds), "setup": self.setup.to_dict(),
                "low": self.low, "precision": self.precision} | self._protocol_options()

    def _check_folder(self, setup=True):
        """ConfigError if this folder holds another engine's runs or another measurement's (protocol,
        rate, longest dwell, stop_energy); a folder from before the protocol was recorded holds
        bisections, one from before stop_energy was recorded translational ones."""
        super()._check_folder(setup)
        recorded = self._recorded()
        if not recorded:
            return
        before = recorded.get("protocol", "bisection")
        if before != self.protocol:
            raise ConfigError(f"campaign folder {self.out_dir} holds {before} runs, not {self.protocol}: give "
                              f"--protocol {before} to resume it, or use another --out")
        setup = recorded.get("setup")  # every plane folder records its set-up; one without says nothing here
        energy = setup.get("stop_energy", "translational") if isinstance(setup, dict) else self.setup.stop_energy
        if energy != self.setup.stop_energy:
            raise ConfigError(f"campaign folder {self.out_dir} holds runs stopped on {energy} kinetic energy, not "
                              f"{self.setup.stop_energy}: give --stop-energy {energy} to resume it, or use another "
                              "--out")
        for name, value in self._protocol_options().items():
            if name in recorded and recorded[name] != value:
                raise ConfigError(f"campaign folder {self.out_dir} was run with {name} = {recorded[name]!r}, not "
                                  f"{value!r}: give the same value to resume it, or use another --out")

    @staticmethod
    def headline(result):
        extra = f" at {result['rate']:g} deg/s" if result.get("protocol") == "descent" else ""
        if result.get("protocol") == "converged":
            extra = (f", dwell {result['dwell_final']:g} s, systematic "
                     + ("unknown" if result.get("systematic_error") is None else f"{result['systematic_error']:.3f} deg")
                     + ("" if result.get("converged") else " (not converged)"))
        return (f"theta_stop = {result['theta_stop']:.3f} deg in [{result['bracket_low']:.3f}, "
                f"{result['bracket_high']:.3f}] ({result.get('protocol', 'bisection')}{extra}), "
                f"R = {result['measured_thickness']:.2f} d, {result['wall_time']:.0f} s")


@dataclasses.dataclass
class HeapCampaign(Runner):
    """Heap runs for every (box length, refill rate, seed) with one base set-up."""

    out_dir: pathlib.Path
    lengths: tuple
    rates: tuple
    seeds: tuple = (1,)
    setup: object = None
    profile: EngineProfile = dataclasses.field(default_factory=EngineProfile)
    pile_slope: float = 0.5  # initial fill height per unit box length, so the slope fits the box
    kind = "heap"

    def __post_init__(self):
        from granflow.dem.heap import HeapSetup

        self.out_dir = pathlib.Path(self.out_dir).resolve()
        self.setup = self.setup or HeapSetup()
        self.lengths = _check_values("lengths", self.lengths)
        self.rates = _check_values("rates", self.rates)
        self.seeds = tuple(self.seeds)
        if not self.seeds:
            raise ConfigError("seeds: give at least one seed")
        _check_values("pile_slope", (self.pile_slope,))
        self.setups = {
            f"L{length:g}-Q{rate:g}-s{seed}": dataclasses.replace(
                self.setup, length=float(length), rate=float(rate), seed=seed,
                pile_height=round(self.pile_slope * float(length) + 4.0, 1))
            for length in self.lengths for rate in self.rates for seed in self.seeds
        }
        if len(self.setups) != len(self.lengths) * len(self.rates) * len(self.seeds):
            raise ConfigError(f"seeds: {list(self.seeds)} has repeated values")

    def describe(self):
        return {"lengths": list(self.lengths), "rates": list(self.rates), "seeds": list(self.seeds),
                "setup": self.setup.to_dict(), "pile_slope": self.pile_slope}

    def _readable_stages(self, spec):
        # The segments a resumed chain reads back: a short or restart-less last one of a shorter flow
        # runs again, though its record is there.
        from granflow.dem.heap import readable_segments

        setup = self.setups[spec["key"]]
        if not setup.checkpoint_interval:
            return super()._readable_stages(spec)
        return readable_segments(setup, spec["run_dir"], self.profile)

    def _result_flows(self):
        """The flow_time [s] of every readable result in the folder."""
        flows = []
        for setup in self._result_setups():
            try:
                flows.append(float(setup["flow_time"]))
            except (TypeError, KeyError, ValueError):
                continue
        return flows

    def _lengthens(self, name, recorded, value):
        """flow_time may differ from campaign.json's where the command lengthens a checkpointed heap's
        runs (longer than every result's flow), or where it is every result's (a lengthening that has
        not landed, taken back): a flow is lengthened, never shortened."""
        if name != "flow_time":
            return False
        try:
            value, recorded = float(value), float(recorded)
        except (TypeError, ValueError):
            return False
        flows = self._result_flows()
        if flows and all(not setup_differs(flow, value) for flow in flows):
            return True
        longer = all(value > flow or not setup_differs(flow, value) for flow in flows) and (flows or value > recorded)
        return bool(self.setup.checkpoint_interval) and bool(longer)

    def _change_hint(self, name):
        if name != "flow_time":
            return ""
        flows = self._result_flows()
        held = f" (its results have {', '.join(sorted({f'{f:g} s' for f in flows}))} of flow)" if flows else ""
        if self.setup.checkpoint_interval:
            return f" or a longer one than its results' to lengthen its runs{held}: a flow is never shortened"
        return f" or, with --checkpoint-interval, a longer one than its results' to lengthen its runs{held}"

    def pending(self, warn=None):
        """As :meth:`Runner.pending`, and the runs whose result has a shorter flow than this campaign's
        (a longer --flow-time of a checkpointed heap: :func:`shorter_flow`), which are lengthened; their
        result stays until the lengthened one replaces it."""
        waiting = {spec["key"] for spec in super().pending(warn)}
        for spec in self.specs():
            if spec["key"] not in waiting:
                result = read_result(pathlib.Path(spec["result_path"]), self.table.required)
                if result is not None and shorter_flow(result, spec) is not None:
                    waiting.add(spec["key"])
        return [spec for spec in self.specs() if spec["key"] in waiting]

    def reanalyse(self, log=say):
        """Analyse every finished run again from its dumps (after a change of the analysis); returns rows."""
        from granflow.dem.heap import analyse_heap, chain_mismatch

        with CampaignLock(self.out_dir):
            for key, setup in self.setups.items():
                path = self.out_dir / "results" / f"{key}.json"
                run_dir = self.out_dir / "runs" / key
                old = read_result(path, self.table.required)
                if old is None:
                    continue
                # The run's own set-up (its time step, feed, geometry), not this command line's defaults.
                fields = {f.name for f in dataclasses.fields(type(setup))}
                setup = type(setup)(**{k: v for k, v in old["setup"].items() if k in fields})
                first = run_dir / "segment-01" if setup.checkpoint_interval else run_dir
                if not (first / "frames.dump").exists():
                    continue
                # The run's engine's log, not this command line's (a LAMMPS run reanalysed without --engine).
                engine = old.get("engine", "liggghts")
                changed = chain_mismatch(setup, run_dir)
                if changed is not None:  # its folder changed since its result (a lengthening under way)
                    log(f"{key}: not reanalysed, its result kept: {changed}")
                    continue
                new = analyse_heap(setup, run_dir, log_name=ENGINES[engine].log_name)
                for name in ("wall_time", "engine_version", "setup", "simulated_time", "key", "ranks"):
                    new[name] = old[name]
                for name in ("segments", "resumed_segments"):  # how the run went, not what its dumps say
                    if name in old:
                        new[name] = old[name]
                new["engine"] = engine
                write_json(path, new)
                log(f"{key}: {self.headline(new)}")
            return gather(self.out_dir, self.kind)

    @staticmethod
    def headline(result):
        return f"{heap_headline(result)}; {result['wall_time']:.0f} s"


#: The old name of the shared runner.
_Runner = Runner
