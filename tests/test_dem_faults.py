"""Faults in campaigns that need no engine run: atomic writes, unreadable results, the folder's lock,
options refused before anything runs, a rolling model the decks cannot run, the exit status of a
campaign with failed runs, typed tables, the engine configuration."""

import json
import os
import pathlib
import shlex
import signal
import stat
import time

import pytest

from granflow.cli import main
from granflow.dem.campaign import (CSV_NAME, command_history, HEAP_CSV_NAME, TABLES, Campaign, CampaignLock, HeapCampaign,
                                   failed_runs, gather, read_table)
from granflow.dem.engine import EngineProfile
from granflow.dem.errors import CampaignBusy, ConfigError
from granflow.dem.files import TMP_PREFIX, read_result, remove_stale_tmp, write_atomic
from granflow.dem.heap import HEAP, HeapSetup
from granflow.dem.material import ROLLING_MODELS
from granflow.dem.plane import PREPARE, PROBE, PlaneSetup

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "dem"
NEVER_RUN = EngineProfile(binary="true")  # found on PATH, so the checks before the lock pass; never started


def test_atomic_write_replaces_whole_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "r.json"
    write_atomic(path, "old\n")
    write_atomic(path, "new\n")
    assert path.read_text() == "new\n" and os.listdir(tmp_path) == ["r.json"]
    (tmp_path / f"{TMP_PREFIX}r.json.abc").write_text("{\"half")  # what a kill mid-write leaves
    assert remove_stale_tmp(tmp_path) == 1 and os.listdir(tmp_path) == ["r.json"]


@pytest.mark.parametrize("text", ["", "{", "{}", "[1, 2]", '{"theta_stop": 25.0}'])
def test_unreadable_result_is_redone_with_a_warning_naming_it(tmp_path, text):
    campaign = Campaign(tmp_path, (2.0,), (1, 2), profile=NEVER_RUN)
    bad = tmp_path / "results" / "R2-s1.json"
    bad.parent.mkdir(parents=True)
    bad.write_text(text)
    warnings = []
    todo = campaign.pending(warn=warnings.append)
    assert [s["key"] for s in todo] == ["R2-s1", "R2-s2"]
    assert len(warnings) == 1 and str(bad) in warnings[0]
    assert not bad.exists() and bad.with_name("R2-s1.json.unreadable").read_text() == text
    assert read_result(bad) is None


def test_gather_leaves_out_an_unreadable_result_and_writes_atomically(tmp_path):
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "R2-s1.json").write_text("")
    warnings = []
    assert gather(tmp_path, "plane", warn=warnings.append) == []
    assert "R2-s1.json" in warnings[0]
    assert (tmp_path / CSV_NAME).read_text().startswith("R_nominal,seed,")
    assert not list(tmp_path.glob(f"{TMP_PREFIX}*"))


def test_a_second_runner_is_refused_naming_the_folder(tmp_path):
    with CampaignLock(tmp_path):
        assert (tmp_path / "campaign.lock").read_text().strip() == str(os.getpid())
        with pytest.raises(CampaignBusy, match=f"campaign folder {tmp_path} is in use .*pid {os.getpid()}"):
            Campaign(tmp_path, (2.0,), (1,), profile=NEVER_RUN).run()
        assert not (tmp_path / "results").exists()  # refused before anything was written
    with CampaignLock(tmp_path):  # released at the end of the block: free again
        pass


def test_a_second_runner_from_the_command_line_gets_one_line_and_status_2(tmp_path, capsys):
    with CampaignLock(tmp_path):
        assert main(["dem", "plane", "--R", "2", "--out", str(tmp_path), "--binary", "true"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path) in err[0] and "in use by another runner" in err[0]


@pytest.mark.parametrize("option", [
    ["--precision", "0"], ["--precision", "-1"], ["--precision", "nan"], ["--precision", "1e-9"],
    ["--workers", "0"], ["--workers", "-1"], ["--ranks", "0"], ["--ranks", "2.5"], ["--dwell", "0"],
    ["--dwell", "inf"], ["--max-dwell", "0.5", "--dwell", "1"], ["--low", "35"], ["--low", "-1"],
    ["--flow-angle", "90"], ["--seeds", "0"], ["--seeds", "1", "1"], ["--R", "2", "2"], ["--R", "0"],
    ["--base-coverage", "0.6"], ["--ke-stop", "-1e-4"], ["--length", "2"], ["--rolling-model", "epsd"],
    ["--rolling-model", "rm -rf"], ["--engine", "nosuch"], ["--dt", "0"], ["--dt", "1e-4"],
])
def test_every_plane_option_is_checked_before_anything_runs(tmp_path, capsys, option):
    argv = ["dem", "plane", "--R", "2", "--out", str(tmp_path / "c"), "--binary", "true"]
    if option[0] == "--R":
        argv = argv[:2] + argv[4:]
    assert main(argv + option) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("granflow: error:"), err
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("option", [["--rates", "0"], ["--rates", "2000", "--lengths", "-5"],
                                    ["--rates", "2000", "--workers", "0"], ["--rates", "1e7"],
                                    ["--rates", "2000", "--rolling-model", "epsd"], ["--rates", "2000", "--dt", "1e-4"]])
def test_every_heap_option_is_checked_before_anything_runs(tmp_path, capsys, option):
    assert main(["dem", "heap", "--out", str(tmp_path / "c"), "--binary", "true"] + option) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()


def test_a_campaign_with_a_failed_run_exits_non_zero_after_saving(tmp_path, capsys):
    failing = tmp_path / "failing-engine"
    failing.write_text("#!/bin/sh\necho 'ERROR: this engine always fails'\nexit 3\n")
    failing.chmod(failing.stat().st_mode | stat.S_IXUSR)
    out = tmp_path / "c"
    assert main(["dem", "plane", "--R", "2", "--out", str(out), "--binary", str(failing)]) == 1
    assert "granflow: 1 run failed (R2-s1); their errors are in" in capsys.readouterr().err
    assert failed_runs(["R2-s1", "R6-s1"]) == "2 runs failed (R2-s1, R6-s1)"
    assert "ERROR: this engine always fails" in (out / "results" / "R2-s1.error.txt").read_text()
    assert not (out / "results" / "R2-s1.json").exists()
    assert read_table(out / CSV_NAME) == []  # the table is written, with what succeeded: nothing
    assert json.loads((out / "campaign.json").read_text())["kind"] == "plane"


def test_campaign_json_keeps_every_command_that_ran_into_the_folder(tmp_path, capsys):
    # A folder grows by resumes (another length, another seed); `command` is the latest, `commands` each
    # once, in the order they first ran: the command line main() was given (not the process's own, here
    # pytest's), without --traceback. The engine fails at once, so nothing runs.
    failing = tmp_path / "failing-engine"
    failing.write_text("#!/bin/sh\nexit 3\n")
    failing.chmod(failing.stat().st_mode | stat.S_IXUSR)
    out = tmp_path / "c"
    first = ["dem", "plane", "--R", "2", "--out", str(out), "--binary", str(failing)]
    second = first[:4] + ["4"] + first[4:]
    for argv in (first, second, ["--traceback", *first]):
        assert main(argv) == 1
    recorded = json.loads((out / "campaign.json").read_text())
    assert recorded["command"] == shlex.join(["granflow", *first])
    assert recorded["commands"] == [shlex.join(["granflow", *first]), shlex.join(["granflow", *second])]
    # a run from Python (no command line) keeps the folder's commands
    campaign = Campaign(out, (2.0,), (1,), profile=EngineProfile(binary=str(failing)))
    campaign.run()
    assert json.loads((out / "campaign.json").read_text())["commands"] == recorded["commands"]
    assert json.loads((out / "campaign.json").read_text())["command"] == recorded["command"]
    # from Python (no command line) nothing is added; an empty list falls back to the old command
    assert command_history({"commands": ["a"]}, None) == ["a"]
    assert command_history({"command": "a", "commands": []}, "b") == ["a", "b"]
    # a folder shipped before the list starts it with its one command
    assert command_history({"command": "granflow dem heap --lengths 240"}, "granflow dem heap --lengths 360") == [
        "granflow dem heap --lengths 240", "granflow dem heap --lengths 360"]
    assert command_history({}, "granflow dem plane") == ["granflow dem plane"]


@pytest.mark.parametrize("model", ROLLING_MODELS)
def test_every_rolling_model_is_run_or_refused_before_a_run(model):
    """epsd2 and cdt are what the decks provide; any other model (epsd needs a rolling viscous damping
    the decks do not set) is a ConfigError from the deck check, for every stage."""
    plane, heap = PlaneSetup(rolling_model=model), HeapSetup(rolling_model=model)
    if model in ("epsd2", "cdt"):
        PREPARE.check(plane), PROBE.check(plane), HEAP.check(heap)
        return
    for template, setup in ((PREPARE, plane), (PROBE, plane), (HEAP, heap)):
        with pytest.raises(ConfigError, match=f"rolling_model = '{model}' cannot be run .* provides"):
            template.check(setup)
    with pytest.raises(ConfigError, match="run R2-s1: rolling_model"):
        Campaign("unused", (2.0,), (1,), plane, NEVER_RUN).check()


def test_shipped_tables_read_back_typed():
    plane = read_table(DATA / "plane-20x10" / CSV_NAME)
    assert plane and all(isinstance(r["seed"], int) and isinstance(r["theta_stop"], float) for r in plane)
    assert all(isinstance(r["engine_version"], str) and isinstance(r["n_probes"], int) for r in plane)
    heap = read_table(DATA / "heap-rates" / HEAP_CSV_NAME)
    assert heap and all(isinstance(r["steady"], bool) for r in heap)
    assert all(r["intermittent"] is None or isinstance(r["intermittent"], bool) for r in heap)
    assert not any(v in ("True", "False") for r in plane + heap for v in r.values())


def test_shipped_results_still_gather(tmp_path):
    for folder, kind in (("plane-20x10", "plane"), ("heap-rates", "heap")):
        copy = tmp_path / folder / "results"
        copy.mkdir(parents=True)
        for path in (DATA / folder / "results").glob("*.json"):
            (copy / path.name).write_text(path.read_text())
        rows = gather(tmp_path / folder, kind, warn=pytest.fail)
        assert len(rows) == len(list(copy.glob("*.json"))) > 0
        assert rows == read_table(DATA / folder / TABLES[kind].name) or kind == "heap"


def test_engine_profile_from_file_environment_and_overrides(tmp_path):
    config = tmp_path / "granflow.toml"
    config.write_text('[engine]\nbinary = "/opt/liggghts/bin/lmp"\nranks = 4\nlauncher = ["srun", "-n", "{ranks}"]\n')
    profile = EngineProfile.from_config(environ={"GRANFLOW_CONFIG": str(config)})
    assert (profile.binary, profile.ranks, profile.launcher, profile.engine) == (
        "/opt/liggghts/bin/lmp", 4, ("srun", "-n", "{ranks}"), "liggghts")
    assert profile.argv()[:3] == ["srun", "-n", "4"]
    env = {"GRANFLOW_CONFIG": str(config), "GRANFLOW_RANKS": "2", "GRANFLOW_ENGINE_BINARY": "liggghts"}
    assert EngineProfile.from_config(environ=env).ranks == 2
    assert EngineProfile.from_config(environ=env, ranks=3).ranks == 3
    assert EngineProfile.from_config(environ={}).binary == "liggghts"
    config.write_text("[engine]\nbinray = 'x'\n")
    with pytest.raises(ConfigError, match="unknown keys \\['binray'\\]"):
        EngineProfile.from_config(config, environ={})
    with pytest.raises(ConfigError, match="GRANFLOW_RANKS = 'two'"):
        EngineProfile.from_config(environ={"GRANFLOW_RANKS": "two"})
    with pytest.raises(ConfigError, match="engine = 'nosuch' is not one of the known engines"):
        EngineProfile.from_config(environ={"GRANFLOW_ENGINE": "nosuch"})


def test_heap_campaign_validates_its_axes():
    with pytest.raises(ConfigError, match="rates: 0"):
        HeapCampaign("unused", (45.0,), (0.0,))
    with pytest.raises(ConfigError, match="lengths: \\[45.0, 45.0\\] has repeated values"):
        HeapCampaign("unused", (45.0, 45.0), (2000.0,))


def test_engine_free_tests_are_not_marked_as_engine_tests():
    """A test that runs no engine must run where LIGGGHTS is absent: no module-wide `liggghts` mark."""
    import importlib.util

    path = pathlib.Path(__file__).with_name("test_dem_runs.py")
    spec = importlib.util.spec_from_file_location("dem_runs_under_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert not any(m.name == "liggghts" for m in getattr(module, "pytestmark", []))
    for name in ("test_missing_engine_is_a_setup_error_that_says_how_to_install_that_engine",
                 "test_bad_parameter_is_refused_before_running",
                 "test_heap_refill_beyond_the_feed_region_is_refused"):
        assert not any(m.name == "liggghts" for m in getattr(getattr(module, name), "pytestmark", [])), name


def test_campaign_json_names_the_engines_own_executables_and_keeps_what_the_user_gave():
    # The family's default binary and launcher resolve to this machine's paths (a virtual environment's
    # lmp, /usr/bin/mpirun.openmpi); campaign.json records them by name. A user's --binary stays as given.
    from granflow.dem.campaign import recorded_profile
    from granflow.dem.engine import ENGINES, EngineProfile

    for engine in ("liggghts", "lammps"):
        family = ENGINES[engine]
        got = recorded_profile(EngineProfile(engine=engine))
        assert got["binary"] == pathlib.Path(family.binary).name
        assert got["launcher"] == [pathlib.Path(family.launcher[0]).name, *family.launcher[1:]]
        assert got["engine"] == engine and got["ranks"] == 1
    mine = recorded_profile(EngineProfile(binary="/opt/dem/bin/liggghts", launcher=("srun", "-n", "{ranks}")))
    assert mine["binary"] == "/opt/dem/bin/liggghts" and mine["launcher"] == ["srun", "-n", "{ranks}"]


def test_no_shipped_campaign_records_a_path_of_the_machine_that_ran_it():
    # the committed folders (git's list where there is one: a local campaign run with --binary /abs/path
    # is the user's own business)
    import subprocess

    root = pathlib.Path(__file__).resolve().parents[1]
    listed = subprocess.run(["git", "-C", str(root), "ls-files", "data/dem"], capture_output=True, text=True)
    paths = ([root / p for p in listed.stdout.split() if p.endswith("/campaign.json")] if listed.returncode == 0
             else list((root / "data" / "dem").rglob("campaign.json")))
    assert paths
    for path in paths:
        profile = json.loads(path.read_text()).get("profile", {})
        for word in [profile.get("binary", ""), *profile.get("launcher", [])]:
            assert not word.startswith("/"), f"{path.relative_to(root)} records {word}"


def test_status_says_what_is_done_running_stopped_failed_and_to_run(tmp_path, capsys):
    # A heap campaign's folder as a runner leaves it mid-way, read without an engine: campaign.json asks
    # for 4 runs; one has a result, one failed, one is running (its engine log at step 211250 of 422500),
    # one has not started.
    from granflow.dem.campaign import CampaignLock, campaign_status, status_text

    folder = tmp_path / "heap"
    (folder / "results").mkdir(parents=True)
    (folder / "campaign.json").write_text(json.dumps({"kind": "heap", "lengths": [120.0], "rates": [2000.0, 4000.0],
                                                      "seeds": [1, 2], "command": "granflow dem heap ..."}))
    (folder / "results" / "L120-Q2000-s1.json").write_text(
        (DATA / "heap-hysteresis-above" / "results" / "L120-Q2000-s1.json").read_text())
    (folder / "results" / "L120-Q4000-s1.error.txt").write_text("ERROR: it failed\n")
    running = folder / "runs" / "L120-Q2000-s2"
    running.mkdir(parents=True)
    (running / "params.json").write_text(json.dumps({"deck": {"settle_steps": 20000, "relax_steps": 2500,
                                                              "flow_steps": 400000}}))
    (running / "log.liggghts").write_text("Step Atoms KinEng\n  211000    14797  1.5e-05\n  211250    14800  1.4e-05\n"
                                          "INFO: Particle insertion feeder: inserted 10 particle templates\n")
    # No runner holds the folder: the started run is "stopped" (redone on resume).
    got = campaign_status(folder)
    assert got["runner"] is None
    assert [(r["key"], r["state"]) for r in got["runs"]] == [
        ("L120-Q2000-s1", "done"), ("L120-Q2000-s2", "stopped"), ("L120-Q4000-s1", "failed"), ("L120-Q4000-s2", "to run")]
    # With a runner: running, at half its steps.
    with CampaignLock(folder):
        got = campaign_status(folder)
        assert got["runner"] == os.getpid()
        (run,) = [r for r in got["runs"] if r["key"] == "L120-Q2000-s2"]
        assert run["state"] == "running" and (run["step"], run["steps"]) == (211250, 422500)
        text = status_text(got)
        # On several ranks the engine's log lags its captured stdout: the more advanced one counts.
        (running / "stdout.txt").write_text("Step Atoms KinEng\n  300000    14900  1.2e-05\n")
        (run,) = [r for r in campaign_status(folder)["runs"] if r["key"] == "L120-Q2000-s2"]
        assert run["step"] == 300000
        (running / "stdout.txt").write_text("Step Atoms KinEng\n  1000    14900  1.2e-05\n")
        (run,) = [r for r in campaign_status(folder)["runs"] if r["key"] == "L120-Q2000-s2"]
        assert run["step"] == 211250 and run["pace"] is None
        # A finished engine run (one frozen interval: 12500 steps in 150 s, as LIGGGHTS 3.8 reports it)
        # sets the pace of what is left: (422500 - 211250) / (12500 / 150) s = 42.25 min. A 1-step run
        # (the deck's first) is no pace.
        (running / "log.liggghts").write_text(
            "Loop time of 150 on 2 procs for 12500 steps with 70000 atoms, finish time Wed Dec 16 17:50:34 2026\n"
            "Loop time of 1.4 on 2 procs for 1 steps with 70000 atoms, finish time Wed Dec 16 17:50:36 2026\n"
            "Step Atoms KinEng\n  211250    14800  1.4e-05\n")
        (run,) = [r for r in campaign_status(folder)["runs"] if r["key"] == "L120-Q2000-s2"]
        assert run["pace"] == pytest.approx(12500 / 150)
        assert "step 211250 of 422500 (50%), about 42 min left at its recent pace" in status_text(campaign_status(folder))
        assert "grains" not in run  # the deck's dt unknown: no balance
        # A long run's thermo lines push the last loop line back past the first 64 KiB read (LAMMPS's
        # wording, 1 rank): it is still found. Past the last step the time left is 0, not negative.
        (running / "log.liggghts").write_text(
            "Loop time of 50 on 1 procs for 2500 steps with 14000 atoms\n"
            + "".join(f"  {k}    14800  1.4e-05\n" for k in range(0, 430000, 50)))
        (run,) = [r for r in campaign_status(folder)["runs"] if r["key"] == "L120-Q2000-s2"]
        assert (running / "log.liggghts").stat().st_size > 65536
        assert run["step"] == 429950 and run["pace"] == pytest.approx(50.0)
        assert "about 0 min left at its recent pace" in status_text(campaign_status(folder))
        # The heap deck's thermo lines (step, atoms, flowing grains, KE, KE per grain) during the flow, at
        # dt = 2e-5 s: 57025 grains at step 205000, 56824 at 211250 (0.125 s later) but the window is
        # 0.1 s = 5000 steps back: from step 206000 (56900 grains), -76 grains in 0.105 s.
        (running / "params.json").write_text(json.dumps({"deck": {"settle_steps": 20000, "relax_steps": 2500,
                                                                  "flow_steps": 400000, "dt": 2e-5}}))
        (running / "log.liggghts").write_text(
            "   205000    58233          57025  0.00053215926     0.73785717\n"
            "   206000    58100          56900  0.00053       0.73\n"
            "   211250    58032          56824  0.00052285144     0.72794785\n")
        (run,) = [r for r in campaign_status(folder)["runs"] if r["key"] == "L120-Q2000-s2"]
        assert run["grains"] == 56824 and run["grains_rate"] == pytest.approx(-76 / (5250 * 2e-5))
        assert "56824 grains in the box, -724 per simulated s over the last 0.1 s" in status_text(campaign_status(folder))
        # while the bed settles (before step 22500) the grains poured are no balance
        (running / "log.liggghts").write_text("   9000    58233          57025  0.1     0.7\n"
                                              "   10000    58233          58025  0.1     0.7\n")
        (run,) = [r for r in campaign_status(folder)["runs"] if r["key"] == "L120-Q2000-s2"]
        assert run["step"] == 10000 and "grains" not in run
        # nor is the time since its start a pace for the whole run (its bed settles slower per step than
        # its flow runs): the time left of the bed's making alone, 8 min for 10000 steps, so 10 min more
        started = time.time() - 480.0
        os.utime(running / "params.json", (started, started))
        text_settling = status_text(campaign_status(folder))
        assert ("step 10000 of 422500 (2%), making its bed (its first 22500 steps): about 10 min left of it; "
                "the whole run's time left shows once its flow has run an interval") in text_settling
    assert text.splitlines()[0].endswith(
        f"4 runs: 1 done, 1 of them usable, 1 running, 1 to run, 1 failed (runner pid {os.getpid()})")
    assert "  L120-Q2000-s2: running, step 211250 of 422500 (50%)" in text and "L120-Q2000-s1" not in text
    # The probe left the lock free: a runner can take it at once.
    with CampaignLock(folder):
        pass
    # The CLI, and a folder that is not a campaign: one line, exit 2.
    assert main(["dem", "status", str(folder)]) == 0
    assert "1 failed" in capsys.readouterr().out
    assert main(["dem", "status", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a campaign folder (no campaign.json)" in err[0]
    # A good folder beside bad ones is still reported; the bad ones are named on one line, exit 2.
    assert main(["dem", "status", str(folder), str(tmp_path / "nowhere"), str(tmp_path / "nor-here")]) == 2
    out, err = capsys.readouterr()
    assert "1 failed" in out
    err = err.strip().splitlines()
    assert len(err) == 1 and "nowhere: not a campaign folder" in err[0] and "nor-here: not a campaign folder" in err[0]


def test_status_pace_averages_the_latest_ten_minutes_of_engine_runs_so_one_slowed_interval_weighs_little(tmp_path):
    # A frozen heap's flow intervals (12500 steps each, LIGGGHTS 3.8's wording) in two segments' logs,
    # latest output first. Segment 3: 200 s, then one interval slowed to 400 s by work beside it, then
    # 190 s. The latest loops are taken whole until they add up to 600 s: 190 + 400 + 200 s, so the pace
    # is 3 x 12500 steps / 790 s (47.5 steps/s). The last interval alone would give 65.8 steps/s, the
    # slowed one alone 31.3.
    from granflow.dem.campaign import PACE_WINDOW, _recent_pace

    def loops(*seconds):
        return "".join(f"Loop time of {t} on 2 procs for 12500 steps with 50000 atoms\n   100    50000\n"
                       for t in seconds)

    older, latest = tmp_path / "older.txt", tmp_path / "latest.txt"
    older.write_text(loops(180, 180))
    latest.write_text(loops(200, 400, 190) + "Loop time of 1.2 on 2 procs for 1 steps with 50000 atoms\n")
    assert PACE_WINDOW == 600.0
    assert _recent_pace([latest, older]) == pytest.approx(3 * 12500 / 790)
    # Less than the window in the latest output: the earlier segment's runs fill it up.
    latest.write_text(loops(400))
    assert _recent_pace([latest, older]) == pytest.approx(3 * 12500 / 760)
    # All there is, if less than the window; None before any run of at least PACE_MIN_STEPS finished.
    assert _recent_pace([latest]) == pytest.approx(12500 / 400)
    latest.write_text("Loop time of 1.2 on 2 procs for 1 steps with 50000 atoms\n")
    assert _recent_pace([latest, tmp_path / "missing.txt"]) is None


def test_status_pace_in_the_flow_leaves_the_slower_settling_out(tmp_path):
    # A frozen heap's first segment as LIGGGHTS 3.8 prints it (steps as in the shipped runs): run 1, the
    # bed's settling (20000 steps, 1000 s: 20 steps/s), its relaxing (2500 steps, 50 s), then flow
    # intervals of 12500 steps at 125 s (100 steps/s). Over the latest 600 s the settling would count
    # (two intervals, the relax and the settle: 47500 steps / 1300 s, 36.5 steps/s); in the flow, from
    # step 22500 on, the two intervals alone count: 100 steps/s, and the time left follows them.
    from granflow.dem.campaign import _engine_progress, _recent_pace, status_text

    def run(first, steps, seconds):
        return (f"   {first}    50000\n   {first + steps}    50000\n"
                f"Loop time of {seconds} on 2 procs for {steps} steps with 50000 atoms\n")

    run_dir = tmp_path / "L240-Q2500-s1"
    run_dir.mkdir()
    (run_dir / "params.json").write_text(json.dumps({"deck": {"settle_steps": 20000, "relax_steps": 2500,
                                                              "flow_steps": 250000, "dt": 2e-5}}))
    out = run_dir / "stdout.txt"
    start = run(0, 1, 0.5) + run(1, 20000, 1000.0) + run(20001, 2500, 50.0)
    out.write_text(start + run(22501, 12500, 125.0) + run(35001, 12500, 125.0) + "   50000    50000\n")
    assert _recent_pace([out]) == pytest.approx(47500 / 1300.0)
    assert _recent_pace([out], since=22500) == pytest.approx(100.0)
    progress = _engine_progress(run_dir)
    assert {k: progress[k] for k in ("step", "steps", "flow_from", "pace_before_flow")} == {
        "step": 50000, "steps": 272500, "flow_from": 22500, "pace_before_flow": False}
    assert progress["pace"] == pytest.approx(100.0)

    def status(progress):
        return status_text({"folder": str(tmp_path), "kind": "heap", "runner": None, "runs": [
            {"key": run_dir.name, "state": "running"} | progress]})

    assert "step 50000 of 272500 (18%), about 37 min left at its recent pace" in status(progress)
    # Before the flow's first interval has finished, the pace is the bed's making's (settling and all),
    # which would put the end at 189 min: the status gives no time left until the flow's has run.
    out.write_text(start + "   30000    50000\n")
    progress = _engine_progress(run_dir)
    assert progress["pace"] == pytest.approx(22500 / 1050.0) and progress["pace_before_flow"] is True
    assert status(progress).endswith(
        "step 30000 of 272500 (11%); the whole run's time left shows once its flow has run an interval")


def test_status_tells_a_run_the_runner_has_not_reached_yet_from_the_one_it_runs(tmp_path):
    # A heap campaign of two runs, one worker. The first runner stopped during the first run (its
    # job.json, written at its start, an hour ago); a new runner took the folder 10 min ago and runs the
    # second first (as a command that lists it first does). Only the second is running: the first
    # waits for the runner, which goes on after its finished segment when it reaches it.
    from granflow.dem.campaign import CampaignLock, campaign_status, status_text

    folder = tmp_path / "heap"
    (folder / "results").mkdir(parents=True)
    (folder / "campaign.json").write_text(json.dumps({"kind": "heap", "lengths": [240.0], "rates": [600.0, 5000.0],
                                                      "seeds": [1], "command": "granflow dem heap ..."}))
    now = time.time()
    stopped, current = folder / "runs" / "L240-Q5000-s1", folder / "runs" / "L240-Q600-s1"
    for run_dir, started in ((stopped, now - 3600.0), (current, now - 590.0)):
        run_dir.mkdir(parents=True)
        (run_dir / "job.json").write_text("{}")
        os.utime(run_dir / "job.json", (started, started))
        (run_dir / "params.json").write_text(json.dumps({"deck": {"settle_steps": 20000, "relax_steps": 2500,
                                                                  "flow_steps": 400000}}))
        (run_dir / "log.liggghts").write_text("Step Atoms KinEng\n  21000    14797  1.5e-05\n")
    with CampaignLock(folder):
        os.utime(folder / "campaign.lock", (now - 600.0, now - 600.0))
        got = {r["key"]: r for r in campaign_status(folder)["runs"]}
        assert got["L240-Q600-s1"]["state"] == "running" and got["L240-Q600-s1"]["step"] == 21000
        assert got["L240-Q5000-s1"]["state"] == "waiting" and "step" not in got["L240-Q5000-s1"]
        text = status_text(campaign_status(folder))
        assert text.splitlines()[0].endswith(f"2 runs: 1 running, 1 waiting (runner pid {os.getpid()})")
        assert ("L240-Q5000-s1: waiting (stopped before this runner took the folder; it has not reached it yet)"
                in text)
        # When the runner reaches it, the run's start rewrites its job.json: running.
        os.utime(stopped / "job.json", (now, now))
        got = {r["key"]: r for r in campaign_status(folder)["runs"]}
        assert got["L240-Q5000-s1"]["state"] == "running"
    # With no runner both are stopped.
    assert {r["state"] for r in campaign_status(folder)["runs"]} == {"stopped"}


def test_status_of_a_running_plane_run_says_how_long_how_many_probes_and_its_last_line(tmp_path):
    # A plane run logs each step of its measurement to progress.log (run_job); the status reads it back.
    from granflow.dem.campaign import CampaignLock, campaign_status, status_text

    folder = tmp_path / "plane"
    (folder / "results").mkdir(parents=True)
    (folder / "campaign.json").write_text(json.dumps({"kind": "plane", "thicknesses": [14.0], "seeds": [1]}))
    run_dir = folder / "runs" / "R14-s1"
    (run_dir / "prepare").mkdir(parents=True)
    (run_dir / "prepare" / "params.json").write_text("{}")
    started = time.time() - 600.0
    os.utime(run_dir / "prepare" / "params.json", (started, started))
    with CampaignLock(folder):
        (run,) = campaign_status(folder)["runs"]
        assert run["state"] == "running" and run["probes"] == 0 and run["elapsed"] == pytest.approx(600.0, abs=30.0)
        assert "R14-s1: running for 10 min; last: preparing the layer" in status_text(campaign_status(folder))
        (run_dir / "progress.log").write_text(
            "prepared R=13.49 d (32289 grains), KE/grain at 30 deg = 0.0123 m g d\n"
            "probe 15.000 deg (dwell 1 s): stopped (KE/grain 1e-06 m g d, 1.20 s simulated)\n"
            "probe 22.500 deg (dwell 1 s): flowing (KE/grain 0.004 m g d, 3.00 s simulated)\n\n")
        (run,) = campaign_status(folder)["runs"]
        assert run["probes"] == 2 and run["last"].startswith("probe 22.500 deg (dwell 1 s): flowing")
        assert ("R14-s1: running for 10 min, 2 probes so far; last: probe 22.500 deg (dwell 1 s): flowing"
                in status_text(campaign_status(folder)))
        # Resumed 2 min ago: the rerun logs the probes it read back again; they are counted once, and the
        # time is the rerun's.
        (run_dir / "job.json").write_text("{}")
        rerun = time.time() - 120.0
        os.utime(run_dir / "job.json", (rerun, rerun))
        os.utime(folder / "campaign.lock", (rerun - 5.0, rerun - 5.0))  # the runner took the folder just before
        with open(run_dir / "progress.log", "a") as fh:
            fh.write("resuming the interrupted run: its finished stages are read back\n"
                     "prepared R=13.49 d (32289 grains), KE/grain at 30 deg = 0.0123 m g d; read back from the "
                     "interrupted run\n"
                     "probe 15.000 deg (dwell 1 s): stopped (KE/grain 1e-06 m g d, 1.20 s simulated; read back "
                     "from the interrupted run)\n")
        (run,) = campaign_status(folder)["runs"]
        assert run["probes"] == 1 and run["resumed"] and run["elapsed"] == pytest.approx(120.0, abs=30.0)
        assert ("R14-s1: running for 2 min since it was resumed, 1 probe so far; last: probe 15.000 deg"
                in status_text(campaign_status(folder)))
    # With no runner the run is "stopped" and nothing is read from its log.
    (run,) = campaign_status(folder)["runs"]
    assert run["state"] == "stopped" and "last" not in run


@pytest.mark.parametrize("kind, argv, recorded", [
    ("heap", ["--rates", "2000"], {"dt": 2e-5}),
    ("heap", ["--rates", "2000", "--dt", "2e-5"], {"dt": 1e-5}),
    ("plane", ["--R", "2"], {"friction": 0.3}),
    ("plane", ["--R", "2", "--length", "40"], {"length": 20.0}),
])
def test_a_folder_is_not_resumed_with_another_set_up(tmp_path, capsys, kind, argv, recorded):
    # A campaign folder made at dt = 2e-5 s (or other grains, another footprint) resumed by a command
    # that gives another value: refused in one line naming the field, before anything runs.
    from granflow.dem.heap import HeapSetup
    from granflow.dem.plane import PlaneSetup

    out = tmp_path / "c"
    out.mkdir()
    setup = (HeapSetup() if kind == "heap" else PlaneSetup()).to_dict() | recorded
    (out / "campaign.json").write_text(json.dumps({"kind": kind, "profile": {"engine": "liggghts"}, "setup": setup,
                                                   "protocol": "converged", "longest_dwell": 4.0}))
    assert main(["dem", kind, "--out", str(out), "--binary", "true", *argv]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    name, value = next(iter(recorded.items()))
    assert f"was run with {name} = {value!r}" in err and "give the same value to resume it" in err
    assert not (out / "results").exists()


def test_a_folder_from_before_freezing_is_not_resumed_with_freezing(tmp_path, capsys):
    # A folder whose campaign.json has no freeze_depth (shipped before freezing) ran every grain free:
    # resuming it with --freeze-depth would mix two set-ups in one table.
    from granflow.dem.heap import HeapSetup

    out = tmp_path / "c"
    out.mkdir()
    setup = HeapSetup(geometry="wedge").to_dict()
    del setup["freeze_depth"], setup["freeze_interval"]
    (out / "campaign.json").write_text(json.dumps({"kind": "heap", "profile": {"engine": "liggghts"}, "setup": setup}))
    argv = ["dem", "heap", "--out", str(out), "--binary", "true", "--rates", "2000", "--geometry", "wedge"]
    assert main([*argv, "--freeze-depth", "18"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "was run before freeze_depth existed (as 0.0), not 18.0" in err
    assert not (out / "results").exists()


def test_a_frozen_folder_from_before_the_freeze_line_resumes_only_with_its_own_line(tmp_path, capsys):
    # A folder frozen before the freeze line was recorded ran it flat per bin: the default (linear) is
    # refused in one line that says how to resume; --freeze-line bins gets past the set-up check (and
    # the engine, here `true`, then fails the run: exit 1, nothing recorded).
    from granflow.dem.heap import HeapSetup

    out = tmp_path / "c"
    out.mkdir()
    setup = HeapSetup(geometry="wedge", freeze_depth=18.0).to_dict()
    del setup["freeze_line"]
    (out / "campaign.json").write_text(json.dumps({"kind": "heap", "profile": {"engine": "liggghts"}, "setup": setup}))
    argv = ["dem", "heap", "--out", str(out), "--binary", "true", "--rates", "2000", "--geometry", "wedge",
            "--freeze-depth", "18"]
    assert main(argv) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "was run before freeze_line existed (as 'bins'), not 'linear'" in err and "--freeze-line bins" in err
    assert main([*argv, "--freeze-line", "bins"]) == 1
    assert json.loads((out / "campaign.json").read_text())["setup"]["freeze_line"] == "bins"


def test_a_folder_from_before_the_base_option_resumes_only_with_an_rsa_base(tmp_path, capsys):
    # Every heap folder shipped before the heap's base option ran an rsa base over the wedge's wall:
    # resuming one with --base sealed is refused; --base rsa (the default) gets past the set-up check
    # (the engine, here `true`, then fails the run: exit 1, nothing recorded).
    from granflow.dem.heap import HeapSetup

    out = tmp_path / "c"
    out.mkdir()
    setup = HeapSetup(geometry="wedge").to_dict()
    del setup["base"]
    (out / "campaign.json").write_text(json.dumps({"kind": "heap", "profile": {"engine": "liggghts"}, "setup": setup}))
    argv = ["dem", "heap", "--out", str(out), "--binary", "true", "--rates", "2000", "--geometry", "wedge"]
    assert main([*argv, "--base", "sealed"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "was run before base existed (as 'rsa'), not 'sealed'" in err
    assert main(argv) == 1
    assert not (out / "results").exists() or not list((out / "results").glob("*.json"))


def test_a_plane_folder_from_before_the_base_option_resumes_only_with_an_rsa_base(tmp_path, capsys):
    # The plane folders shipped before --base (plane-20x10 and its checks) ran the rsa base too.
    from granflow.dem.plane import PlaneSetup

    out = tmp_path / "c"
    out.mkdir()
    setup = PlaneSetup().to_dict()
    del setup["base"]
    (out / "campaign.json").write_text(json.dumps({"kind": "plane", "profile": {"engine": "liggghts"}, "setup": setup,
                                                   "protocol": "converged", "longest_dwell": 4.0}))
    assert main(["dem", "plane", "--out", str(out), "--binary", "true", "--R", "2", "--base", "jammed"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "was run before base existed (as 'rsa'), not 'jammed'" in err
    assert not (out / "results").exists()


def test_freezing_a_filled_box_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["dem", "heap", "--out", str(out), "--binary", "true", "--rates", "2000", "--freeze-depth", "18"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "freeze_depth applies to the reduced heap only (geometry wedge)" in err and not out.exists()


def test_an_engine_stopped_from_outside_is_a_failed_run_not_a_result(engine_profile, tmp_path):
    """SIGTERM to the engine alone (a scheduler's, an operator's), mid-run. LIGGGHTS catches it, writes a
    forced restart, ends its loop early and exits 0, as if its deck had finished: a 100 d x 20 d probe
    stopped so was once recorded as a flowing probe of 0.00 s. Whatever the engine does, the run must
    raise (RunIncomplete or RunFailed) and leave no result behind."""
    import threading

    from granflow.dem.errors import RunFailed
    from granflow.dem.plane import PREPARE, PlaneSetup

    setup = PlaneSetup(thickness=2.0, length=8.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=2.0)
    run_dir = tmp_path / "prepare"
    outcome = {}

    def run():
        try:
            outcome["run"] = PREPARE.execute(setup, run_dir, engine_profile)
        except Exception as exc:  # noqa: BLE001 - the test inspects what it was
            outcome["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    log = run_dir / engine_profile.log_name
    deadline = time.monotonic() + 60.0
    engine = None
    while time.monotonic() < deadline and engine is None:  # the engine, once it logs its flow run's steps
        time.sleep(0.2)
        if log.exists() and log.read_text(errors="replace").count("Step") >= 3:
            for entry in pathlib.Path("/proc").iterdir():
                try:
                    if entry.name.isdigit() and pathlib.Path(os.readlink(entry / "cwd")) == run_dir.resolve() \
                            and b"-in" in (entry / "cmdline").read_bytes():
                        engine = int(entry.name)
                except OSError:
                    continue
    assert engine is not None, "the engine did not reach its flow run"
    os.kill(engine, signal.SIGTERM)
    thread.join(timeout=120)
    assert "run" not in outcome and isinstance(outcome.get("error"), RunFailed)  # RunIncomplete is a RunFailed
    assert not (run_dir / "result.json").exists()


def test_status_says_which_finished_heap_runs_give_no_point_and_why(tmp_path, capsys):
    # Recorded results: the theta_heap(R) campaign's Q = 600 run (intermittent: surface-speed CV 1.32,
    # stalled 55 %), the box-length study's first L = 360 d run (its flow 1.3 d from the frozen bed, under
    # the 2 d guard), a usable L = 120 d heap, and two round-1 heaps from before the usable flag (judged on
    # their columns as the report judges them: Q = 2000 usable, Q = 1000's interface not parallel).
    from granflow.dem.campaign import campaign_status, status_text

    folder = tmp_path / "heap"
    (folder / "results").mkdir(parents=True)
    recorded = {"L240-Q600-s1": DATA / "heap-saturated-rates" / "results" / "L240-Q600-s1.json",
                "L360-Q2000-s1": DATA / "heap-wedge-lengths" / "results" / "L360-Q2000-s1.json",
                "L120-Q2000-s1": DATA / "heap-hysteresis-above" / "results" / "L120-Q2000-s1.json",
                "L45-Q1000-s1": DATA / "heap-rates" / "results" / "L45-Q1000-s1.json",
                "L45-Q2000-s1": DATA / "heap-rates" / "results" / "L45-Q2000-s1.json"}
    for key, path in recorded.items():
        (folder / "results" / f"{key}.json").write_text(path.read_text())
    # A result that does not read as the runner reads it (as {} or one missing a required column) is not
    # done: the runner sets it aside and runs it again.
    (folder / "results" / "L45-Q4000-s1.json").write_text("{}")
    (folder / "campaign.json").write_text(json.dumps({"kind": "heap", "lengths": [120.0], "rates": [2000.0],
                                                      "seeds": [1, 2], "command": "granflow dem heap ..."}))
    got = {r["key"]: r for r in campaign_status(folder)["runs"]}
    assert got["L120-Q2000-s1"]["usable"] is True and "not_usable" not in got["L120-Q2000-s1"]
    assert got["L45-Q2000-s1"]["usable"] is True
    assert got["L240-Q600-s1"]["not_usable"] == [
        "intermittent (surface-speed CV 1.32, above 0.5; stalled 55 % of the time, over 20 %)"]
    assert got["L360-Q2000-s1"]["not_usable"] == ["the flow came 1.3 d from the glued or frozen bed (under 2 d)"]
    assert got["L45-Q1000-s1"]["not_usable"] == ["interface 28.10 ± 0.82° not parallel to the surface 24.61°"]
    assert "usable" not in got["L120-Q2000-s2"] and "usable" not in got["L45-Q4000-s1"]
    assert got["L45-Q4000-s1"]["state"] == "to run" and got["L45-Q4000-s1"]["unreadable_result"] is True
    lines = status_text(campaign_status(folder)).splitlines()
    assert lines[0].endswith("7 runs: 5 done, 2 of them usable, 2 to run (no runner)")
    assert ("  L45-Q4000-s1: to run (its result file is empty, truncated or incomplete: a rerun of the command "
            "sets it aside and runs it again)") in lines
    assert "  L240-Q600-s1: done, not usable: intermittent (surface-speed CV 1.32, above 0.5; stalled 55 % of " \
           "the time, over 20 %)" in lines
    assert not any(line.startswith(("  L120-Q2000-s1", "  L45-Q2000-s1")) for line in lines)
    assert main(["dem", "status", "--format", "json", str(folder)]) == 0
    (shown,) = json.loads(capsys.readouterr().out)
    assert {r["key"]: r.get("usable") for r in shown["runs"]} == {
        "L120-Q2000-s1": True, "L120-Q2000-s2": None, "L240-Q600-s1": False, "L360-Q2000-s1": False,
        "L45-Q1000-s1": False, "L45-Q2000-s1": True, "L45-Q4000-s1": None}


def test_heap_unusable_reasons_name_each_failed_test_and_never_raise():
    from granflow.report import heap_unusable_reasons

    good = json.loads((DATA / "heap-hysteresis-above" / "results" / "L120-Q2000-s1.json").read_text())
    assert heap_unusable_reasons(good) == []
    assert heap_unusable_reasons(good | {"steady": False, "usable": False}) == ["never steady"]
    (why,) = heap_unusable_reasons(good | {"parallel": False, "usable": False})
    assert why == (f"interface {good['theta_interface']:.2f} ± {good['theta_interface_err']:.2f}° not parallel "
                   f"to the surface {good['theta_surface']:.2f}°")
    assert heap_unusable_reasons(good | {"parallel": False, "usable": False, "theta_interface": float("nan")}) == [
        "no interface fitted"]
    assert heap_unusable_reasons(good | {"usable": False, "theta_heap": None, "R": "nan"}) == [
        "no flowing thickness R", "no theta_heap"]
    # Q = 1000 at L = 240 d: its CV trips the limit, its stalled share (20 %) does not (the limit is "over 20 %")
    q1000 = json.loads((DATA / "heap-saturated-rates" / "results" / "L240-Q1000-s1.json").read_text())
    assert heap_unusable_reasons(q1000) == ["intermittent (surface-speed CV 0.79, above 0.5)"]
    assert heap_unusable_reasons(good | {"intermittent": None, "usable": False}) == ["intermittency not judged"]
    # Malformed results read as unknowns, never as a traceback (dem status reads every folder's results).
    for bad in ({"intermittency": {"cv": None}}, {"intermittency": {}}, {"intermittency": [1, 2]},
                {"intermittency": "high"}):
        assert heap_unusable_reasons(good | {"intermittent": True, "usable": False} | bad) == ["intermittent"]
    assert heap_unusable_reasons(good | {"guard_ok": False, "guard_distance": None, "usable": False}) == [
        "the flow reached the glued or frozen bed"]
    assert heap_unusable_reasons(good | {"parallel": "yes", "usable": False}) == ["its parallel flag does not read"]
    assert heap_unusable_reasons(good | {"usable": False}) == [
        "not usable (its usable flag says so, no recorded check does)"]
    assert heap_unusable_reasons({"usable": "True", "steady": "True"}) == ["never steady"]


def test_heap_unusable_reasons_agree_with_what_the_tables_count_on_every_shipped_heap_run():
    # What dem status calls usable is what dem compare and the report take (compare._is_usable: the
    # run's own flag, else the report's test on its columns), on every heap row shipped under data/dem.
    from granflow.dem.compare import _is_usable
    from granflow.report import heap_unusable_reasons

    rows = [row for path in sorted(DATA.glob("*/heap.csv")) for row in read_table(path)]
    assert len(rows) > 40
    for row in rows:
        assert (not heap_unusable_reasons(row)) is _is_usable(row), (row["length"], row["rate"], row["seed"])
    assert sum(_is_usable(r) for r in rows) < len(rows)  # the shipped rows include runs that give no point


def test_a_finished_heap_runs_line_says_why_it_gives_no_point_instead_of_nans():
    from granflow.dem.campaign import heap_headline

    usable = {"usable": True, "steady": True, "theta_heap": 21.466, "R": 7.79, "steady_start": 2.3, "intermittent": False,
              "wall_time": 9327.4}
    assert heap_headline(usable) == "theta_heap = 21.47 deg, R = 7.79 d, steady from 2.30 s, intermittent = False"
    assert HeapCampaign.headline(usable).endswith("intermittent = False; 9327 s")
    # never steady (the width test's 15 d seed 2 in its first 5 s): no NaNs, and how to lengthen it
    never = {"steady": False, "theta_heap": float("nan"), "R": float("nan"), "steady_start": float("nan"),
             "intermittent": None, "wall_time": 10650.0, "setup": {"flow_time": 5.0, "checkpoint_interval": 1.0}}
    line = HeapCampaign.headline(never)
    assert "nan" not in line and line.startswith("not usable: never steady in its 5 s of flow; its command with a "
                                                 "longer --flow-time reads its segments back")
    one_run = never | {"setup": {"flow_time": 8.0, "checkpoint_interval": 0.0}}
    assert "again from the start" in heap_headline(one_run)
    # steady but flagged: its numbers, then why not
    guard = usable | {"usable": False, "guard_ok": False, "guard_distance": 1.2, "parallel": True}
    assert heap_headline(guard).startswith("theta_heap = 21.47 deg") and "not usable: the flow came 1.2 d" in heap_headline(guard)
