"""Campaigns of stop-angle runs: parallel, resumable, with progress, gathered into one CSV table.

A campaign folder holds `campaign.json` (what was asked), `runs/<key>/` (engine run directories),
`results/<key>.json` (written atomically when a run finishes; its presence is what "done" means) and
`stop_angles.csv` (gathered from the results). Restarting a campaign skips every key with a result
and redoes the others from scratch. Failed runs leave `results/<key>.error.txt`, never a result.

Runs go to a `concurrent.futures.Executor`: a local process pool by default. Any executor with the same
`submit` interface (submitit's AutoExecutor for Slurm, dask's Client.get_executor()) can take them
unchanged; every path is absolute and each run only needs the shared campaign folder.
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import json
import os
import pathlib
import sys
import time

from granflow.dem.engine import EngineProfile
from granflow.dem.errors import DEMError
from granflow.dem.plane import PlaneSetup, find_stop_angle

CSV_NAME = "stop_angles.csv"
SETUP_COLUMNS = ("length", "width", "base_coverage", "dwell", "ke_stop", "check_interval", "calm_checks",
                 "flow_angle", "flow_time", "kick_angle", "friction", "rolling", "rolling_model", "restitution",
                 "youngs", "poisson", "density", "diameter", "dt")
CSV_COLUMNS = ("R_nominal", "seed", "R_measured", "theta_stop", "bracket_low", "bracket_high", "precision",
               "n_probes", "n_grains", "n_base", "simulated_time", "wall_time", "ranks", "engine_version") + SETUP_COLUMNS


def job_key(thickness, seed):
    return f"R{thickness:g}-s{seed}"


def _measure_plane(spec, run_dir, profile, log):
    setup = PlaneSetup(**spec["setup"])
    return find_stop_angle(setup, run_dir, profile, low=spec["low"], precision=spec["precision"], log=log)


def _measure_heap(spec, run_dir, profile, log):
    from granflow.dem.heap import HeapSetup, heap_experiment

    setup = HeapSetup(**spec["setup"])
    log(f"heap L={setup.length:g} d, Q={setup.rate:g} grains/s: running {setup.settle_time + setup.flow_time:g} s")
    result = heap_experiment(setup, run_dir, profile)
    log(f"theta_heap={result['theta_heap']:.2f} deg, R={result['R']:.2f} d, steady from {result['steady_start']:.2f} s, "
        f"intermittent={result['intermittent']}")
    return result


MEASUREMENTS = {"plane": _measure_plane, "heap": _measure_heap}


def run_job(spec):
    """Run one measurement of a campaign; module-level so any executor can pickle it. Returns the result."""
    profile = EngineProfile(**spec["profile"])
    key = spec["key"]
    run_dir = pathlib.Path(spec["run_dir"])
    progress = run_dir / "progress.log"
    run_dir.mkdir(parents=True, exist_ok=True)

    def log(line):
        with open(progress, "a") as fh:
            fh.write(line + "\n")
        print(f"  {key}: {line}", flush=True)

    result = MEASUREMENTS[spec["kind"]](spec, run_dir, profile, log)
    result["key"] = key
    result["ranks"] = profile.ranks
    result = relative_paths(result, run_dir.parent.parent)
    final = pathlib.Path(spec["result_path"])
    tmp = final.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, final)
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


def _row(result):
    setup = result["setup"]
    row = {
        "R_nominal": setup["thickness"], "seed": setup["seed"], "R_measured": result["measured_thickness"],
        "theta_stop": result["theta_stop"], "bracket_low": result["bracket_low"],
        "bracket_high": result["bracket_high"], "precision": result["precision"],
        "n_probes": len(result["probes"]), "n_grains": result["n_grains"], "n_base": result["n_base"],
        "simulated_time": result["simulated_time_probes"] + result["simulated_time_prepare"],
        "wall_time": result["wall_time"], "ranks": result.get("ranks", 1), "engine_version": result["engine_version"],
    }
    row.update({name: setup[name] for name in SETUP_COLUMNS})
    return row


HEAP_CSV_NAME = "heap.csv"
HEAP_SETUP_COLUMNS = ("pile_height", "feed_length", "feed_velocity", "settle_time", "flow_time", "base_coverage",
                      "friction", "rolling", "rolling_model", "restitution", "youngs", "poisson", "density",
                      "diameter", "dt")
HEAP_COLUMNS = ("length", "width", "rate", "rate_per_width", "seed", "steady", "steady_start", "intermittent",
                "theta_heap", "theta_heap_std", "theta_surface", "theta_surface_std", "theta_interface",
                "theta_interface_err", "R", "R_std", "R_inflection",
                "inserted", "inserted_rate", "left_the_box", "simulated_time", "wall_time", "ranks",
                "engine_version") + HEAP_SETUP_COLUMNS


def _heap_row(result):
    row = {name: result.get(name) for name in HEAP_COLUMNS if name not in HEAP_SETUP_COLUMNS}
    row["ranks"] = result.get("ranks", 1)
    row.update({name: result["setup"][name] for name in HEAP_SETUP_COLUMNS})
    return row


#: Per kind of campaign: the table's name, its columns, the row builder and the sort key.
TABLES = {
    "plane": (CSV_NAME, CSV_COLUMNS, _row, lambda r: (r["R_nominal"], r["seed"])),
    "heap": (HEAP_CSV_NAME, HEAP_COLUMNS, _heap_row, lambda r: (r["length"], r["rate"], r["seed"])),
}


def gather(out_dir, kind="plane"):
    """Collect every finished result of a campaign into its CSV table; returns the rows."""
    out_dir = pathlib.Path(out_dir)
    name, columns, make_row, order = TABLES[kind]
    rows = sorted((make_row(json.loads(p.read_text())) for p in sorted((out_dir / "results").glob("*.json"))),
                  key=order)
    with open(out_dir / name, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    return rows


def completed(futures, poll=5.0):
    """Yield futures as they finish: concurrent.futures ones directly, others (submitit jobs) by polling .done()."""
    if all(isinstance(f, concurrent.futures.Future) for f in futures):
        yield from concurrent.futures.as_completed(futures)
        return
    waiting = list(futures)
    while waiting:
        ready = [f for f in waiting if f.done()]
        for f in ready:
            waiting.remove(f)
            yield f
        if waiting and not ready:
            time.sleep(poll)


def summarize(rows):
    """One line per nominal thickness: mean over seeds, seed spread, and the union of the brackets.

    Returns a list of dicts with R_nominal, R_measured (mean), theta_stop (mean of bracket centres),
    seed_std (sample standard deviation over seeds, 0 for one seed), low / high (union of the brackets)
    and error (half the width of that union: the honest +-). [deg, d]
    """
    out = []
    for r_nom in sorted({float(r["R_nominal"]) for r in rows}):
        group = [r for r in rows if float(r["R_nominal"]) == r_nom]
        theta = [float(r["theta_stop"]) for r in group]
        low = min(float(r["bracket_low"]) for r in group)
        high = max(float(r["bracket_high"]) for r in group)
        mean = sum(theta) / len(theta)
        std = (sum((t - mean) ** 2 for t in theta) / (len(theta) - 1)) ** 0.5 if len(theta) > 1 else 0.0
        out.append({
            "R_nominal": r_nom, "R_measured": sum(float(r["R_measured"]) for r in group) / len(group),
            "theta_stop": mean, "seed_std": std, "low": low, "high": high, "error": 0.5 * (high - low),
            "n_seeds": len(group),
        })
    return out


def read_table(path):
    """Rows of a gathered stop_angles.csv, as dicts of strings."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


class _Runner:
    """What plane and heap campaigns share: job specs, resuming, the executor loop, gathering."""

    kind = ""

    def options(self):
        return {}

    def describe(self):
        return {}

    def specs(self):
        return [{
            "key": key, "kind": self.kind, "setup": setup.to_dict(), "profile": dataclasses.asdict(self.profile),
            "run_dir": str(self.out_dir / "runs" / key), "result_path": str(self.out_dir / "results" / f"{key}.json"),
        } | self.options() for key, setup in self.setups.items()]

    def pending(self):
        return [s for s in self.specs() if not pathlib.Path(s["result_path"]).exists()]

    def run(self, executor=None, workers=None, log=print):
        """Run what is not done yet; returns the gathered rows. Failures are reported, not recorded."""
        self.profile.check()
        (self.out_dir / "results").mkdir(parents=True, exist_ok=True)
        (self.out_dir / "campaign.json").write_text(json.dumps(self.describe() | {
            "kind": self.kind, "profile": dataclasses.asdict(self.profile),
            "command": " ".join(["granflow", *sys.argv[1:]]),
        }, indent=2) + "\n")
        todo = self.pending()
        total = len(self.setups)
        done = total - len(todo)
        log(f"campaign {self.out_dir}: {total} runs, {done} already done, {len(todo)} to run")
        own = executor is None
        if own:
            executor = concurrent.futures.ProcessPoolExecutor(max_workers=workers or 1)
        start = time.perf_counter()
        failures = []
        try:
            futures = {executor.submit(run_job, spec): spec for spec in todo}
            finished = 0
            for future in completed(futures):
                spec = futures[future]
                finished += 1
                left = (time.perf_counter() - start) / finished * (len(todo) - finished)
                try:
                    result = future.result()
                except DEMError as exc:
                    failures.append(spec["key"])
                    pathlib.Path(spec["result_path"]).with_suffix(".error.txt").write_text(exc.details() + "\n")
                    log(f"[{done + finished}/{total}] {spec['key']} FAILED: {exc}")
                    continue
                log(f"[{done + finished}/{total}] {spec['key']}: {self.headline(result)}; about {left:.0f} s left")
        finally:
            if own:
                executor.shutdown()
        rows = gather(self.out_dir, self.kind)
        if failures:
            log(f"{len(failures)} runs failed ({', '.join(failures)}); rerun the same command to retry them")
        return rows


@dataclasses.dataclass
class Campaign(_Runner):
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
        Bisection's lower angle and final bracket width. [deg]
    """

    out_dir: pathlib.Path
    thicknesses: tuple
    seeds: tuple
    setup: PlaneSetup = dataclasses.field(default_factory=PlaneSetup)
    profile: EngineProfile = dataclasses.field(default_factory=EngineProfile)
    low: float = 15.0
    precision: float = 0.5
    kind = "plane"

    def __post_init__(self):
        self.out_dir = pathlib.Path(self.out_dir).resolve()
        if not self.thicknesses or not self.seeds:
            raise ValueError("a campaign needs at least one thickness and one seed")
        # Building every set-up validates every parameter before anything runs.
        self.setups = {job_key(r, s): dataclasses.replace(self.setup, thickness=float(r), seed=int(s))
                       for r in self.thicknesses for s in self.seeds}

    def options(self):
        return {"low": self.low, "precision": self.precision}

    def describe(self):
        return {"thicknesses": list(self.thicknesses), "seeds": list(self.seeds), "setup": self.setup.to_dict(),
                "low": self.low, "precision": self.precision}

    @staticmethod
    def headline(result):
        return (f"theta_stop = {result['theta_stop']:.3f} deg in [{result['bracket_low']:.3f}, "
                f"{result['bracket_high']:.3f}], R = {result['measured_thickness']:.2f} d, {result['wall_time']:.0f} s")


@dataclasses.dataclass
class HeapCampaign(_Runner):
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
        if not self.lengths or not self.rates or not self.seeds:
            raise ValueError("a heap campaign needs at least one length, one rate and one seed")
        self.setups = {
            f"L{length:g}-Q{rate:g}-s{seed}": dataclasses.replace(
                self.setup, length=float(length), rate=float(rate), seed=int(seed),
                pile_height=round(self.pile_slope * float(length) + 4.0, 1))
            for length in self.lengths for rate in self.rates for seed in self.seeds
        }

    def describe(self):
        return {"lengths": list(self.lengths), "rates": list(self.rates), "seeds": list(self.seeds),
                "setup": self.setup.to_dict(), "pile_slope": self.pile_slope}

    def reanalyse(self, log=print):
        """Analyse every finished run again from its dumps (after a change of the analysis); returns rows."""
        from granflow.dem.heap import analyse_heap

        for key, setup in self.setups.items():
            path = self.out_dir / "results" / f"{key}.json"
            run_dir = self.out_dir / "runs" / key
            if not path.exists() or not (run_dir / "frames.dump").exists():
                continue
            old = json.loads(path.read_text())
            new = analyse_heap(setup, run_dir)
            for name in ("wall_time", "engine_version", "setup", "simulated_time", "key", "ranks"):
                new[name] = old[name]
            path.write_text(json.dumps(new, indent=2, sort_keys=True) + "\n")
            log(f"{key}: {self.headline(new)}")
        return gather(self.out_dir, self.kind)

    @staticmethod
    def headline(result):
        return (f"theta_heap = {result['theta_heap']:.2f} deg, R = {result['R']:.2f} d, "
                f"intermittent = {result['intermittent']}, {result['wall_time']:.0f} s")
