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


def run_job(spec):
    """Run one stop-angle measurement; module-level so any executor can pickle it. Returns the result."""
    setup = PlaneSetup(**spec["setup"])
    profile = EngineProfile(**spec["profile"])
    key = spec["key"]
    run_dir = pathlib.Path(spec["run_dir"])
    progress = run_dir / "progress.log"
    run_dir.mkdir(parents=True, exist_ok=True)

    def log(line):
        with open(progress, "a") as fh:
            fh.write(line + "\n")
        print(f"  {key}: {line}", flush=True)

    result = find_stop_angle(setup, run_dir, profile, low=spec["low"], precision=spec["precision"], log=log)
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
    out["probes"] = [dict(p, run_dir=rel(p["run_dir"])) for p in result["probes"]]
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


def gather(out_dir):
    """Collect every finished result of a campaign into stop_angles.csv; returns the rows."""
    out_dir = pathlib.Path(out_dir)
    rows = [_row(json.loads(p.read_text())) for p in sorted((out_dir / "results").glob("*.json"))]
    rows.sort(key=lambda r: (r["R_nominal"], r["seed"]))
    with open(out_dir / CSV_NAME, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return rows


@dataclasses.dataclass
class Campaign:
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

    def __post_init__(self):
        self.out_dir = pathlib.Path(self.out_dir).resolve()
        if not self.thicknesses or not self.seeds:
            raise ValueError("a campaign needs at least one thickness and one seed")
        # Building every set-up validates every parameter before anything runs.
        self.setups = {job_key(r, s): dataclasses.replace(self.setup, thickness=float(r), seed=int(s))
                       for r in self.thicknesses for s in self.seeds}

    def specs(self):
        specs = []
        for key, setup in self.setups.items():
            specs.append({
                "key": key, "setup": setup.to_dict(), "profile": dataclasses.asdict(self.profile),
                "run_dir": str(self.out_dir / "runs" / key), "result_path": str(self.out_dir / "results" / f"{key}.json"),
                "low": self.low, "precision": self.precision,
            })
        return specs

    def pending(self):
        return [s for s in self.specs() if not pathlib.Path(s["result_path"]).exists()]

    def run(self, executor=None, workers=None, log=print):
        """Run what is not done yet; returns the gathered rows. Failures are reported, not recorded."""
        self.profile.check()
        (self.out_dir / "results").mkdir(parents=True, exist_ok=True)
        (self.out_dir / "campaign.json").write_text(json.dumps({
            "thicknesses": list(self.thicknesses), "seeds": list(self.seeds), "setup": self.setup.to_dict(),
            "profile": dataclasses.asdict(self.profile), "low": self.low, "precision": self.precision,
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
            for future in concurrent.futures.as_completed(futures):
                spec = futures[future]
                finished += 1
                elapsed = time.perf_counter() - start
                left = elapsed / finished * (len(todo) - finished)
                try:
                    result = future.result()
                except DEMError as exc:
                    failures.append(spec["key"])
                    pathlib.Path(spec["result_path"]).with_suffix(".error.txt").write_text(exc.details() + "\n")
                    log(f"[{done + finished}/{total}] {spec['key']} FAILED: {exc}")
                    continue
                log(f"[{done + finished}/{total}] {spec['key']}: theta_stop = {result['theta_stop']:.3f} deg "
                    f"in [{result['bracket_low']:.3f}, {result['bracket_high']:.3f}], "
                    f"R = {result['measured_thickness']:.2f} d, {result['wall_time']:.0f} s; about {left:.0f} s left")
        finally:
            if own:
                executor.shutdown()
        rows = gather(self.out_dir)
        if failures:
            log(f"{len(failures)} runs failed ({', '.join(failures)}); rerun the same command to retry them")
        return rows
