"""An interrupted plane run goes on from its finished stages instead of starting again.

A plane run is a prepare and a chain of probes, each its own engine run that writes result.json only
once its results were read. A rerun of the same job (same spec, job.json) reads back every stage whose
inputs (params.json, as the stage would write it now) are unchanged and runs the rest. The tests that
need no engine check the comparisons on recorded folders; the real ones interrupt tiny runs of both
engines the way a kill leaves them and compare the resumed result with the uninterrupted one.
"""

import json
import os
import pathlib
import shutil
import sys

import pytest

from granflow.dem.campaign import (Campaign, _job_record, campaign_status, job_differences, resumable_job, run_job,
                                   status_text)
from granflow.dem.deck import deck_includes, resolve_deck
from granflow.dem.engine import EngineProfile
from granflow.dem.errors import SetupError
from granflow.dem.files import write_json
from granflow.dem.plane import PROBE, PlaneSetup, Probe, probe
from stand_in_engine import StandInEngine

TINY = PlaneSetup(thickness=2.0, length=6.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=0.05,
                  dwell=0.25, max_dwell=0.5)


#: An engine line that cannot run: a probe that tries to run fails (SetupError), one read back does not.
NO_ENGINE = EngineProfile(binary="/nonexistent/granflow-test-engine")


def _recorded_probe(folder, setup=TINY, theta=22.5, restart_in="/x/prepare/flowing.restart", stopped=False):
    """A probe folder as a finished probe leaves it (no engine): params.json, result.json, end state."""
    folder.mkdir(parents=True)
    context = dict(theta=theta, restart_in=restart_in, restart_out="end.restart", dwell=setup.dwell, part=1)
    write_json(folder / "params.json", PROBE.planned_params(setup, NO_ENGINE, **context))
    name = PROBE.deck_for("liggghts")
    (folder / "in.deck").write_text(resolve_deck(name, PROBE.variables(setup, **context), PROBE.title))
    for include, text in deck_includes(name).items():
        (folder / include).write_text(text)
    (folder / "end.restart").write_bytes(b"state")
    record = Probe(theta=theta, stopped=stopped, simulated_time=0.25, wall_time=3.0, ke_final=0.01,
                   run_dir=str(folder.resolve()), end_state=str((folder / "end.restart").resolve()), dwell=setup.dwell)
    write_json(folder / "result.json", record.__dict__)
    return record


def test_a_finished_probe_with_the_same_inputs_is_read_back_and_nothing_runs(tmp_path):
    folder = tmp_path / "probe-02-022.500"
    _recorded_probe(folder)
    # The binary does not exist: a probe that ran would fail, so this one was read back.
    back = probe(TINY, folder, 22.5, "/x/prepare/flowing.restart", NO_ENGINE, resume=True)
    assert back.reused and back.theta == 22.5 and not back.stopped and back.wall_time == 3.0
    assert back.end_state == str((folder / "end.restart").resolve())
    assert PROBE.finished(TINY, folder, NO_ENGINE, theta=22.5, restart_in="/x/prepare/flowing.restart",
                          restart_out="end.restart", dwell=TINY.dwell, part=1) is not None
    assert PROBE.finished(TINY, folder, EngineProfile(ranks=2), theta=22.5, restart_in="/x/prepare/flowing.restart",
                          restart_out="end.restart", dwell=TINY.dwell, part=1) is None  # another engine line


def test_a_probe_that_ended_in_an_extension_is_read_back_with_that_extensions_end_state(tmp_path):
    # A layer still decelerating at the end of its dwell got more dwells (extension-1, extension-2); the
    # record names another checkout's path: the state is found in this folder's last extension.
    folder = tmp_path / "probe-03-026.250"
    record = _recorded_probe(folder)
    (folder / "extension-2").mkdir()
    (folder / "extension-2" / "end.restart").write_bytes(b"state")
    write_json(folder / "result.json", record.__dict__ | {
        "end_state": "/elsewhere/probe-03-026.250/extension-2/end.restart", "run_dir": "/elsewhere/probe-03-026.250"})
    back = probe(TINY, folder, 22.5, "/x/prepare/flowing.restart", NO_ENGINE, resume=True)
    assert back.reused and back.end_state == str((folder / "extension-2" / "end.restart").resolve())
    assert back.run_dir == str(folder)


@pytest.mark.parametrize("change", ["theta", "restart_in", "setup", "dwell", "no result", "half result",
                                    "no end state", "deck", "include"])
def test_a_probe_whose_inputs_or_record_differ_is_cleared_and_not_read_back(tmp_path, change):
    folder = tmp_path / "probe-02-022.500"
    _recorded_probe(folder)
    theta, restart_in, setup, dwell = 22.5, "/x/prepare/flowing.restart", TINY, None
    if change == "theta":
        theta = 22.25
    elif change == "dwell":  # the same count of checks in the deck (13 of 0.02 s), another dwell
        dwell = TINY.dwell - 0.005
    elif change == "restart_in":
        restart_in = "/x/probe-01-030.000/end.restart"
    elif change == "setup":
        setup = PlaneSetup(**TINY.to_dict() | {"ke_stop": 1e-5})
    elif change == "no result":
        (folder / "result.json").unlink()  # killed mid-dwell: result.json comes last
    elif change == "half result":
        (folder / "result.json").write_text('{"theta": 22.5, "stopp')
    elif change == "deck":  # the deck shipped now is not the one that ran
        (folder / "in.deck").write_text((folder / "in.deck").read_text() + "\n# edited\n")
    elif change == "include":
        (folder / "material.in").write_text("# another material\n")
    else:
        (folder / "end.restart").unlink()  # a flowing probe's end is where the next ones start
    (folder / "extension-1").mkdir()  # what a killed probe's extension left
    with pytest.raises(SetupError):  # it tried to run: the engine is missing
        probe(setup, folder, theta, restart_in, NO_ENGINE, dwell=dwell, resume=True)
    assert not (folder / "extension-1").exists() and not (folder / "result.json").exists()


def _spec(tmp_path, **extra):
    return {"kind": "plane", "key": "R2-s1", "run_dir": str(tmp_path / "runs" / "R2-s1"),
            "result_path": str(tmp_path / "results" / "R2-s1.json"), "setup": TINY.to_dict(),
            "profile": {"engine": "liggghts"}, "low": 15.0, "precision": 4.0, "protocol": "converged"} | extra


def test_a_run_folder_resumes_only_for_the_same_job_and_a_resumable_kind(tmp_path):
    spec = _spec(tmp_path)
    run_dir = tmp_path / "runs" / "R2-s1"
    assert not resumable_job(spec)  # no folder
    run_dir.mkdir(parents=True)
    assert not resumable_job(spec)  # a folder from before job.json: redone
    write_json(run_dir / "job.json", {k: v for k, v in spec.items()})
    assert resumable_job(spec | {"attempt": "123-456"})  # every rerun has a new attempt id
    assert not resumable_job(spec | {"precision": 2.0})
    assert not resumable_job(spec | {"profile": {"engine": "liggghts", "ranks": 2}})
    (run_dir / "job.json").write_text('{"kind": "pla')
    assert not resumable_job(spec)
    heap = spec | {"kind": "heap"}
    write_json(run_dir / "job.json", heap)
    assert not resumable_job(heap)  # one engine run: nothing to go on from


class _Holds:
    """An executor that runs nothing: its jobs fail at once, as a cluster job lost before it starts."""

    def submit(self, fn, spec):
        import concurrent.futures

        future = concurrent.futures.Future()
        future.set_exception(RuntimeError("not run"))
        return future


def test_a_stopped_run_that_will_not_resume_is_named_with_what_changed_before_it_starts_anew(tmp_path):
    # An engine line that exists (the check before a run finds it); nothing runs it here.
    campaign = Campaign(tmp_path, (2.0,), (1,), TINY, profile=EngineProfile(binary=sys.executable), precision=4.0)
    (spec,) = campaign.specs()
    run_dir = pathlib.Path(spec["run_dir"])
    assert job_differences(spec) is None  # nothing ran
    _recorded_probe(run_dir / "probe-01-015.000")
    write_json(run_dir / "job.json", _job_record(spec | {"profile": spec["profile"] | {"ranks": 2}, "precision": 2.0}))
    assert job_differences(spec) == ["precision", "profile.ranks"]
    assert job_differences(spec | {"attempt": "1-2", "profile": spec["profile"] | {"timeout": 60.0, "ranks": 2},
                                   "precision": 2.0}) == []  # neither changes a stage
    lines = []
    campaign.run(executor=_Holds(), log=lines.append)
    assert ("  R2-s1: its interrupted run ran with other precision, profile.ranks: it starts anew "
            "(1 finished stage not read back)") in lines
    # The same job: it goes on, and the line says so instead.
    write_json(run_dir / "job.json", _job_record(spec))
    lines.clear()
    campaign.run(executor=_Holds(), log=lines.append)
    assert "  R2-s1: interrupted; goes on after its 1 finished stage" in lines
    assert not any("starts anew" in line for line in lines)


def test_status_says_when_a_stopped_run_is_not_the_job_its_command_asks_for(tmp_path):
    # campaign.json keeps a fingerprint of each run's job, so dem status can tell a stopped run that a
    # rerun of the folder's command resumes from one it starts anew (here: another --ranks).
    campaign = Campaign(tmp_path, (2.0,), (1,), TINY, profile=EngineProfile(binary=sys.executable), precision=4.0)
    (spec,) = campaign.specs()
    run_dir = pathlib.Path(spec["run_dir"])
    _recorded_probe(run_dir / "probe-01-015.000")
    campaign.run(executor=_Holds(), log=lambda line: None)  # writes campaign.json; the job fails unrun
    (tmp_path / "results" / "R2-s1.error.txt").unlink()
    write_json(run_dir / "job.json", _job_record(spec | {"profile": spec["profile"] | {"ranks": 2}}))
    (run,) = campaign_status(tmp_path)["runs"]
    assert run["state"] == "stopped" and run["finished_stages"] == 1 and run["same_job"] is False
    assert ("  R2-s1: stopped; a rerun of its command starts it anew: it ran with another job than the "
            "command's (its 1 finished stage would not be read back; the rerun's log names what differs)"
            ) in status_text(campaign_status(tmp_path)).splitlines()
    write_json(run_dir / "job.json", _job_record(spec | {"attempt": "1-2"}))  # the same job
    (run,) = campaign_status(tmp_path)["runs"]
    assert run["same_job"] is True
    assert "  R2-s1: stopped; a rerun of its command goes on after its 1 finished stage" in \
        status_text(campaign_status(tmp_path)).splitlines()


def test_status_says_what_a_rerun_of_a_stopped_plane_run_reads_back(tmp_path):
    folder = tmp_path / "plane"
    (folder / "results").mkdir(parents=True)
    (folder / "campaign.json").write_text(json.dumps({"kind": "plane", "thicknesses": [2.0], "seeds": [1, 2, 3]}))
    resumes = folder / "runs" / "R2-s1"
    _recorded_probe(resumes / "probe-01-015.000")
    _recorded_probe(resumes / "dwell-0.5" / "probe-01-019.000")
    (resumes / "prepare").mkdir()
    (resumes / "prepare" / "result.json").write_text('{"n_gra')  # killed while writing: not counted
    (resumes / "job.json").write_text("{}")
    os.utime(resumes / "job.json", (1.0e9, 1.0e9))  # written by an earlier runner, long ago
    old = folder / "runs" / "R2-s2"
    (old / "prepare").mkdir(parents=True)  # from before job.json: a rerun starts it again
    got = {r["key"]: r for r in campaign_status(folder)["runs"]}
    assert got["R2-s1"]["state"] == got["R2-s2"]["state"] == "stopped"
    assert got["R2-s1"]["finished_stages"] == 2 and "finished_stages" not in got["R2-s2"]
    assert "same_job" not in got["R2-s1"]  # a folder from before campaign.json kept the jobs: no claim
    earlier = folder / "runs" / "R4-s1"  # a run folder of an earlier command into the folder
    _recorded_probe(earlier / "probe-01-015.000")
    (earlier / "job.json").write_text("{}")
    lines = status_text(campaign_status(folder)).splitlines()
    assert "  R2-s1: stopped; a rerun of its command goes on after its 2 finished stages" in lines
    assert "  R2-s2: stopped" in lines and "  R2-s3: to run" in lines
    assert ("  R4-s1: stopped; not in the folder's last command: a rerun of the command that ran it goes on "
            "after its 1 finished stage") in lines
    # A runner at work runs what campaign.json asks for: the earlier command's run is still stopped.
    from granflow.dem.campaign import CampaignLock

    with CampaignLock(folder):
        got = {r["key"]: r["state"] for r in campaign_status(folder)["runs"]}
        # R2-s1's job.json predates the runner's lock: the runner has not reached it yet. R2-s2 has none
        # (a folder from before job.json): running, as such folders always counted.
        assert got == {"R2-s1": "waiting", "R2-s2": "running", "R2-s3": "to run", "R4-s1": "stopped"}
        (resumes / "job.json").write_text("{}")  # the runner reached it: its start rewrote job.json
        got = {r["key"]: r["state"] for r in campaign_status(folder)["runs"]}
    assert got == {"R2-s1": "running", "R2-s2": "running", "R2-s3": "to run", "R4-s1": "stopped"}


# --------------------------------------------------------------------------------------------------
# Real runs, interrupted as a kill leaves them.

def _outcomes(result):
    return [(p["theta"], p["stopped"], p["dwell"]) for p in result["probes"]]


def test_an_interrupted_converged_run_goes_on_from_its_last_finished_probe(tmp_path, engine_profile):
    profile = engine_profile
    campaign = Campaign(tmp_path, (2.0,), (1,), TINY, profile=profile, precision=4.0, protocol="converged",
                        longest_dwell=0.5)
    (first,) = campaign.run(workers=1)
    result_path = tmp_path / "results" / "R2-s1.json"
    whole = json.loads(result_path.read_text())
    assert whole["resumed_stages"] == 0 and len(whole["passes"]) == 2
    run_dir = tmp_path / "runs" / "R2-s1"
    # A kill during the second pass's last probe leaves no result file for the run and none for that
    # probe (result.json is written once its engine runs were read), only its half-written folder.
    last = run_dir / whole["probes"][-1]["run_dir"].split("R2-s1/", 1)[1]
    assert last.parent.name == "dwell-0.5"
    result_path.unlink()
    (last / "result.json").unlink()
    (last / "stale.txt").write_text("what the killed probe left")
    logs = sorted(p for p in run_dir.rglob("log.*") if not p.is_relative_to(last))
    stamps = [p.stat().st_mtime_ns for p in logs]
    assert len(logs) >= len(whole["probes"])  # prepare and every probe but the last (and their extensions)
    (again,) = Campaign(tmp_path, (2.0,), (1,), TINY, profile=profile, precision=4.0, protocol="converged",
                        longest_dwell=0.5).run(workers=1)
    resumed = json.loads(result_path.read_text())
    # The finished stages were read back, not rerun (their engine logs are untouched); the last probe ran
    # again from the same state, so the bisection took the same path to the same bracket.
    assert [p.stat().st_mtime_ns for p in logs] == stamps
    assert resumed["resumed_stages"] == len(whole["probes"])  # prepare + all probes but the last
    assert [p.get("reused", False) for p in resumed["probes"]] == [True] * (len(whole["probes"]) - 1) + [False]
    assert _outcomes(resumed) == _outcomes(whole)
    assert (resumed["bracket_low"], resumed["bracket_high"]) == (whole["bracket_low"], whole["bracket_high"])
    assert resumed["theta_by_dwell"] == whole["theta_by_dwell"] and again["theta_stop"] == first["theta_stop"]
    assert not (last / "stale.txt").exists()  # the cut-short probe ran in a cleared folder
    assert resumed["wall_time"] >= sum(p["wall_time"] for p in resumed["probes"])
    progress = (run_dir / "progress.log").read_text()
    assert "resuming the interrupted run" in progress and "read back from the interrupted run" in progress


@pytest.mark.liggghts
def test_a_run_of_another_job_in_the_folder_is_started_again(tmp_path):
    if shutil.which("liggghts") is None:
        pytest.skip("liggghts is not installed")
    spec = _spec(tmp_path, protocol="bisection", precision=8.0)
    first = run_job(spec)
    run_dir = tmp_path / "runs" / "R2-s1"
    stamp = (run_dir / "prepare" / "params.json").stat().st_mtime_ns
    assert first["resumed_stages"] == 0
    # Same job: everything is read back.
    assert run_job(spec)["resumed_stages"] == 1 + len(first["probes"])
    assert (run_dir / "prepare" / "params.json").stat().st_mtime_ns == stamp
    # Another job in the same folder (another low): emptied, every stage runs.
    other = run_job(spec | {"low": 14.0})
    assert other["resumed_stages"] == 0 and other["probes"][0]["theta"] == 14.0
    assert (run_dir / "prepare" / "params.json").stat().st_mtime_ns != stamp
    assert os.path.exists(run_dir / "job.json")


# --------------------------------------------------------------------------------------------------
# The whole chain without an engine: run_deck replaced by a stand-in that writes what the real one
# writes (deck, files, end state) and a layer that stops below 21 deg and flows above.

class _FakeEngine(StandInEngine):
    def outputs(self, profile, run_dir, files):
        params = json.loads((run_dir / "params.json").read_text())
        for name in ("flowing.restart", "end.restart"):
            (run_dir / name).write_bytes(b"state")
        n = TINY.steps(TINY.check_interval)
        if params["stage"] == "descent":  # the angle falls by rate * check_interval a check
            th = [TINY.flow_angle - params["rate"] * TINY.check_interval * (i + 1) for i in range(200)]
            thermo = [{"kpg": [1e-9 if t < 21.0 else 0.5], "th": [t], "Step": [i * n, (i + 1) * n]}
                      for i, t in enumerate(th)]
        else:
            kpg = 1e-9 if params.get("theta", 30.0) < 21.0 else 0.5
            thermo = [{"kpg": [kpg], "Step": [i * n, (i + 1) * n]} for i in range(TINY.calm_checks)]
        return thermo


@pytest.fixture
def fake_engine(monkeypatch):
    from granflow.dem.plane import PreparePlane

    engine = _FakeEngine()
    monkeypatch.setattr("granflow.dem.templates.run_deck", engine)

    def prepared(self, setup, run_dir, run, **context):
        return {"restart": str((run_dir / "flowing.restart").resolve()), "wall_time": run.wall_time, "n_grains": 100,
                "n_base": 20, "measured_thickness": 2.0, "thickness_std": 0.4, "base": setup.base,
                "base_fraction": 0.5, "ke_end_of_flow": 0.5, "flowing_at_flow_angle": True, "simulated_time": 0.18,
                "engine_version": run.version}

    monkeypatch.setattr(PreparePlane, "read_results", prepared)
    return engine


def _converged(run_dir, resume):
    from granflow.dem.plane import converged_stop_angle

    return converged_stop_angle(TINY, run_dir, low=15.0, precision=2.0, longest_dwell=0.5, resume=resume)


def test_a_resumed_chain_reads_back_up_to_the_first_unfinished_probe_and_runs_all_after_it(tmp_path, fake_engine):
    whole = _converged(tmp_path, resume=False)
    probes = [pathlib.Path(p["run_dir"]) for p in whole["probes"]]
    assert len(probes) >= 5 and len(fake_engine.runs) == 1 + len(probes)
    assert 19.0 <= whole["bracket_low"] < 21.0 <= whole["bracket_high"] <= 23.0
    # Killed during probe 3: it has no result. Probe 3 and every later one run anew, although the
    # later ones' records (from the first run) would match: they started from states of that run.
    (probes[2] / "result.json").unlink()
    fake_engine.runs.clear()
    resumed = _converged(tmp_path, resume=True)
    assert fake_engine.runs == probes[2:]
    assert [p["reused"] for p in resumed["probes"]] == [True, True] + [False] * (len(probes) - 2)
    assert [(p["theta"], p["stopped"]) for p in resumed["probes"]] == [(p["theta"], p["stopped"]) for p in whole["probes"]]
    assert resumed["resumed_stages"] == 3 and resumed["wall_time"] >= 3.0  # prepare, probes 1-2 at 1 s each
    assert (resumed["bracket_low"], resumed["bracket_high"]) == (whole["bracket_low"], whole["bracket_high"])
    # Nothing unfinished: the whole chain is read back, nothing runs.
    fake_engine.runs.clear()
    again = _converged(tmp_path, resume=True)
    assert fake_engine.runs == [] and again["resumed_stages"] == 1 + len(probes)
    # The prepare is redone (its flowing state is gone): so is every probe.
    (tmp_path / "prepare" / "flowing.restart").unlink()
    fake_engine.runs.clear()
    _converged(tmp_path, resume=True)
    assert fake_engine.runs == [tmp_path / "prepare", *probes]


def test_a_run_stopped_right_after_a_redone_stage_reads_back_no_later_stage_of_the_run_before(tmp_path, fake_engine,
                                                                                             monkeypatch):
    # Probe 3 is redone (its record gone) and the run is stopped right after it, before probe 4's turn.
    # Probes 4 on, of the run before, started from probe 3's old end state: the next rerun must not read
    # them back, though their records (same angle, same state path) would match. Likewise after a
    # redone prepare, for every probe.
    from granflow.dem import plane

    whole = _converged(tmp_path, resume=False)
    probes = [pathlib.Path(p["run_dir"]) for p in whole["probes"]]
    real = plane.probe

    def stop_after(n):
        calls = []

        def probe(*args, **kwargs):
            if len(calls) == n:
                raise KeyboardInterrupt
            calls.append(1)
            return real(*args, **kwargs)
        return probe

    (probes[2] / "result.json").unlink()
    monkeypatch.setattr(plane, "probe", stop_after(1))  # probe 3 runs, probe 4 is where it stops
    with pytest.raises(KeyboardInterrupt):
        _converged(tmp_path, resume=True)
    assert (probes[2] / "result.json").is_file()
    assert not any((p / "result.json").exists() for p in probes[3:])
    monkeypatch.setattr(plane, "probe", real)
    fake_engine.runs.clear()
    resumed = _converged(tmp_path, resume=True)
    assert fake_engine.runs == probes[3:] and resumed["resumed_stages"] == 4  # prepare, probes 1-3
    # The prepare is redone and the run stopped before its first probe: no probe reads back after.
    (tmp_path / "prepare" / "flowing.restart").unlink()
    monkeypatch.setattr(plane, "probe", stop_after(0))
    with pytest.raises(KeyboardInterrupt):
        _converged(tmp_path, resume=True)
    assert (tmp_path / "prepare" / "result.json").is_file()
    assert not any((p / "result.json").exists() for p in probes)
    monkeypatch.setattr(plane, "probe", real)
    fake_engine.runs.clear()
    _converged(tmp_path, resume=True)
    assert fake_engine.runs == probes


def test_a_resumed_descent_reads_back_its_prepare_and_runs_the_descent_in_a_cleared_folder(tmp_path, fake_engine):
    from granflow.dem.plane import descend_at_rate

    descend_at_rate(TINY, tmp_path, rate=10.0)
    (tmp_path / "descent" / "stale.txt").write_text("from the interrupted run")
    fake_engine.runs.clear()
    result = descend_at_rate(TINY, tmp_path, rate=10.0, resume=True)
    assert fake_engine.runs == [tmp_path / "descent"] and not (tmp_path / "descent" / "stale.txt").exists()
    assert result["resumed_stages"] == 1 and 20.5 < result["theta_stop"] < 21.0


def test_status_of_a_run_that_failed_while_the_runner_works_on_others_is_failed(tmp_path):
    # A runner holds the folder; R2-s2's last attempt failed (its error written after its last logged
    # line): failed, and what a rerun keeps, not "running". Once a rerun logs again, it is running.
    import os
    import time

    from granflow.dem.campaign import CampaignLock

    folder = tmp_path / "plane"
    (folder / "results").mkdir(parents=True)
    (folder / "campaign.json").write_text(json.dumps({"kind": "plane", "thicknesses": [2.0], "seeds": [1, 2]}))
    run_dir = folder / "runs" / "R2-s2"
    _recorded_probe(run_dir / "probe-01-015.000")
    (run_dir / "job.json").write_text("{}")
    (run_dir / "progress.log").write_text("probe 15.000 deg (dwell 0.5 s): stopped\n")
    error = folder / "results" / "R2-s2.error.txt"
    error.write_text("engine error: ERROR on proc 0: Cannot open restart file\n")
    past = time.time() - 60.0
    os.utime(run_dir / "progress.log", (past, past))
    with CampaignLock(folder):
        got = {r["key"]: r for r in campaign_status(folder)["runs"]}
        assert got["R2-s2"]["state"] == "failed" and got["R2-s2"]["finished_stages"] == 1
        assert "  R2-s2: failed; a rerun of its command goes on after its 1 finished stage" in \
            status_text(campaign_status(folder)).splitlines()
        (run_dir / "job.json").write_text("{}")  # the rerun's start rewrites its job.json, then logs its first line
        with open(run_dir / "progress.log", "a") as fh:
            fh.write("resuming the interrupted run: its finished stages are read back\n")
        os.utime(error, (past - 60.0, past - 60.0))
        assert {r["key"]: r for r in campaign_status(folder)["runs"]}["R2-s2"]["state"] == "running"
    error.unlink()
    assert {r["key"]: r for r in campaign_status(folder)["runs"]}["R2-s2"]["state"] == "stopped"


class _InTurn:
    """An executor whose jobs run in this process when the runner asks for their result, one after the
    other, so that a test sees what the folder holds between two finished runs."""

    def __init__(self, before_each):
        self.before_each = before_each

    def submit(self, fn, spec):
        executor = self

        class Later:
            def done(self):
                return True

            def result(self):
                executor.before_each(spec)
                return fn(spec)

        return Later()


def test_the_table_follows_each_finished_run_so_it_can_be_plotted_while_the_rest_run(tmp_path, fake_engine):
    from granflow.dem.campaign import CSV_NAME, read_table

    seen = {}

    def before_each(spec):  # the table as the runner leaves it when this run starts
        table = tmp_path / CSV_NAME
        seen[spec["key"]] = [row["R_nominal"] for row in read_table(table)] if table.exists() else None

    campaign = Campaign(tmp_path, (2.0, 4.0), (1,), TINY, profile=EngineProfile(binary=sys.executable),
                        precision=4.0)
    rows = campaign.run(executor=_InTurn(before_each), log=lambda line: None)
    assert not campaign.failed
    assert seen == {"R2-s1": None, "R4-s1": [2.0]}  # the first result is in the table before the second ends
    assert [row["R_nominal"] for row in rows] == [2.0, 4.0]


def test_a_table_that_cannot_be_rewritten_mid_campaign_stops_no_run(tmp_path, fake_engine, monkeypatch):
    import granflow.dem.campaign as campaign_module

    real, calls = campaign_module.gather, []

    def gather(*args, **kwargs):  # the first rewrite fails, as on a full disk; the end's succeeds
        calls.append(args)
        if len(calls) == 1:
            raise OSError("No space left on device")
        return real(*args, **kwargs)

    monkeypatch.setattr(campaign_module, "gather", gather)
    lines = []
    campaign = Campaign(tmp_path, (2.0, 4.0), (1,), TINY, profile=EngineProfile(binary=sys.executable),
                        precision=4.0)
    rows = campaign.run(executor=_InTurn(lambda spec: None), log=lines.append)
    assert "warning: the table was not rewritten after R2-s1: OSError: No space left on device" in lines
    assert not campaign.failed and [row["R_nominal"] for row in rows] == [2.0, 4.0] and len(calls) == 2


def test_the_runner_counts_one_run_as_one_run(tmp_path, fake_engine):
    lines = []
    campaign = Campaign(tmp_path, (2.0,), (1,), TINY, profile=EngineProfile(binary=sys.executable), precision=4.0)
    campaign.run(executor=_InTurn(lambda spec: None), log=lines.append)
    assert not campaign.failed
    assert f"campaign {tmp_path}: 1 run, 0 already done, 1 to run" in lines
