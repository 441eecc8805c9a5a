"""A checkpointed reduced heap (`HeapSetup(checkpoint_interval=...)`): its flow as engine runs that each
start from the restart the one before wrote, so that a run stopped mid-flow goes on from its last
finished segment.

The engine-free tests check the segments, the flow commands of each (together, the one run's), the
set-up's refusals and the campaign's gate. The real tiny runs, on each engine, check that the segments
make one continuous flow (frames every dump interval across the seams, the refill at its rate, the
frozen set renewed where the one run renews it), and that a run stopped in its second segment reads its
first back and reruns the second to the same frames.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import re

import numpy as np
import pytest

from granflow.dem import bed
from granflow.dem.campaign import absent_setup_value, resumable_job, resumes
from granflow.dem.errors import ConfigError, OutputError
from granflow.dem.files import write_json
from granflow.dem.heap import WEDGE_HEAP, WEDGE_HEAP_CONTINUE, HeapSetup, run_heap, segment_folder
from stand_in_engine import StandInEngine

TINY = HeapSetup(length=24.0, width=4.0, geometry="wedge", bed_depth=8.0, exit_height=3.0, feed_length=6.0,
                 rate=1000.0, settle_time=0.15, relax_time=0.02, flow_time=0.2, dump_interval=0.05)


def _runs(text):
    return [int(n) for n in re.findall(r"^run (\d+)$", text, re.M)]


def test_segments_cover_the_flow_and_the_last_takes_what_is_left():
    assert TINY.segments == [(0, 20000)]
    assert dataclasses.replace(TINY, checkpoint_interval=0.1).segments == [(0, 10000), (10000, 10000)]
    three = dataclasses.replace(TINY, flow_time=0.25, checkpoint_interval=0.1)
    assert three.segments == [(0, 10000), (10000, 10000), (20000, 5000)]
    assert sum(n for _, n in three.segments) == three.steps(three.flow_time)


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
@pytest.mark.parametrize("freeze", [0.0, 8.0])
def test_the_segments_flow_commands_are_the_one_runs_cut_at_its_renewals(engine, freeze):
    one = dataclasses.replace(TINY, flow_time=0.25, **({"freeze_depth": freeze, "freeze_interval": 0.05} if freeze else {}))
    cut = dataclasses.replace(one, checkpoint_interval=0.1)
    g = bed.geometry_of(one)
    whole = bed.flow_commands(one, g, engine=engine)
    parts = [bed.flow_commands(cut, g, engine=engine, segment=s) for s in cut.segments]
    cut_runs = [n for p in parts for n in _runs(p)]
    if freeze:  # cut where the one run renews the frozen set: the same runs
        assert cut_runs == _runs(whole) and cut.flow_runs == one.flow_runs
    else:  # one run, cut in three
        assert cut_runs == [10000, 10000, 5000] and _runs(whole) == [25000] and cut.flow_runs == 3
    assert [bed.segment_runs(cut, s) for s in cut.segments] == [len(_runs(p)) for p in parts]
    assert cut.flow_runs == len(cut_runs)
    for k, text in enumerate(parts):
        # the last one too: a longer flow_time goes on from it
        assert text.rstrip().endswith(f"unfix feeder\nwrite_restart {bed.CHECKPOINT_NAME}")
        assert text.count("unfix feeder") == 1  # the restart carries no insertion state
        assert ("thermo_style" in text) == (engine == "lammps")  # LAMMPS: a thermo without f_feeder first
        # ... which resets thermo_modify: lost grains ignored again, or write_restart refuses one dropped
        # past the exit (seen on LAMMPS, 2026-12-22: "Atom count is inconsistent: 994 vs 996")
        assert ("thermo_modify lost ignore" in text) == (engine == "lammps")
        if freeze:
            # renewed at each segment's start, as the one run renews it there; after the first, from the
            # group the restart kept
            assert text.count("group frozen variable fz") == len(_runs(text))
            assert ("group frozen delete" in text.split("group frozen variable fz")[0]) == (k > 0)
            assert text.count("GRANFLOW_FROZEN") == len(_runs(text))
    assert "write_restart" not in whole and "unfix feeder" not in whole  # the one run's text is as before


def test_continued_segments_get_their_start_their_seed_and_no_pour(tmp_path):
    cut = dataclasses.replace(TINY, checkpoint_interval=0.1)
    first = WEDGE_HEAP.variables(cut, segment=cut.segments[0])
    later = WEDGE_HEAP_CONTINUE.variables(cut, segment=cut.segments[1], restart_in="/runs/s/checkpoint.restart", index=2)
    third = WEDGE_HEAP_CONTINUE.variables(cut, segment=cut.segments[1], restart_in="x", index=3)
    assert later["restart_in"] == "/runs/s/checkpoint.restart" and later["flow_steps"] == 10000
    assert len({first["seed_feed"], later["seed_feed"], third["seed_feed"]}) == 3
    for engine in ("liggghts", "lammps"):
        files = WEDGE_HEAP_CONTINUE.files(cut, engine=engine, segment=cut.segments[1])
        assert "base.in" not in files and "fill.in" not in files and "flow.in" in files
        assert ("wedge.stl" in files) == (engine == "liggghts")
        from granflow.dem.engine import EngineProfile

        WEDGE_HEAP_CONTINUE.check(cut, EngineProfile(engine=engine), segment=cut.segments[1], restart_in="x", index=2)
    params = WEDGE_HEAP_CONTINUE.planned_params(cut, segment=cut.segments[1], restart_in="x", index=2)
    assert params["segment"] == [10000, 10000] and params["index"] == 2 and params["deck"]["restart_in"] == "x"
    with pytest.raises(ConfigError, match="run_segments"):
        run_heap(cut, tmp_path)


@pytest.mark.parametrize("change, message", [
    ({"checkpoint_interval": -1.0}, "must be 0"),
    ({"checkpoint_interval": float("nan")}, "must be 0"),
    ({"checkpoint_interval": 0.5}, "longer than flow_time"),
    ({"checkpoint_interval": 0.07}, "multiple of dump_interval"),
    ({"checkpoint_interval": 0.1, "freeze_depth": 8.0, "freeze_interval": 0.04}, "multiple of freeze_interval"),
    ({"checkpoint_interval": 0.1, "geometry": "box"}, "reduced heap only"),
])
def test_a_checkpoint_interval_that_cannot_cut_the_flow_is_refused(change, message):
    fields = TINY.to_dict() | change
    with pytest.raises(ConfigError, match=message):
        HeapSetup(**fields)


def test_a_segment_off_the_lammps_refill_cadence_is_refused_for_lammps_only(tmp_path):
    # LAMMPS deposits one grain every round(1 / (rate dt)) steps, 33 at 3000 grains/s and dt = 1e-5 s, a
    # fix each segment starts anew: 0.1 s (10000 steps) is not a multiple, so each segment would deposit
    # 304 grains where the one run deposits 303.03 per 0.1 s (found by a reviewing helper).
    from granflow.dem.campaign import DECK_CHECKS
    from granflow.dem.engine import EngineProfile
    from granflow.dem.heap import check_segment_refill, run_segments

    off = dataclasses.replace(TINY, rate=3000.0, checkpoint_interval=0.1)
    with pytest.raises(ConfigError, match=r"multiple of the LAMMPS refill's period, one grain every 33 steps"):
        DECK_CHECKS["heap"](off, EngineProfile(engine="lammps"))
    with pytest.raises(ConfigError, match="LAMMPS refill's period"):
        run_segments(off, tmp_path, EngineProfile(engine="lammps"))
    assert not any(tmp_path.iterdir())  # refused before anything is written
    check_segment_refill(off, "liggghts")  # LIGGGHTS refills every feed_every, which HeapSetup checks
    check_segment_refill(dataclasses.replace(TINY, rate=1000.0, checkpoint_interval=0.1), "lammps")  # 100 steps


def test_only_a_checkpointed_heap_resumes_and_older_folders_read_as_one_engine_run(tmp_path):
    run_dir = tmp_path / "runs" / "L24-Q1000-s1"
    run_dir.mkdir(parents=True)
    spec = {"kind": "heap", "key": "L24-Q1000-s1", "run_dir": str(run_dir), "result_path": str(tmp_path / "r.json"),
            "setup": dataclasses.replace(TINY, checkpoint_interval=0.1).to_dict(),
            "profile": {"engine": "liggghts", "ranks": 1}}
    write_json(run_dir / "job.json", spec)
    assert resumes(spec) and resumable_job(spec | {"attempt": "1-2"})
    assert not resumable_job(spec | {"setup": spec["setup"] | {"checkpoint_interval": 0.05}})
    one_run = spec | {"setup": TINY.to_dict()}
    write_json(run_dir / "job.json", one_run)
    assert not resumes(one_run) and not resumable_job(one_run)
    assert absent_setup_value("checkpoint_interval", {}) == 0.0


def _frames_steps(frames):
    return [f["step"] for f in frames]


@pytest.mark.parametrize("freeze", [0.0, 8.0])
def test_a_tiny_checkpointed_heap_is_one_flow_and_resumes_after_its_finished_segment(engine_profile, freeze, tmp_path):
    """Two segments of 0.1 s. One flow: frames every 0.05 s from the flow's start to its end, none twice;
    the refill at its rate in each segment (LIGGGHTS: 5 grains every 0.005 s; LAMMPS: one every 100
    steps, 100 a segment); with freezing, the renewals at 0, 0.05, 0.1 and 0.15 s as the one run's. Then
    the second segment is made to look killed (no result.json) and a resumed run reads the first back,
    leaves its files alone and reruns the second to the same frames (one rank: the same numbers)."""
    from granflow.dem.heap import heap_experiment, heap_outputs

    setup = dataclasses.replace(TINY, checkpoint_interval=0.1,
                                **({"freeze_depth": freeze, "freeze_interval": 0.05} if freeze else {}))
    profile = dataclasses.replace(engine_profile, timeout=300)
    lines = []
    result = heap_experiment(setup, tmp_path, profile, log=lines.append)
    assert result["segments"] == 2 and result["resumed_segments"] == 0
    assert [line.split(":")[0] for line in lines] == ["segment 1/2 (flow 0-0.1 s)", "segment 2/2 (flow 0.1-0.2 s)"]
    first, second = segment_folder(tmp_path, 1), segment_folder(tmp_path, 2)
    assert (first / bed.CHECKPOINT_NAME).is_file() and (second / bed.CHECKPOINT_NAME).is_file()
    log_text, frames = heap_outputs(setup, tmp_path, profile.log_name)
    from granflow.dem.parsers import parse_thermo

    flow_start = int(parse_thermo(log_text)[-setup.flow_runs]["Step"][0])
    flow_end = flow_start + setup.steps(setup.flow_time)
    # every multiple of the 5000-step dump interval in the flow, as the one run dumps them, across the seam
    expected_steps = list(range(-(-flow_start // 5000) * 5000, flow_end + 1, 5000))
    assert len(expected_steps) >= 4 and _frames_steps(frames) == expected_steps
    assert result["times"] == pytest.approx([(s - flow_start) * setup.dt for s in expected_steps])
    # the refill: LIGGGHTS inserts 5 grains every 0.005 s from each segment's first step (one insertion
    # more at the seam at most), LAMMPS one grain every 100 steps
    expected = round(setup.rate * setup.flow_time)
    assert expected <= result["inserted"] <= expected + 10
    if engine_profile.engine == "lammps":
        assert result["inserted"] == expected
    if freeze:
        assert result["frozen_times"] == pytest.approx([0.0, 0.05, 0.1, 0.15])
        assert result["frozen_grains"][0] > 0 and result["frozen_grains"][2] > 0  # renewed from the restart
    # stopped in the second segment: its result.json was never written
    (second / "result.json").unlink()
    kept = {p.name: p.stat().st_mtime_ns for p in first.iterdir()}
    lines.clear()
    again = heap_experiment(setup, tmp_path, profile, resume=True, log=lines.append)
    assert again["resumed_segments"] == 1 and lines[0].endswith("read back from the interrupted run")
    assert {p.name: p.stat().st_mtime_ns for p in first.iterdir()} == kept
    assert again["wall_time"] == pytest.approx(result["wall_time"], rel=0.5)
    _, frames_again = heap_outputs(setup, tmp_path, profile.log_name)
    for a, b in zip(frames, frames_again):
        assert a["step"] == b["step"]
        np.testing.assert_array_equal(a["columns"]["x"], b["columns"]["x"])
    assert again["inserted"] == result["inserted"]
    # a longer flow_time lengthens the run: both segments read back, their files untouched, a third runs
    # from the second's restart, and the flow goes on to 0.3 s without a gap or a repeated frame
    longer = dataclasses.replace(setup, flow_time=0.3)
    lines.clear()
    lengthened = heap_experiment(longer, tmp_path, profile, resume=True, log=lines.append)
    assert lengthened["segments"] == 3 and lengthened["resumed_segments"] == 2
    assert [line.split(": ")[1] for line in lines[:2]] == ["read back from the interrupted run"] * 2
    assert {p.name: p.stat().st_mtime_ns for p in first.iterdir()} == kept
    _, frames_longer = heap_outputs(longer, tmp_path, profile.log_name)
    assert _frames_steps(frames_longer) == list(range(expected_steps[0], flow_start + longer.steps(0.3) + 1, 5000))
    for a, b in zip(frames, frames_longer):
        np.testing.assert_array_equal(a["columns"]["x"], b["columns"]["x"])
    assert round(longer.rate * 0.3) <= lengthened["inserted"] <= round(longer.rate * 0.3) + 15
    if freeze:
        assert lengthened["frozen_times"] == pytest.approx([0.0, 0.05, 0.1, 0.15, 0.2, 0.25])
    # a changed set-up starts again: the first segment's params no longer match (a rate whose LAMMPS
    # deposit period, 50 steps, divides the segment: check_segment_refill)
    moved = dataclasses.replace(setup, rate=2000.0)
    lines.clear()
    heap_experiment(moved, tmp_path, profile, resume=True, log=lines.append)
    assert not any("read back" in line for line in lines)
    assert json.loads((first / "params.json").read_text())["setup"]["rate"] == 2000.0


# --------------------------------------------------------------------------------------------------
# The chain without an engine: run_deck replaced by a stand-in that writes what the real one writes
# (the deck, its files, the restart a segment's flow.in asks for) and one thermo block per flow run.

class _FakeEngine(StandInEngine):
    wall_time = 2.0

    def outputs(self, profile, run_dir, files):
        if f"write_restart {bed.CHECKPOINT_NAME}" in files["flow.in"]:
            (run_dir / bed.CHECKPOINT_NAME).write_bytes(b"state")
        for name in (profile.log_name, "frames.dump"):
            (run_dir / name).write_text("")
        blocks = len(_runs(files["flow.in"])) + (3 if "fill.in" in files else 0)
        return [{"Step": [0, 1]}] * blocks


@pytest.fixture
def fake_engine(monkeypatch):
    engine = _FakeEngine()
    monkeypatch.setattr("granflow.dem.templates.run_deck", engine)
    return engine


def test_a_resumed_chain_reads_back_up_to_the_first_unfinished_segment_and_runs_all_after_it(tmp_path, fake_engine):
    from granflow.dem.heap import run_segments

    setup = dataclasses.replace(TINY, flow_time=0.3, checkpoint_interval=0.1)
    names = [segment_folder(tmp_path, k) for k in (1, 2, 3)]
    whole = run_segments(setup, tmp_path)
    assert fake_engine.runs == names and (whole.segments, whole.resumed_segments, whole.wall_time) == (3, 0, 6.0)
    assert (segment_folder(tmp_path, 3) / bed.CHECKPOINT_NAME).exists()  # the last too: a longer flow goes on

    def rerun():
        fake_engine.runs.clear()
        return run_segments(setup, tmp_path, resume=True)

    assert rerun().resumed_segments == 3 and fake_engine.runs == []
    (segment_folder(tmp_path, 2) / "result.json").unlink()  # stopped in its second segment
    again = rerun()
    assert fake_engine.runs == names[1:] and again.resumed_segments == 1 and again.wall_time == 6.0
    # A redone first segment redoes every later one, though their records would match.
    (segment_folder(tmp_path, 1) / "result.json").unlink()
    assert rerun().resumed_segments == 0 and fake_engine.runs == names
    # The restart the next one starts from is gone: that segment runs again, and all after it.
    (segment_folder(tmp_path, 2) / bed.CHECKPOINT_NAME).unlink()
    assert rerun().resumed_segments == 1 and fake_engine.runs == names[1:]
    # A deck include that reads otherwise than it would now: that segment and all after it.
    with open(segment_folder(tmp_path, 3) / "flow.in", "a") as fh:
        fh.write("# edited\n")
    assert rerun().resumed_segments == 2 and fake_engine.runs == names[2:]
    # A segment's folder is cleared before it runs: nothing of the run before is left in it.
    (segment_folder(tmp_path, 3) / "stale.txt").write_text("x")
    (segment_folder(tmp_path, 3) / "result.json").unlink()
    rerun()
    assert not (segment_folder(tmp_path, 3) / "stale.txt").exists()
    # The analysis reads each segment's log and dump: a segment without its dump runs again.
    (segment_folder(tmp_path, 2) / "frames.dump").unlink()
    assert rerun().resumed_segments == 1 and fake_engine.runs == names[1:]
    # Each later segment starts from the restart of the one before, by its absolute path.
    params = json.loads((segment_folder(tmp_path, 3) / "params.json").read_text())
    assert params["deck"]["restart_in"] == str((segment_folder(tmp_path, 2) / bed.CHECKPOINT_NAME).resolve())
    with pytest.raises(ConfigError, match="needs a checkpointed heap"):
        run_segments(TINY, tmp_path)


def test_a_longer_flow_reads_the_finished_chain_back_and_runs_only_the_segments_after_it(tmp_path, fake_engine):
    # A segment of a shorter flow is the same engine run as the longer flow's segment of the same steps:
    # read back under the flow_time its params record, so 0.2 s lengthened to 0.3 s runs the third only,
    # from the second's restart (every segment, the last too, writes one).
    from granflow.dem.heap import heap_outputs, run_segments

    short = dataclasses.replace(TINY, flow_time=0.2, checkpoint_interval=0.1)
    run_segments(short, tmp_path)
    longer = dataclasses.replace(short, flow_time=0.3)
    fake_engine.runs.clear()
    summary = run_segments(longer, tmp_path, resume=True)
    assert fake_engine.runs == [segment_folder(tmp_path, 3)] and summary.resumed_segments == 2
    params = json.loads((segment_folder(tmp_path, 3) / "params.json").read_text())
    assert params["deck"]["restart_in"] == str((segment_folder(tmp_path, 2) / bed.CHECKPOINT_NAME).resolve())
    assert params["setup"]["flow_time"] == 0.3
    first = json.loads((segment_folder(tmp_path, 1) / "params.json").read_text())
    assert first["setup"]["flow_time"] == 0.2 and first["deck"]["flow_steps"] == 20000  # as it ran
    fake_engine.runs.clear()
    assert run_segments(longer, tmp_path, resume=True).resumed_segments == 3 and fake_engine.runs == []
    # The first two are still the 0.2 s flow's own segments.
    fake_engine.runs.clear()
    assert run_segments(short, tmp_path, resume=True).resumed_segments == 2 and fake_engine.runs == []
    # A last segment shorter than the interval is not the longer flow's: it runs again, from the one
    # before; the shorter flow's result can no longer be read from the folder, and says so.
    odd = dataclasses.replace(short, flow_time=0.25)
    run_segments(odd, tmp_path / "odd")
    fake_engine.runs.clear()
    assert run_segments(longer, tmp_path / "odd", resume=True).resumed_segments == 2
    assert fake_engine.runs == [segment_folder(tmp_path / "odd", 3)]
    with pytest.raises(OutputError, match=r"segment 3 of 3 is not this flow's \(steps \[20000, 5000\]\)"):
        heap_outputs(odd, tmp_path / "odd")
    # A chain from before every segment wrote its restart: its last has none and runs again.
    old = tmp_path / "old"
    run_segments(short, old)
    flow_in = segment_folder(old, 2) / "flow.in"
    flow_in.write_text(flow_in.read_text().replace(f"write_restart {bed.CHECKPOINT_NAME}\n", ""))
    (segment_folder(old, 2) / bed.CHECKPOINT_NAME).unlink()
    fake_engine.runs.clear()
    assert run_segments(longer, old, resume=True).resumed_segments == 1
    assert fake_engine.runs == [segment_folder(old, 2), segment_folder(old, 3)]
    # Nothing else of the set-up may change: another rate reads nothing back.
    fake_engine.runs.clear()
    assert run_segments(dataclasses.replace(longer, rate=2000.0), tmp_path, resume=True).resumed_segments == 0


def _heap_folder(tmp_path, flow_time, checkpoint_interval=0.1, chain=False):
    """A heap campaign folder as a finished run of TINY with `flow_time` leaves it (its command's
    campaign.json, the run's job.json and result; with `chain`, its segments, run by the fake engine),
    without an engine."""
    import sys

    from granflow.dem.campaign import HeapCampaign, _job_record, job_digest
    from granflow.dem.engine import EngineProfile

    setup = dataclasses.replace(TINY, flow_time=flow_time, checkpoint_interval=checkpoint_interval)
    # an engine line that exists (a campaign's check before a run finds it); nothing runs it here
    campaign = HeapCampaign(tmp_path / "heap", lengths=(24.0,), rates=(1000.0,), setup=setup,
                            profile=EngineProfile(binary=sys.executable))
    (spec,) = campaign.specs()
    write_json(pathlib.Path(spec["run_dir"]) / "job.json", _job_record(spec))
    if chain:
        from granflow.dem.heap import run_segments

        run_segments(campaign.setups[spec["key"]], spec["run_dir"], campaign.profile)
    result = {"setup": spec["setup"], "length": 24.0, "width": 4.0, "rate": 1000.0, "seed": 1, "steady": True,
              "wall_time": 10.0, "engine_version": "x", "theta_heap": 22.0, "R": 3.0, "intermittent": False}
    write_json(pathlib.Path(spec["result_path"]), result)
    write_json(campaign.out_dir / "campaign.json", campaign.describe() | {
        "kind": "heap", "profile": {"engine": "liggghts"}, "jobs": {spec["key"]: job_digest(spec)}})
    return campaign, spec


def _with_flow(campaign, flow_time, **change):
    from granflow.dem.campaign import HeapCampaign

    return HeapCampaign(campaign.out_dir, lengths=(24.0,), rates=(1000.0,), profile=campaign.profile,
                        setup=dataclasses.replace(campaign.setup, flow_time=flow_time, **change))


def test_a_longer_flow_time_lengthens_a_folder_of_checkpointed_heaps_and_is_never_shortened(tmp_path, fake_engine):
    from granflow.dem.campaign import campaign_status, other_flow, shorter_flow, status_text
    from test_dem_resume import _Holds

    campaign, spec = _heap_folder(tmp_path, 0.2, chain=True)
    longer = _with_flow(campaign, 0.3)
    (long_spec,) = longer.specs()
    longer._check_same_setup()  # accepted: its runs are lengthened
    assert campaign.pending() == [] and [s["key"] for s in longer.pending()] == [spec["key"]]
    job = json.loads((pathlib.Path(spec["run_dir"]) / "job.json").read_text())
    assert other_flow(job, long_spec) == 0.2 and resumable_job(long_spec)
    assert shorter_flow(json.loads(pathlib.Path(spec["result_path"]).read_text()), long_spec) == 0.2
    assert other_flow(job, spec) is None and resumable_job(spec)  # the same job: resumed or done
    assert shorter_flow(json.loads(pathlib.Path(spec["result_path"]).read_text()), spec) is None
    moved = long_spec | {"setup": long_spec["setup"] | {"rate": 2000.0}}
    assert other_flow(job, moved) is None and not resumable_job(moved)
    # The rerun says so before it runs; a lengthening that fails leaves the result as it was.
    lines = []
    longer.run(executor=_Holds(), log=lines.append)
    assert f"  {spec['key']}: its flow is lengthened from 0.2 s to 0.3 s; goes on after its 2 finished stages" in lines
    assert json.loads(pathlib.Path(spec["result_path"]).read_text())["setup"]["flow_time"] == 0.2
    assert campaign_status(campaign.out_dir)["runs"][0]["state"] == "failed"
    # dem status: the folder's command asks the longer flow, the result stands, the run is to lengthen
    (campaign.out_dir / "results" / f"{spec['key']}.error.txt").unlink()
    (run,) = campaign_status(campaign.out_dir)["runs"]
    assert run["state"] == "to lengthen" and run["lengthens_from"] == 0.2
    assert run["finished_stages"] == 2 and run["same_job"] is True
    assert ("to lengthen (its result, which stands till then, has 0.2 s of flow; the command asks a longer one)"
            "; a rerun of its command goes on after its 2 finished stages") in status_text(campaign_status(campaign.out_dir))
    # A chain from before every segment wrote its restart: its restart-less last segment runs again, and
    # the status counts what the rerun really reads back, as the runner's line does.
    (segment_folder(spec["run_dir"], 2) / bed.CHECKPOINT_NAME).unlink()
    (run,) = campaign_status(campaign.out_dir)["runs"]
    assert run["state"] == "to lengthen" and run["finished_stages"] == 1
    lines = []
    longer.run(executor=_Holds(), log=lines.append)
    assert f"  {spec['key']}: its flow is lengthened from 0.2 s to 0.3 s; goes on after its 1 finished stage" in lines
    (campaign.out_dir / "results" / f"{spec['key']}.error.txt").unlink()
    (segment_folder(spec["run_dir"], 2) / bed.CHECKPOINT_NAME).write_bytes(b"state")
    # The lengthening that did not land may be taken back: the folder's results are all 0.2 s.
    _with_flow(campaign, 0.2)._check_same_setup()
    # A flow shorter than the results' is refused, naming what the folder takes.
    with pytest.raises(ConfigError, match=r"flow_time = 0.3, not 0.1: give the same value to resume it or a longer "
                                          r"one than its results' to lengthen its runs \(its results have 0.2 s of "
                                          r"flow\): a flow is never shortened"):
        _with_flow(campaign, 0.1)._check_same_setup()


def test_a_one_run_heap_is_lengthened_from_the_start_and_only_by_a_checkpointed_command(tmp_path):
    from test_dem_resume import _Holds

    campaign, spec = _heap_folder(tmp_path, 0.2, checkpoint_interval=0.0)
    with pytest.raises(ConfigError, match="with --checkpoint-interval, a longer one than its results' to lengthen"):
        _with_flow(campaign, 0.3)._check_same_setup()
    checkpointed = _with_flow(campaign, 0.3, checkpoint_interval=0.1)
    checkpointed._check_same_setup()
    assert [s["key"] for s in checkpointed.pending()] == [spec["key"]]  # its result has the shorter flow
    assert not resumable_job(checkpointed.specs()[0])  # a one-run heap: nothing to go on from
    lines = []
    checkpointed.run(executor=_Holds(), log=lines.append)
    assert (f"  {spec['key']}: its flow is lengthened from 0.2 s to 0.3 s; no segment of it is here to go on "
            "from: it runs from the start") in lines


def test_a_folder_whose_campaign_json_has_no_set_up_is_checked_against_its_results_set_up(tmp_path):
    # Round 1's campaign.json recorded no set-up: the gate reads the set-up from the folder's result, so
    # another dt, or a longer flow without checkpoints, is refused there too, and the same set-up resumes.
    campaign, spec = _heap_folder(tmp_path, 0.2, checkpoint_interval=0.0)
    recorded = json.loads((campaign.out_dir / "campaign.json").read_text())
    del recorded["setup"]
    (campaign.out_dir / "campaign.json").write_text(json.dumps(recorded))
    _with_flow(campaign, 0.2)._check_same_setup()
    with pytest.raises(ConfigError, match=r"was run with dt = 1e-05, not 2e-05: give the same value"):
        _with_flow(campaign, 0.2, dt=2e-5)._check_same_setup()
    with pytest.raises(ConfigError, match="with --checkpoint-interval, a longer one than its results' to lengthen"):
        _with_flow(campaign, 0.3)._check_same_setup()
    pathlib.Path(spec["result_path"]).unlink()  # nothing recorded at all: nothing to compare with
    _with_flow(campaign, 0.2, dt=2e-5)._check_same_setup()


def test_a_stopped_lengthening_taken_back_to_a_shorter_one_keeps_its_run_folder(tmp_path, fake_engine):
    # Results at 0.2 s; a lengthening to 0.4 s stopped after its third segment (job.json says 0.4);
    # the rerun at 0.3 s keeps the folder and reads three segments back, two of them the 0.2 s flow's
    # and one the 0.4 s flow's (the same engine runs), and the runner says so with that count.
    from granflow.dem.campaign import _job_record
    from granflow.dem.heap import readable_segments, run_segments
    from test_dem_resume import _Holds

    campaign, spec = _heap_folder(tmp_path, 0.2, chain=True)
    run_dir = pathlib.Path(spec["run_dir"])
    four = _with_flow(campaign, 0.4)
    run_segments(four.setups[spec["key"]], run_dir, campaign.profile, resume=True)
    (segment_folder(run_dir, 4) / "result.json").unlink()  # stopped in its fourth segment
    write_json(run_dir / "job.json", _job_record(four.specs()[0]))
    three = _with_flow(campaign, 0.3)
    three._check_same_setup()  # at least every result's flow
    (three_spec,) = three.specs()
    assert resumable_job(three_spec) and readable_segments(three.setups[spec["key"]], run_dir, three.profile) == 3
    lines = []
    three.run(executor=_Holds(), log=lines.append)
    assert f"  {spec['key']}: its flow is lengthened from 0.2 s to 0.3 s; goes on after its 3 finished stages" in lines
    fake_engine.runs.clear()
    assert run_segments(three.setups[spec["key"]], run_dir, three.profile, resume=True).resumed_segments == 3
    assert fake_engine.runs == []


def test_the_count_a_lengthening_goes_on_after_leaves_out_a_short_last_segment_and_reanalyse_keeps_a_changed_run(
        tmp_path, fake_engine):
    from granflow.dem.heap import chain_mismatch, readable_segments, run_segments

    odd = dataclasses.replace(TINY, flow_time=0.25, checkpoint_interval=0.1)
    run_segments(odd, tmp_path)
    longer = dataclasses.replace(odd, flow_time=0.3)
    assert readable_segments(odd, tmp_path) == 3 and readable_segments(longer, tmp_path) == 2
    assert chain_mismatch(odd, tmp_path) is None
    run_segments(longer, tmp_path, resume=True)  # its third segment ran again, 0.1 s long
    assert "segment 3 of 3 is not this flow's (steps [20000, 5000])" in chain_mismatch(odd, tmp_path)
    assert chain_mismatch(longer, tmp_path) is None and chain_mismatch(TINY, tmp_path) is None  # one run: no chain


def test_a_folder_of_one_run_heaps_resumes_with_checkpoints_but_not_with_another_set_up(tmp_path, capsys):
    # How a run is cut into engine runs is not its physics: a folder whose runs were one engine run each
    # (or that predates the option) takes checkpointed runs; the set-up check gets past it (the engine,
    # here `true`, then fails the run: exit 1, nothing recorded), and still refuses a physics change.
    from granflow.cli import main

    for recorded in (HeapSetup(geometry="wedge").to_dict(),
                     {k: v for k, v in HeapSetup(geometry="wedge").to_dict().items() if k != "checkpoint_interval"}):
        out = tmp_path / f"c{len(recorded)}"
        out.mkdir()
        (out / "campaign.json").write_text(json.dumps({"kind": "heap", "profile": {"engine": "liggghts"},
                                                       "setup": recorded}))
        argv = ["dem", "heap", "--out", str(out), "--binary", "true", "--rates", "2000", "--geometry", "wedge",
                "--flow-time", "4", "--checkpoint-interval", "1"]
        assert main(argv) == 1
        assert not list((out / "results").glob("*.json"))
        assert main([*argv, "--bed-depth", "20"]) == 2
        assert "was run with bed_depth = 14.0" in capsys.readouterr().err


def test_status_of_a_checkpointed_heap_counts_its_steps_across_segments_and_says_what_a_rerun_keeps(tmp_path):
    # A run in its third of four segments: the totals come from the first segment's deck (settle and
    # relax) and the job's flow_time (the whole 400000 steps: each segment's deck has its own 100000),
    # the step from the third's log (a restart keeps the step count); stopped, the line says a rerun
    # goes on after its two finished segments.
    from granflow.dem.campaign import CampaignLock, campaign_status, status_text

    folder = tmp_path / "heap"
    (folder / "results").mkdir(parents=True)
    (folder / "campaign.json").write_text(json.dumps({"kind": "heap", "lengths": [120.0], "rates": [2000.0],
                                                      "seeds": [1]}))
    run_dir = folder / "runs" / "L120-Q2000-s1"
    setup = dataclasses.replace(TINY, length=120.0, flow_time=8.0, checkpoint_interval=2.0, dt=2e-5)
    write_json(run_dir / "job.json", {"kind": "heap", "setup": setup.to_dict()})
    deck = {"settle_steps": 20000, "relax_steps": 2500, "flow_steps": 100000, "dt": 2e-5}
    for k in (1, 2, 3):
        write_json(segment_folder(run_dir, k) / "params.json", {"deck": deck})
    for k in (1, 2):
        write_json(segment_folder(run_dir, k) / "result.json", {"segment": k})
    (segment_folder(run_dir, 1) / "log.liggghts").write_text("   122500    58000   57000  0.1  0.7\n")
    (segment_folder(run_dir, 3) / "log.liggghts").write_text(
        "Loop time of 150 on 1 procs for 12500 steps with 58000 atoms\n"
        "   272500    58100   56900  0.1  0.7\n   272500    58100   56900  0.1  0.7\n"
        "   277500    58032   56824  0.1  0.7\n")
    write_json(run_dir / "result.json", {"theta_heap": 22.0})  # the run's own, before results/: not a stage
    # Stopped: these hand-made segments are not the job's (their decks are not its), so a rerun reads
    # none of them back, and the status says so rather than counting their records.
    (run,) = campaign_status(folder)["runs"]
    assert run["state"] == "stopped" and run["finished_stages"] == 0
    assert "stopped; a rerun starts it again (none of its 2 finished stages is one the rerun reads back)" in status_text(
        campaign_status(folder))
    with CampaignLock(folder):
        os.utime(run_dir / "job.json")  # the runner that took the folder (re)started the run: its job.json
        (run,) = campaign_status(folder)["runs"]
        assert run["state"] == "running" and (run["step"], run["steps"]) == (277500, 422500)
        assert run["pace"] == pytest.approx(12500 / 150) and run["grains"] == 56824
        assert "step 277500 of 422500 (66%), about 29 min left at its recent pace" in status_text(campaign_status(folder))


def test_status_of_a_stopped_checkpointed_heap_says_how_many_segments_a_rerun_goes_on_after(tmp_path, fake_engine):
    # A chain of four segments stopped in its third: the rerun reads two back, and the status says two.
    from granflow.dem.campaign import campaign_status, status_text
    from granflow.dem.heap import run_segments

    campaign, spec = _heap_folder(tmp_path, 0.4)
    pathlib.Path(spec["result_path"]).unlink()
    run_dir = pathlib.Path(spec["run_dir"])
    run_segments(campaign.setups[spec["key"]], run_dir, campaign.profile)
    (segment_folder(run_dir, 3) / "result.json").unlink()
    (run,) = campaign_status(campaign.out_dir)["runs"]
    assert run["state"] == "stopped" and run["finished_stages"] == 2 and run["same_job"] is True
    assert "a rerun of its command goes on after its 2 finished stages" in status_text(campaign_status(campaign.out_dir))
    fake_engine.runs.clear()
    assert run_segments(campaign.setups[spec["key"]], run_dir, campaign.profile, resume=True).resumed_segments == 2


def test_a_chain_stopped_right_after_a_redone_segment_reads_back_no_segment_of_the_chain_before(tmp_path,
                                                                                                fake_engine,
                                                                                                monkeypatch):
    # Segment 1 is redone (its record gone); the run is stopped right after it, before segment 2's turn.
    # Segments 2 and 3 of the chain before started from the old segment 1's restart: the next rerun must
    # not read them back, though their params (the same restart path) would match.
    from granflow.dem import heap
    from granflow.dem.heap import run_segments

    setup = dataclasses.replace(TINY, flow_time=0.3, checkpoint_interval=0.1)
    run_segments(setup, tmp_path)
    (segment_folder(tmp_path, 1) / "result.json").unlink()
    real = heap.WEDGE_HEAP_CONTINUE.execute

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(heap.WEDGE_HEAP_CONTINUE, "execute", stop)
    with pytest.raises(KeyboardInterrupt):
        run_segments(setup, tmp_path, resume=True)
    assert (segment_folder(tmp_path, 1) / "result.json").is_file()
    assert not segment_folder(tmp_path, 3).exists()  # nor its log, which dem status would read as this run's
    monkeypatch.setattr(heap.WEDGE_HEAP_CONTINUE, "execute", real)
    fake_engine.runs.clear()
    again = run_segments(setup, tmp_path, resume=True)
    assert again.resumed_segments == 1 and fake_engine.runs == [segment_folder(tmp_path, k) for k in (2, 3)]


def test_a_segment_without_its_dump_is_an_incomplete_run_named_in_one_line(tmp_path, fake_engine):
    from granflow.dem.errors import OutputError
    from granflow.dem.heap import heap_outputs, run_segments

    setup = dataclasses.replace(TINY, flow_time=0.3, checkpoint_interval=0.1)
    run_segments(setup, tmp_path)
    (segment_folder(tmp_path, 2) / "frames.dump").unlink()
    with pytest.raises(OutputError, match="segment 2 of 3 has no frames.dump: the run is not complete"):
        heap_outputs(setup, tmp_path, "log.liggghts")


def test_segment_folders_are_ordered_by_number():
    import tempfile

    from granflow.dem.heap import segment_folders

    with tempfile.TemporaryDirectory() as root:
        root = pathlib.Path(root)
        for k in (100, 9, 11, 2):
            segment_folder(root, k).mkdir()
        (root / "segment-xx").mkdir()
        (root / "segment-03.txt").write_text("")
        assert [p.name for p in segment_folders(root)] == ["segment-02", "segment-09", "segment-11", "segment-100"]


def test_the_heap_table_says_how_many_engine_runs_each_flow_took():
    from granflow.dem.campaign import TABLES

    result = {"setup": dataclasses.replace(TINY, checkpoint_interval=0.1).to_dict(), "length": 24.0, "width": 4.0,
              "rate": 1000.0, "seed": 1, "steady": False, "wall_time": 1.0, "engine_version": "x", "segments": 2}
    assert TABLES["heap"].row(result)["segments"] == 2
    del result["segments"]  # a one-run heap's result, and every result from before checkpoints
    assert TABLES["heap"].row(result)["segments"] == 1


def test_a_tiny_checkpointed_heap_on_two_ranks_is_one_flow(engine_profile, tmp_path):
    """The same two segments, with freezing, on 2 MPI ranks (the box cut along x): a restart written and
    read by both ranks, the frozen group renewed from it on both. One flow: every dump step once, the
    refill at its rate, the renewals at 0, 0.05, 0.1 and 0.15 s."""
    from granflow.dem.heap import heap_experiment, heap_outputs
    from granflow.dem.parsers import parse_thermo

    setup = dataclasses.replace(TINY, checkpoint_interval=0.1, freeze_depth=8.0, freeze_interval=0.05)
    profile = dataclasses.replace(engine_profile, ranks=2, timeout=300)
    result = heap_experiment(setup, tmp_path, profile)
    log_text, frames = heap_outputs(setup, tmp_path, profile.log_name)
    flow_start = int(parse_thermo(log_text)[-setup.flow_runs]["Step"][0])
    expected_steps = list(range(-(-flow_start // 5000) * 5000, flow_start + setup.steps(setup.flow_time) + 1, 5000))
    assert _frames_steps(frames) == expected_steps
    assert round(setup.rate * setup.flow_time) <= result["inserted"] <= round(setup.rate * setup.flow_time) + 10
    assert result["frozen_times"] == pytest.approx([0.0, 0.05, 0.1, 0.15]) and result["frozen_grains"][2] > 0
    assert result["segments"] == 2
