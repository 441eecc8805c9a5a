"""granflow study: the study file (every key, every malformed file refused with its line and key), the
plan and its cost (--check), resuming, a study folder of other grains refused, the analysis on the
recorded paper-grain table, the grain options of the `dem` commands, and one tiny real study on
LIGGGHTS (marked `liggghts`) that writes the phase diagram, the angle table and the report."""

import json
import math
import pathlib
import re
import shutil
import stat

import numpy as np
import pytest

from granflow import friction
from granflow.angles import critical_angles
from granflow.cli import main
from granflow.dem.campaign import TABLES, Campaign, read_table
from granflow.dem.files import write_json
from granflow.parameters import ModelParameters
from granflow.study import (EXECUTORS, MU_EFF_MODES, SCHEMA, StudyError, analyse, bisection_probes,
                            describe_plan, fit_study, folder_conflicts, load, loads, make_executor, plan,
                            plane_steps, run_study, wall_estimate)

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "dem"
PAPER_TABLE = DATA / "plane-20x10" / "stop_angles.csv"

#: A study file with every section, each key on its own line (the malformed cases edit single lines).
FULL = """\
# a study file with every section
[study]
name = "full"
out = "results"

[material]
diameter = 1e-3
density = 2500.0
youngs = 2e6
poisson = 0.3
restitution = 0.6
friction = 0.3
rolling = 0.02
rolling_model = "cdt"
gravity = 9.81
dt = 1e-5

[plane]
R = [2, 4, 10]
seeds = [1, 2]
protocol = "converged"
low = 12.0
precision = 1.0
longest_dwell = 2.0
length = 8.0
width = 6.0
base = "rsa"
base_coverage = 0.4
settle_time = 0.2
kick_angle = 33.0
kick_time = 0.05
flow_angle = 28.0
flow_time = 0.3
dwell = 0.5
max_dwell = 1.0
check_interval = 0.02
calm_checks = 4
ke_stop = 2e-4
stop_energy = "translational"

[heap]
rates = [1000, 2000]
lengths = [30.0]
seeds = [3]
geometry = "wedge"
width = 4.0
base_coverage = 0.5
settle_time = 0.3
flow_time = 2.0
feed_length = 8.0
bed_depth = 10.0
wedge_angle = 18.0
initial_angle = 27.0
exit_height = 4.0
freeze_depth = 9.0
freeze_interval = 0.5
freeze_line = "bins"
base = "sealed"
checkpoint_interval = 1.0

[engine]
engine = "liggghts"
binary = "liggghts"
ranks = 1
launcher = ["mpirun", "-np", "{ranks}"]
timeout = 3600.0
line_buffered = true

[executor]
kind = "local"
workers = 2

[fit]
mu_eff = "stop-limit"
bootstrap = 50
"""

#: The tiny real study: 6 d x 6 d, R = 2, 3, 4 d, one seed, coarse bisection, short preparation.
TINY = """\
[study]
name = "tiny"

[plane]
R = [2, 3, 4]
seeds = [1]
protocol = "converged"
length = 6.0
width = 6.0
settle_time = 0.1
kick_time = 0.03
flow_time = 0.05
dwell = 0.5
max_dwell = 0.5
longest_dwell = 2.0
low = 15.0
precision = 4.0

[executor]
workers = 2

[fit]
mu_eff = 0.364
bootstrap = 0
"""


def write(folder, text, name="study.toml"):
    path = pathlib.Path(folder) / name
    path.write_text(text)
    return path


def line_of(text, marker):
    """1-based number of the first line of `text` that contains `marker`."""
    return next(i for i, line in enumerate(text.splitlines(), start=1) if marker in line)


def refused(capsys, path, *argv):
    """Run `granflow study --check PATH` (or argv), expect status 2 and one line; return the line."""
    assert main(["study", *(argv or ("--check",)), str(path)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("granflow: error: "), captured.err
    assert "Traceback" not in captured.err
    return err[0]


# --------------------------------------------------------------------------------------------------
# The file


def test_every_key_of_a_full_file_reaches_its_set_up(tmp_path):
    study = load(write(tmp_path, FULL))
    assert study.name == "full" and study.out_dir == (tmp_path / "results").resolve()
    plane, heap = study.plane, study.heap
    assert plane.thicknesses == (2, 4, 10) and plane.seeds == (1, 2) and plane.out_dir == study.out_dir / "plane"
    assert (plane.protocol, plane.low, plane.precision, plane.longest_dwell) == ("converged", 12.0, 1.0, 2.0)
    s = plane.setup
    assert (s.youngs, s.poisson, s.restitution, s.friction, s.rolling, s.rolling_model) == (2e6, 0.3, 0.6, 0.3, 0.02, "cdt")
    assert (s.length, s.width, s.base, s.base_coverage, s.settle_time, s.kick_angle, s.kick_time) == \
        (8.0, 6.0, "rsa", 0.4, 0.2, 33.0, 0.05)
    assert (s.flow_angle, s.flow_time, s.dwell, s.max_dwell, s.check_interval, s.calm_checks, s.ke_stop) == \
        (28.0, 0.3, 0.5, 1.0, 0.02, 4, 2e-4)
    assert s.stop_energy == "translational"
    assert heap.lengths == (30.0,) and heap.rates == (1000, 2000) and heap.seeds == (3,)
    h = heap.setup
    assert (h.friction, h.rolling_model, h.width, h.settle_time, h.flow_time, h.feed_length) == (0.3, "cdt", 4.0, 0.3, 2.0, 8.0)
    assert (h.geometry, h.freeze_depth, h.freeze_interval, h.freeze_line, h.base) == ("wedge", 9.0, 0.5, "bins", "sealed")
    assert h.checkpoint_interval == 1.0 and h.segments == [(0, 100000), (100000, 100000)]
    assert heap.out_dir == study.out_dir / "heap"
    assert study.profile.launcher == ("mpirun", "-np", "{ranks}") and study.profile.timeout == 3600.0
    assert (study.executor, study.workers, study.mu_eff, study.bootstrap) == ("local", 2, "stop-limit", 50)
    # every key of the schema is in the full file (but the executor's options: the local one takes none,
    # and the plane's rate: a converged campaign has none, and refuses one)
    for section, keys in SCHEMA.items():
        body = FULL.split(f"\n[{section}]\n")[1].split("\n[")[0]
        assert set(re.findall(r"^(\w+) =", body, re.M)) == set(keys) - {"options"} - ({"rate"} if section == "plane"
                                                                                         else set()), section
    descent = FULL.replace('protocol = "converged"', 'protocol = "descent"\nrate = 0.5')
    descent = descent.replace("precision = 1.0\n", "").replace("longest_dwell = 2.0\n", "")
    (tmp_path / "descent").mkdir()
    (tmp_path / "refused").mkdir()
    assert load(write(tmp_path / "descent", descent)).plane.rate == 0.5
    with pytest.raises(StudyError, match="plane.rate applies to plane.protocol descent, not converged"):
        load(write(tmp_path / "refused", FULL.replace("longest_dwell = 2.0\n", "longest_dwell = 2.0\nrate = 1.0\n")))


def test_a_minimal_file_takes_the_paper_s_grains_and_the_file_s_folder(tmp_path):
    folder = tmp_path / "my-grains"
    folder.mkdir()
    study = load(write(folder, "[plane]\nR = [2, 10, 20]\n"))
    assert study.name == "my-grains" and study.out_dir == folder.resolve() and study.heap is None
    assert study.plane.seeds == (1,) and study.plane.protocol == "converged" and study.plane.setup.friction == 0.5
    assert (study.executor, study.workers, study.mu_eff, study.bootstrap) == ("local", 1, "stop-limit", 200)
    assert study.profile.engine == "liggghts"


def test_a_study_named_by_a_relative_path_takes_its_folder_s_name(tmp_path, monkeypatch):
    # `granflow study study.toml` from the study's own folder: the default name is that folder's, not ''
    folder = tmp_path / "my-grains"
    folder.mkdir()
    write(folder, "[plane]\nR = [2, 10, 20]\n")
    monkeypatch.chdir(folder)
    study = load("study.toml")
    assert study.name == "my-grains" and study.out_dir == folder.resolve()


def test_the_file_alone_names_the_engine(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANFLOW_ENGINE", "lammps")
    assert load(write(tmp_path, "[plane]\nR = [2]\n")).profile.engine == "liggghts"


# Each case: (line to replace, its replacement or None to drop it, or text to append), the marker of the
# line the message must name, and the key it must name.
MALFORMED = [
    # not TOML at all
    ('R = [2, 4, 10]', 'R = [2, 4, 10', 'R = [2, 4, 10', "plane.R: not valid TOML: Unclosed array"),
    ('low = 12.0', 'low = twelve', 'low = twelve', "plane.low: not valid TOML: Invalid value"),
    ('precision = 1.0', 'precision 1.0', 'precision 1.0', "plane.precision: not valid TOML"),
    ('dwell = 0.5', 'dwell = 0.5\ndwell = 0.6', 'dwell = 0.6', "plane.dwell: not valid TOML: Cannot overwrite"),
    ('[fit]', '[fit]\n[ fit ]', '[ fit ]', "fit: not valid TOML: Cannot declare"),
    ('name = "full"', 'name = "full', 'name = "full', "study.name: not valid TOML"),
    # unknown sections and keys
    ('[fit]', '[fitting]', '[fitting]', "[fitting] is not a section of a study"),
    ('friction = 0.3', 'frictoin = 0.3', 'frictoin', "material.frictoin is not a key of [material]"),
    ('low = 12.0', 'lowest = 12.0', 'lowest', "plane.lowest is not a key of [plane]"),
    ('geometry = "wedge"', 'shape = "wedge"', 'shape', "heap.shape is not a key of [heap]"),
    ('ranks = 1', 'cores = 1', 'cores', "engine.cores is not a key of [engine]"),
    ('workers = 2', 'threads = 2', 'threads', "executor.threads is not a key of [executor]"),
    ('bootstrap = 50', 'boot = 50', 'boot', "fit.boot is not a key of [fit]"),
    ('name = "full"', 'title = "full"', 'title', "study.title is not a key of [study]"),
    # values of the wrong kind
    ('R = [2, 4, 10]', 'R = "2 4 10"', 'R = "2', "plane.R = '2 4 10' must be a non-empty list of positive numbers"),
    ('R = [2, 4, 10]', 'R = []', 'R = []', "plane.R = [] must be a non-empty list"),
    ('seeds = [1, 2]', 'seeds = [0, 1]', 'seeds = [0', "plane.seeds = [0, 1] must be a non-empty list of integers >= 1"),
    ('seeds = [1, 2]', 'seeds = [1.5]', 'seeds = [1.5', "plane.seeds"),
    ('precision = 1.0', 'precision = 0', 'precision = 0', "plane.precision = 0 must be a positive number"),
    ('flow_angle = 28.0', 'flow_angle = 95.0', 'flow_angle = 95', "plane.flow_angle = 95.0 must be an angle in [0, 90)"),
    ('calm_checks = 4', 'calm_checks = 2.5', 'calm_checks', "plane.calm_checks = 2.5 must be an integer >= 1"),
    ('ranks = 1', 'ranks = 0', 'ranks = 0', "engine.ranks = 0 must be an integer >= 1"),
    ('line_buffered = true', 'line_buffered = "yes"', 'line_buffered', "engine.line_buffered = 'yes' must be a boolean"),
    ('launcher = ["mpirun", "-np", "{ranks}"]', 'launcher = "mpirun"', 'launcher', "engine.launcher = 'mpirun' must be"),
    ('bootstrap = 50', 'bootstrap = -1', 'bootstrap = -1', "fit.bootstrap = -1 must be an integer >= 0"),
    ('bootstrap = 50', 'bootstrap = 10000000', 'bootstrap = 1', "fit.bootstrap = 10000000 is above"),
    ('mu_eff = "stop-limit"', 'mu_eff = "free"', 'mu_eff', "fit.mu_eff = 'free' must be one of"),
    ('mu_eff = "stop-limit"', 'mu_eff = 0', 'mu_eff', "fit.mu_eff = 0 is outside (0, 5]"),
    ('mu_eff = "stop-limit"', 'mu_eff = 7.5', 'mu_eff', "fit.mu_eff = 7.5 is outside (0, 5]"),
    ('name = "full"', 'name = 3', 'name = 3', "study.name = 3 must be a string"),
    # values the set-ups refuse
    ('poisson = 0.3', 'poisson = 0.7', 'poisson', "material.poisson: poisson = 0.7 is outside its allowed range"),
    ('restitution = 0.6', 'restitution = 1.5', 'restitution', "material.restitution: restitution = 1.5 is outside"),
    ('friction = 0.3', 'friction = -0.1', 'friction', "material.friction: friction = -0.1 must be >= 0"),
    ('density = 2500.0', 'density = -1', 'density', "material.density = -1 must be a positive number"),
    ('rolling_model = "cdt"', 'rolling_model = "epsd"', 'rolling_model', "material.rolling_model: run R2-s1: rolling_model = 'epsd' cannot be run"),
    ('rolling_model = "cdt"', 'rolling_model = "rm -rf"', 'rolling_model', "material.rolling_model: rolling_model = 'rm -rf' must be one of"),
    ('R = [2, 4, 10]', 'R = [2, 2, 10]', 'R = [2, 2', "plane.R: thicknesses: [2, 2, 10] has repeated values"),
    ('seeds = [1, 2]', 'seeds = [1, 1]', 'seeds = [1, 1', "plane.seeds: seeds: [1, 1] has repeated values"),
    ('low = 12.0', 'low = 35.0', 'low = 35', "plane.low: low = 35.0 is outside its allowed range"),
    ('protocol = "converged"', 'protocol = "guess"', 'protocol', "plane.protocol: protocol = 'guess' must be one of"),
    ('longest_dwell = 2.0', 'longest_dwell = 0.25', 'longest_dwell', "plane.longest_dwell: longest_dwell = 0.25 s must be >= dwell"),
    ('max_dwell = 1.0', 'max_dwell = 0.25', 'max_dwell', "plane.max_dwell: max_dwell = 0.25 must be >= dwell"),
    ('length = 8.0', 'length = 2.0', 'length = 2', "plane.length: footprint 2 x 6 d is too small"),
    ('base_coverage = 0.4', 'base_coverage = 0.6', 'base_coverage = 0.6', "plane.base_coverage: base_coverage = 0.6 is outside"),
    ('base = "rsa"', 'base = "glued"', 'base = "glued"', "plane.base: base = 'glued' must be one of"),
    ('stop_energy = "translational"', 'stop_energy = "spin"', 'stop_energy', "plane.stop_energy: stop_energy = 'spin' "
     "must be one of ('total', 'translational')"),
    ('stop_energy = "translational"', 'stop_energy = 0', 'stop_energy', "plane.stop_energy = 0 must be a string"),
    ('geometry = "wedge"', 'geometry = "cone"', 'geometry', "heap.geometry: geometry = 'cone' must be one of"),
    ('rates = [1000, 2000]', 'rates = [1000, 1000]', 'rates', "heap.rates: rates: [1000, 1000] has repeated values"),
    ('engine = "liggghts"', 'engine = "gromacs"', 'engine = "gromacs"', "engine.engine: engine = 'gromacs' is not one of"),
    ('kind = "local"', 'kind = "slurm"', 'kind = "slurm"', "executor.kind = 'slurm' must be one of ['dask', 'local', 'submitit']"),
    ('workers = 2', 'workers = 2\noptions = {folder = "logs"}', 'options', "executor.options: the local executor takes none"),
    ('kind = "local"', 'kind = "submitit"', 'workers = 2', "executor.workers: only the local executor takes workers"),
    # required parts
    ('R = [2, 4, 10]', None, '[plane]', "[plane] lacks plane.R"),
    ('rates = [1000, 2000]', None, '[heap]', "[heap] lacks heap.rates"),
]


@pytest.mark.parametrize("old, new, marker, message", MALFORMED, ids=[c[1] or f"no {c[0]}" for c in MALFORMED])
def test_a_malformed_file_is_refused_with_its_line_and_key(tmp_path, capsys, old, new, marker, message):
    lines = FULL.splitlines()
    index = lines.index(old)
    lines[index:index + 1] = [] if new is None else new.splitlines()
    text = "\n".join(lines) + "\n"
    path = write(tmp_path, text)
    err = refused(capsys, path)
    line = line_of(text, marker)
    assert f"{path}, line {line}: " in err, (err, line)
    assert message in err, err
    assert not (tmp_path / "results").exists()  # nothing made


@pytest.mark.parametrize("text, message", [
    ("[study]\nname = 'x'\n", "no [plane] section: a study needs stop angles"),
    ("plane = 3\n", "line 1: [plane]: plane must be a [plane] table, not a value"),
    ("[plane]\nR = [2]\n[executor]\nkind = \"submitit\"\n", "line 3: executor.options: submitit needs options.folder"),
    ("[plane]\nR = [2]\n[executor]\nkind = \"dask\"\n[executor.options]\naddress = 4\n",
     "line 5: executor.options: dask takes one key, address"),
    ("[plane]\nR = [2]\n[executor]\nkind = \"dask\"\noptions.scheduler = \"tcp://x:1\"\n",
     "line 5: executor.options: dask takes one key, address"),
    ("[plane]\nR = [2]\n[executor.options]\nfolder = [1, 2]\n", "line 4: executor.options.folder = [1, 2] must be a string"),
    ("plane.R = [2]\nplane.low = \"x\"\n", "line 2: plane.low = 'x' must be an angle"),
    ("[plane]\nR = [2,\n", "line 2: plane.R: not valid TOML: Invalid value (at end of document)"),
    ("\ufeff[plane]\nR = [2]\n", "not valid TOML"),
])
def test_more_malformed_files(tmp_path, capsys, text, message):
    assert message in refused(capsys, write(tmp_path, text))


def test_a_missing_or_unreadable_file_is_one_line(tmp_path, capsys):
    assert "cannot read the study file" in refused(capsys, tmp_path / "nothing.toml")
    (tmp_path / "bad.toml").write_bytes(b"[plane]\nR = [2]\nname = \"\xff\"\n")
    assert "cannot read the study file" in refused(capsys, tmp_path / "bad.toml")
    path = write(tmp_path, "[plane]\nR = [2]\n")
    assert "--calibrate goes with --check" in refused(capsys, path, "--calibrate")


def test_every_mu_eff_mode_and_a_number_are_accepted(tmp_path):
    for mode in MU_EFF_MODES:
        assert load(write(tmp_path, f"[plane]\nR = [2]\n[fit]\nmu_eff = \"{mode}\"\n")).mu_eff == mode
    assert load(write(tmp_path, "[plane]\nR = [2]\n[fit]\nmu_eff = 0.4\n")).mu_eff == 0.4


# --------------------------------------------------------------------------------------------------
# Executors


def test_executors_come_from_the_registry_by_name_with_their_options(tmp_path, monkeypatch):
    assert make_executor("local", {}, 2) is None
    with pytest.raises(StudyError, match="executor.kind = 'os.system' must be one of"):
        make_executor("os.system")
    with pytest.raises(StudyError, match="local executor takes none"):
        make_executor("local", {"folder": "x"})
    pytest.importorskip("submitit")
    executor = make_executor("submitit", {"folder": str(tmp_path / "logs"), "cluster": "debug", "timeout_min": 5})
    assert type(executor).__name__ == "AutoExecutor" and executor.cluster == "debug"
    monkeypatch.setitem(__import__("sys").modules, "submitit", None)  # as if not installed
    with pytest.raises(StudyError, match="needs the submitit package .* or use kind = \"local\""):
        make_executor("submitit", {"folder": "logs"})
    assert set(EXECUTORS) == {"local", "submitit", "dask"}


# --------------------------------------------------------------------------------------------------
# The plan and its cost


def test_check_prints_the_plan_with_its_cost_and_runs_nothing(tmp_path, capsys):
    path = write(tmp_path, TINY)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["study", "--check", str(path)]) == 0
    out = capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    assert "study 'tiny'" in out and f"output folder: {tmp_path.resolve()}" in out
    assert "engine: liggghts (" in out and "executor: local, 2 worker(s)" in out
    assert "sliding 0.5, rolling 0.01 (epsd2)" in out and "fit: mu_eff fixed at 0.364, 0 bootstrap refits" in out
    assert "plane: 3 runs (0 done already)" in out and "converged: bisection [15, 30] deg to 4 deg: 3 probes of 0.5 s" in out
    # By hand: R = 2 d on 6 d x 6 d at packing 0.58 is round(2 * 36 * 0.58 / (pi / 6)) = 80 grains, the
    # rsa base at coverage 0.5 about 0.5 * 36 / (pi / 4) = 23; steps: preparation 0.18 s = 18000, the first
    # pass 1 + ceil(log2(15 / 4)) = 3 probes of 0.5 s, one pass at 1 s of 2 + ceil(log2(3)) = 4 probes.
    steps = 18000 + 3 * 50000 + 4 * 100000
    runs = {r.key: r for r in plan(load(path))}
    assert runs["R2-s1"].steps == steps and abs(runs["R2-s1"].grains - 103) <= 2
    cost = re.escape(f"{runs['R2-s1'].grain_steps:.3g}")
    assert re.search(rf"R2-s1 +{runs['R2-s1'].grains} grains x +{steps} steps = {cost} grain-steps", out)
    total = sum(r.grain_steps for r in runs.values())
    wall = max(runs["R2-s1"].grain_steps + runs["R4-s1"].grain_steps, runs["R3-s1"].grain_steps) / 4e6  # 2 workers
    match = re.search(r"cost: (\S+) grain-steps \(up to (\S+)\); at 4e\+06 grain-steps/s per core .* about \S+ h wall "
                      r"\((\d+) s\)", out)
    assert match and float(match.group(1)) == pytest.approx(total, rel=1e-2)
    assert int(match.group(3)) == pytest.approx(wall, abs=1)


def test_protocols_cost_what_they_run():
    study = loads(TINY, "/nonexistent/study.toml")
    setup = study.plane.setups["R2-s1"]
    assert bisection_probes(15, 30, 0.5) == 6 and bisection_probes(14, 30, 0.5) == 6 and bisection_probes(15, 30, 20) == 1
    # converged: the first pass and one at twice the dwell; at most every pass up to longest_dwell = 2 s
    # (max_dwell = dwell here, so the upper bound only adds the pass at 2 s)
    assert plane_steps(study.plane, setup) == (18000 + 3 * 50000 + 4 * 100000, 18000 + 3 * 50000 + 4 * 100000 + 4 * 200000)
    bisection = plane_steps(Campaign("/nonexistent", (2.0,), (1,), setup, protocol="bisection", low=15.0, precision=4.0), setup)
    assert bisection == (18000 + 3 * 50000,) * 2
    descent = plane_steps(Campaign("/nonexistent", (2.0,), (1,), setup, protocol="descent", rate=2.0, low=15.0), setup)
    assert descent == (18000 + 750000,) * 2  # (30 - 15) deg at 2 deg/s


def test_plan_matches_the_shipped_paper_grain_campaign():
    """The plan of plane-20x10's protocol (bisection, 20 d x 10 d, R = 2..20, 2 seeds) against what its
    runs did (the table, read only): grains exactly, steps within 10 % in all (measured: 4 %), and the
    wall estimate at 2 workers within 10 % of the runs' wall times over 2 (measured 2271 s, 2212 s)."""
    rows = read_table(PAPER_TABLE)
    study = loads("[plane]\nR = [2, 4, 6, 10, 14, 20]\nseeds = [1, 2]\nprotocol = \"bisection\"\n", "/nonexistent/s.toml")
    runs = {r.key: r for r in plan(study)}
    done = {f"R{r['R_nominal']:g}-s{r['seed']}": r for r in rows}
    assert set(runs) == set(done)
    assert all(runs[k].grains == r["n_grains"] + r["n_base"] for k, r in done.items())
    actual = sum((r["n_grains"] + r["n_base"]) * r["simulated_time"] / r["dt"] for r in rows)
    assert sum(r.grain_steps for r in runs.values()) == pytest.approx(actual, rel=0.10)
    wall = wall_estimate(list(runs.values()), workers=2, ranks=1, n_cores=2)
    assert wall == pytest.approx(sum(r["wall_time"] for r in rows) / 2, rel=0.10)


def test_plan_against_the_shipped_reduced_heaps():
    """The plan of heap-wedge-lengths' runs (L = 60 d on 1 rank, 240 d on 2), from a study file of their
    set-up, against their wall times: each within 35 % (the 23 shipped reduced heaps run at 0.50 to 1.08
    of THROUGHPUT_PER_CORE per rank, WEDGE_HEAP_SPEED their median; these four are among them)."""
    from granflow.study import WEDGE_HEAP_SPEED

    rows = [r for r in read_table(DATA / "heap-wedge-lengths" / "heap.csv") if r["length"] in (60.0, 240.0)]
    assert len(rows) == 4 and WEDGE_HEAP_SPEED == 0.75
    for r in rows:
        text = (f"[material]\ndt = {r['dt']!r}\n[heap]\ngeometry = \"wedge\"\nrates = [{r['rate']!r}]\n"
                f"lengths = [{r['length']!r}]\nseeds = [{r['seed']}]\nbed_depth = {r['bed_depth']!r}\n"
                f"freeze_depth = {r['freeze_depth']!r}\ninitial_angle = {r['initial_angle']!r}\n"
                f"flow_time = {r['flow_time']!r}\nfreeze_line = \"bins\"\n[engine]\nranks = {r['ranks']}\n")
        (run,) = [p for p in plan(loads("[plane]\nR = [2]\n" + text, "/nonexistent/s.toml")) if p.campaign == "heap"]
        assert run.speed == WEDGE_HEAP_SPEED
        wall = wall_estimate([run], workers=1, ranks=r["ranks"], n_cores=2)
        assert wall == pytest.approx(r["wall_time"], rel=0.35), (r["length"], r["seed"], wall, r["wall_time"])
        # without the heap's own speed the estimate falls short of every one of these runs
        assert wall * WEDGE_HEAP_SPEED < r["wall_time"]


def test_check_counts_an_rsa_base_without_drawing_it(monkeypatch):
    # random sequential adsorption stops at its target count, so the plan counts the base from the
    # coverage; drawing it (about 9 s per run at the paper's 100 d x 20 d) made --check take minutes
    import granflow.dem.plane as plane_module

    def refuse(*args, **kwargs):
        raise AssertionError("the plan drew an RSA base")

    monkeypatch.setattr(plane_module, "random_monolayer", refuse)
    study = loads("[plane]\nR = [2, 6]\nseeds = [1, 2]\nlength = 100.0\nwidth = 20.0\n", "/nonexistent/s.toml")
    target = round(0.5 * 100.0 * 20.0 / (math.pi / 4.0))
    assert [r.grains for r in plan(study)] == [s.n_grains + target for s in study.plane.setups.values()]
    monkeypatch.undo()
    assert len(next(iter(study.plane.setups.values())).base_centres()) == target  # what the run will glue


def test_wall_estimate_schedules_runs_on_workers_and_cores():
    from granflow.study import PlannedRun

    runs = [PlannedRun("plane", f"k{i}", 1000, 4000, 8000) for i in range(3)]  # 4e6 grain-steps each
    assert wall_estimate(runs, 1, 1, 4e6, n_cores=2) == pytest.approx(3.0)
    assert wall_estimate(runs, 2, 1, 4e6, n_cores=2) == pytest.approx(2.0)  # two at once, then the third
    assert wall_estimate(runs, 3, 1, 4e6, n_cores=2) == pytest.approx(1.5)  # three at once on two cores
    assert wall_estimate(runs, 1, 2, 4e6, n_cores=2) == pytest.approx(1.5)  # two ranks each
    assert wall_estimate(runs, 1, 1, 4e6, n_cores=2, upper=True) == pytest.approx(6.0)
    assert wall_estimate([], 1, 1) == 0.0


def fake_result(study, key, **extra):
    """A readable plane result for run `key` of `study`, as a finished run leaves it."""
    setup = study.plane.setups[key]
    result = {"setup": setup.to_dict(), "theta_stop": 25.0, "bracket_low": 24.5, "bracket_high": 25.5,
              "measured_thickness": setup.thickness * 0.9, "probes": [], "n_grains": 80, "n_base": 23,
              "simulated_time_probes": 2.0, "simulated_time_prepare": 0.18, "wall_time": 10.0,
              "engine_version": "LIGGGHTS-PUBLIC 3.8.0", "precision": 4.0, "protocol": "converged",
              "statistical_error": 0.5, "systematic_error": 0.1, "converged": True} | extra
    write_json(study.plane.out_dir / "results" / f"{key}.json", result)


def test_check_counts_what_is_done_and_moves_nothing(tmp_path, capsys):
    path = write(tmp_path, TINY)
    study = load(path)
    fake_result(study, "R2-s1")
    truncated = study.plane.out_dir / "results" / "R3-s1.json"
    truncated.write_text('{"theta_stop": 2')  # a run killed while writing (never atomic in practice)
    runs = {r.key: r.done for r in plan(study)}
    assert runs == {"R2-s1": True, "R3-s1": False, "R4-s1": False}
    assert main(["study", "--check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "plane: 3 runs (1 done already)" in out and re.search(r"R2-s1 .* done\n", out)
    assert "left to run: 2 runs" in out
    assert truncated.read_text() == '{"theta_stop": 2'  # --check leaves it; the run sets it aside
    # what a run would redo is what the plan says is left
    assert [s["key"] for s in study.plane.pending(warn=lambda m: None)] == ["R3-s1", "R4-s1"]


def test_a_folder_of_other_grains_or_protocol_is_refused(tmp_path, capsys):
    path = write(tmp_path, TINY)
    study = load(path)
    folder = study.plane.out_dir
    folder.mkdir(parents=True)
    write_json(folder / "campaign.json", study.plane.describe() | {"setup": study.plane.setup.to_dict() | {"friction": 0.3},
                                                                    "kind": "plane", "profile": {"engine": "liggghts"}})
    assert folder_conflicts(study) == [f"{folder / 'campaign.json'}: the runs there were made with friction = 0.3, the "
                                       "study file says 0.5; give this study another [study] out, or restore the value"]
    assert main(["study", "--check", str(path)]) == 2
    captured = capsys.readouterr()
    assert "REFUSED: " in captured.out and "friction = 0.3" in captured.err.strip()
    with pytest.raises(StudyError, match="made with friction = 0.3"):
        run_study(study, log=lambda line: None)  # before any engine is asked for
    write_json(folder / "campaign.json", study.plane.describe() | {"protocol": "bisection", "kind": "plane",
                                                                    "profile": {"engine": "liggghts"}})
    assert "holds bisection runs, not converged: give plane.protocol = \"bisection\"" in refused(capsys, path)
    # a folder from before stop_energy was recorded: its runs stopped on translational energy alone
    old = study.plane.describe()
    old["setup"] = {k: v for k, v in old["setup"].items() if k != "stop_energy"}
    write_json(folder / "campaign.json", old | {"kind": "plane", "profile": {"engine": "liggghts"}})
    assert folder_conflicts(study) == [f"campaign folder {folder} holds runs stopped on translational kinetic energy, "
                                       "not total: give plane.stop_energy = \"translational\" to resume it, or use "
                                       "another [study] out"]
    assert "give plane.stop_energy = \"translational\"" in refused(capsys, path)
    resumed = loads(path.read_text().replace("[executor]", "stop_energy = \"translational\"\n\n[executor]"), path)
    assert resumed.plane.setup.stop_energy == "translational" and folder_conflicts(resumed) == []


# --------------------------------------------------------------------------------------------------
# The analysis, on the recorded paper-grain table (no engine)


def paper_study(tmp_path, fit="", plane=""):
    """A study of the paper's grains whose plane folder holds the shipped plane-20x10 table (a copy)."""
    (tmp_path / "plane").mkdir()
    shutil.copy(PAPER_TABLE, tmp_path / "plane" / "stop_angles.csv")
    return load(write(tmp_path, "[study]\nname = \"paper grains\"\n[plane]\nR = [2, 4, 6, 10, 14, 20]\n"
                                "seeds = [1, 2]\nprotocol = \"bisection\"\nstop_energy = \"translational\"\n" + plane
                                + "[fit]\nbootstrap = 0\n" + fit))


def test_analysis_of_the_paper_grains_writes_consistent_products(tmp_path):
    study = paper_study(tmp_path)
    written = analyse(study, log=lambda line: None)
    assert [p.name for p in written] == ["phase_diagram.png", "critical_angles.csv", "report.md", "fit.json"]
    assert (tmp_path / "phase_diagram.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    numbers = json.loads((tmp_path / "fit.json").read_text())
    # mu_eff is the stop law's limit on these points (bisection: no systematic part), as test_friction measures
    law = friction.fit_stop_law(fit_study(study, bootstrap=0).datasets["DEM plane"])
    assert numbers["mu_eff"] == pytest.approx(law.mu_eff, rel=1e-12) == pytest.approx(0.3504, abs=5e-4)
    assert numbers["mu_eff_err"] == pytest.approx(0.0176, abs=5e-4)
    assert numbers["fit"]["n_points"] == 6 and numbers["material"]["friction"] == 0.5
    assert set(numbers["sensitivity"]) == {"-1 sigma", "+1 sigma"}
    # the angle table is the model at the fitted parameters
    params = ModelParameters(**{k: numbers["params"][k] for k in ("mu_eff", "a", "phi_sol", "xi", "D")})
    assert (params.xi, params.D) == (numbers["fit"]["values"]["xi"], numbers["fit"]["values"]["D"])
    check_angle_table(tmp_path / "critical_angles.csv", params)
    report = (tmp_path / "report.md").read_text()
    assert "**mu_eff = 0.3504 ± 0.018**" in report and "tan theta_stop(R -> inf)" in report
    assert f"xi = {numbers['fit']['values']['xi']:.4g} ± " in report and "| 20 | 19.18 | 20.52 | 20.86 |" in report
    assert "# The model against this study's data" in report


def test_the_phase_diagram_draws_the_stop_points_at_the_fitted_vertical_r(tmp_path, monkeypatch):
    # plot_stop_angles converts the settled (normal) thickness to vertical itself: the study hands it the
    # summary as it is, so the points drawn are the points fitted (R / cos theta_stop once, not twice)
    from granflow import plotting

    study = paper_study(tmp_path)
    drawn, real = {}, plotting.plot_stop_angles

    def spy(summary, *, ax=None, **style):
        ax = real(summary, ax=ax, **style)
        drawn["R"] = np.asarray(ax.containers[-1].lines[0].get_xdata(), dtype=float)
        return ax

    monkeypatch.setattr(plotting, "plot_stop_angles", spy)
    analyse(study, log=lambda line: None)
    fitted = fit_study(study, bootstrap=0).datasets["DEM plane"]
    assert np.allclose(drawn["R"], fitted.R, rtol=1e-12) and fitted.R.max() == pytest.approx(20.52, abs=0.01)


def check_angle_table(path, params):
    """critical_angles.csv holds theta_sed and theta_ero of the model at `params` (its phi_sol first)."""
    import csv

    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    header = list(rows[0])
    assert header[:3] == ["R", f"theta_sed@phi_sol={params.phi_sol:g}", f"theta_ero@phi_sol={params.phi_sol:g}"]
    r = np.array([float(row["R"]) for row in rows])
    sed, ero = critical_angles(r, params)
    table_sed = np.array([float(row[header[1]]) for row in rows])
    table_ero = np.array([float(row[header[2]]) for row in rows])
    assert np.array_equal(np.isnan(table_sed), np.isnan(sed)) and np.isfinite(sed).sum() > 10
    ok = np.isfinite(sed)
    assert np.allclose(table_sed[ok], sed[ok], rtol=1e-5) and np.allclose(table_ero, ero, rtol=1e-5, equal_nan=True)


def test_joint_mode_is_refused_in_words_where_it_is_singular(tmp_path):
    study = paper_study(tmp_path, fit="mu_eff = \"joint\"\n")
    with pytest.raises(StudyError, match="mu_eff = \"joint\": the data cannot constrain xi, D, mu_eff together .* "
                                         "use \"stop-limit\" instead"):
        fit_study(study)


def test_a_fixed_mu_eff_is_used_as_given(tmp_path):
    result = fit_study(paper_study(tmp_path, fit="mu_eff = 0.364\n"))
    assert result.mu_eff == 0.364 and math.isnan(result.mu_eff_err) and result.mu_eff_source == "fixed in the study file"
    assert result.params.mu_eff == 0.364 and result.sensitivity == {}


def test_thin_layers_only_give_no_limit_and_say_why(tmp_path):
    # the study asks for R <= 6 d only: the other rows of the table are left out, and the limit is not measured
    study = paper_study(tmp_path, plane="")
    study = loads(study.path.read_text().replace("R = [2, 4, 6, 10, 14, 20]", "R = [2, 4, 6]"), study.path)
    with pytest.raises(StudyError, match=r"mu_eff: the stop law cannot be fitted .* needs at least 4 stop points at 3 "
                                         r"or more thicknesses; got 3 .* add thicker layers or fix \[fit\] mu_eff to a number"):
        fit_study(study)
    few = loads(study.path.read_text().replace("R = [2, 4, 6, 10, 14, 20]", "R = [2, 4]")
                .replace("bootstrap = 0", "bootstrap = 0\nmu_eff = 0.364"), study.path)
    result = fit_study(few)
    assert isinstance(result.fit, Exception) and "too few points: 2 point(s) for 2 free parameter(s)" in str(result.fit)
    analyse(few, log=lambda line: None)
    assert "xi = refused (too few points" in (tmp_path / "report.md").read_text()
    assert json.loads((tmp_path / "fit.json").read_text())["fit"] is None


def test_no_table_yet_is_one_line(tmp_path, capsys):
    path = write(tmp_path, TINY)
    assert "no stop angles of this study's runs yet; run the study first" in refused(capsys, path, "--analyse")


def test_a_table_of_other_grains_is_not_fitted_as_these(tmp_path):
    study = paper_study(tmp_path)
    other = loads(study.path.read_text().replace("[fit]", "[material]\nfriction = 0.3\n[fit]"), study.path)
    with pytest.raises(StudyError, match="the run at 2 d \\(seed 1\\) was made with friction = 0.5, the study file says 0.3"):
        fit_study(other)
    converged = loads(study.path.read_text().replace('protocol = "bisection"', 'protocol = "converged"'), study.path)
    with pytest.raises(StudyError, match="the run at 2 d \\(seed 1\\) is a bisection measurement, the study file asks "
                                         "for converged: give plane.protocol = \"bisection\""):
        fit_study(converged)
    # the shipped table's runs stopped on translational energy (no column: the old tables' default)
    total = loads(study.path.read_text().replace('stop_energy = "translational"\n', ''), study.path)
    assert total.plane.setup.stop_energy == "total"
    with pytest.raises(StudyError, match="the run at 2 d \\(seed 1\\) was stopped on translational kinetic energy, "
                                         "the study file asks for total: give plane.stop_energy = \"translational\""):
        fit_study(total)


# --------------------------------------------------------------------------------------------------
# The grain options of the dem commands


@pytest.mark.parametrize("command", [["plane", "--R", "2"], ["heap", "--rates", "2000"]])
@pytest.mark.parametrize("option, value, words", [
    ("--diameter", "0", "argument --diameter: 0 must be > 0"), ("--density", "-1", "argument --density"),
    ("--youngs", "nan", "argument --youngs"), ("--poisson", "0.5", "argument --poisson: 0.5 is outside (0, 0.5)"),
    ("--restitution", "1", "argument --restitution: 1 is outside (0, 1)"), ("--friction", "-0.1", "argument --friction"),
    ("--rolling", "x", "argument --rolling: invalid number"),
    ("--rolling-model", "epsd", "rolling_model = 'epsd' cannot be run"),
    ("--rolling-model", "rm -rf", "rolling_model = 'rm -rf' must be one of"),
])
def test_every_grain_option_of_every_dem_command_is_checked_by_name(tmp_path, capsys, command, option, value, words):
    argv = ["dem", command[0], "--out", str(tmp_path / "c"), "--binary", "true", *command[1:], option, value]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "c").exists()


def test_grain_options_reach_the_set_up_and_its_record(tmp_path, capsys):
    failing = tmp_path / "engine"
    failing.write_text("#!/bin/sh\necho 'ERROR: a stand-in engine'\nexit 3\n")
    failing.chmod(failing.stat().st_mode | stat.S_IXUSR)
    out = tmp_path / "c"
    argv = ["dem", "plane", "--R", "2", "--out", str(out), "--binary", str(failing), "--diameter", "2e-3", "--density",
            "1200", "--youngs", "5e6", "--poisson", "0.25", "--restitution", "0.8", "--friction", "0.3", "--rolling",
            "0.05", "--rolling-model", "cdt"]
    assert main(argv) == 1  # the stand-in engine fails the run; the campaign is recorded first
    setup = json.loads((out / "campaign.json").read_text())["setup"]
    assert {k: setup[k] for k in ("diameter", "density", "youngs", "poisson", "restitution", "friction", "rolling",
                                  "rolling_model")} == {"diameter": 2e-3, "density": 1200.0, "youngs": 5e6,
                                                        "poisson": 0.25, "restitution": 0.8, "friction": 0.3,
                                                        "rolling": 0.05, "rolling_model": "cdt"}
    assert "friction" in TABLES["plane"].columns and "rolling_model" in TABLES["heap"].columns  # and in every row


# --------------------------------------------------------------------------------------------------
# One tiny real study


@pytest.mark.liggghts
def test_a_tiny_study_runs_end_to_end_and_resumes(tmp_path, capsys):
    path = write(tmp_path, TINY)
    assert main(["study", str(path)]) == 0
    out = capsys.readouterr().out
    assert "plane: 3 runs (0 done already)" in out and "cost:" in out  # the plan first
    assert "3 to run" in out and re.search(r"\[3/3\] R\d-s1: theta_stop = ", out)  # progress
    assert "wrote phase_diagram.png, critical_angles.csv, report.md, fit.json into" in out
    rows = read_table(tmp_path / "plane" / "stop_angles.csv")
    assert [(r["R_nominal"], r["seed"]) for r in rows] == [(2.0, 1), (3.0, 1), (4.0, 1)]
    assert all(r["protocol"] == "converged" and 15.0 <= r["theta_stop"] <= 30.0 for r in rows)
    assert all(r["friction"] == 0.5 and r["rolling_model"] == "epsd2" and r["length"] == 6.0 for r in rows)
    numbers = json.loads((tmp_path / "fit.json").read_text())
    assert numbers["mu_eff"] == 0.364 and numbers["mu_eff_source"] == "fixed in the study file"
    assert numbers["stop_law"] is None  # 3 points cannot fix theta1, theta2 and L: said in the report
    report = (tmp_path / "report.md").read_text()
    assert "Stop law: refused (the stop law needs at least 4 stop points" in report
    assert [f"| {r['R_nominal']:g} | {r['R_measured']:.2f} |" in report for r in rows] == [True] * 3
    params = ModelParameters(**{k: numbers["params"][k] for k in ("mu_eff", "a", "phi_sol", "xi", "D")})
    if numbers["fit"] is not None:  # 3 points, 2 parameters: a fit, though a loose one
        assert (params.xi, params.D) == (numbers["fit"]["values"]["xi"], numbers["fit"]["values"]["D"])
        assert f"xi = {params.xi:.4g} ± " in report
    else:
        assert "xi = refused (" in report
    check_angle_table(tmp_path / "critical_angles.csv", params)
    assert (tmp_path / "phase_diagram.png").read_bytes()[:4] == b"\x89PNG"
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "plane" / "results").glob("*.json")}
    # again: nothing left to run, the products written anew from the same results
    assert main(["study", str(path)]) == 0
    out = capsys.readouterr().out
    assert "(3 done already)" in out and "3 already done, 0 to run" in out
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "plane" / "results").glob("*.json")} == stamps
    # --check --calibrate measures this machine with one tiny timed preparation
    assert main(["study", "--check", "--calibrate", str(path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"at (\S+) grain-steps/s per core \(measured now \(--calibrate\)\)", out)
    assert float(re.search(r"at (\S+) grain-steps/s per core", out).group(1)) > 1e4


def test_heap_points_join_the_fit_when_the_study_has_a_heap(tmp_path):
    """The shipped heap-rates table (the paper's grains, 45 d box, four rates; read only) as the study's heap
    campaign: its usable runs (steady, parallel interface) add theta_heap points to the fit of xi and D."""
    from granflow.report import heap_measurements

    study = paper_study(tmp_path, plane="[heap]\nrates = [1000, 2000, 4000, 6000]\n")
    (tmp_path / "heap").mkdir()
    shutil.copy(DATA / "heap-rates" / "heap.csv", tmp_path / "heap" / "heap.csv")
    heap = heap_measurements(read_table(tmp_path / "heap" / "heap.csv"))
    result = fit_study(study, bootstrap=0)
    assert len(result.datasets["DEM heap"]) == len(heap) >= 1
    assert result.fit.n_points == 6 + len(heap)
    assert result.mu_eff == pytest.approx(0.3504, abs=5e-4)  # mu_eff from the plane alone
    analyse(study, log=lambda line: None)
    assert "| DEM heap | heap |" in (tmp_path / "report.md").read_text()
    # a heap table of other grains is refused like a plane one
    other = loads(study.path.read_text().replace("rates = [1000, 2000, 4000, 6000]",
                                                 "rates = [1000, 2000, 4000, 6000]\nflow_time = 2.0"), study.path)
    with pytest.raises(StudyError, match="was made with flow_time = 4.0, the study file says 2.0"):
        fit_study(other)


def test_the_phase_diagram_draws_the_heap_points_the_fit_sees(tmp_path, monkeypatch):
    # The shipped heap-rates table is from before the interface became theta_heap (that column holds the
    # surface angle there) and its R is normal to the surface: the points drawn must be the fitted ones,
    # the interface angle at the vertical R, averaged over seeds (granflow.report.heap_measurements).
    from granflow import plotting

    study = paper_study(tmp_path, plane="[heap]\nrates = [1000, 2000, 4000, 6000]\n")
    (tmp_path / "heap").mkdir()
    shutil.copy(DATA / "heap-rates" / "heap.csv", tmp_path / "heap" / "heap.csv")
    axes, real = [], plotting.plot_phase_diagram

    def spy(*args, **kwargs):
        axes.append(real(*args, **kwargs))
        return axes[-1]

    monkeypatch.setattr(plotting, "plot_phase_diagram", spy)
    analyse(study, log=lambda line: None)
    heap = fit_study(study, bootstrap=0).datasets["DEM heap"]
    drawn = [c for c in axes[0].containers if "theta_{heap}" in str(c.get_label())]
    x = np.concatenate([c.lines[0].get_xdata() for c in drawn])
    y = np.concatenate([c.lines[0].get_ydata() for c in drawn])
    got, want = np.array(sorted(zip(x, y))), np.array(sorted(zip(heap.R, heap.theta)))
    assert got.shape == want.shape and np.allclose(got, want, rtol=1e-12)

