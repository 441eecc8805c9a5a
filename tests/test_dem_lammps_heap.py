"""The heap on LAMMPS: the refill count read from its log, and one tiny heap run through the seam.

LIGGGHTS logs one "Particle insertion" line per insertion event; the LAMMPS heap deck's flow run has a
thermo column `inserted` (fix deposit's running count) instead. The recorded files come from the
run of `RECORDED` below on LAMMPS 22 Jul 2025 - Update 4 (one frame of its dump kept).
"""

from __future__ import annotations

import gzip
import pathlib
import shutil

import pytest

from granflow.dem.analysis import heap_analysis, insertions
from granflow.dem.engine import ENGINES, EngineProfile
from granflow.dem.heap import HeapSetup, heap_experiment
from granflow.dem.parsers import parse_dump, parse_thermo

DATA = pathlib.Path(__file__).parent / "data"
RECORDED = HeapSetup(length=24.0, width=4.0, pile_height=12.0, flow_time=0.3, settle_time=0.2, seed=1)


def test_lammps_heap_log_counts_the_deposited_grains():
    log = gzip.decompress((DATA / "lammps_heap.log.gz").read_bytes()).decode()
    frames = parse_dump(DATA / "lammps_heap_frames.dump.gz")
    flow = parse_thermo(log)[-1]
    assert insertions(log) == []  # no LIGGGHTS insertion lines: counting those would give 0
    result = heap_analysis(RECORDED, log, frames)
    # 2000 grains/s for 0.3 s, one grain every round(1 / (rate dt)) = 50 steps over 30000 steps.
    assert result["inserted"] == int(flow["inserted"][-1]) == 600
    assert result["insertions"] == 600 and result["inserted_rate"] == pytest.approx(2000.0)
    assert result["left_the_box"] == 600 - (int(flow["nflow"][-1]) - int(flow["nflow"][0])) > 0


@pytest.mark.lammps
def test_tiny_heap_on_lammps_through_the_seam(tmp_path):
    """A tiny heap (16 d x 3 d, 0.05 s of refill) runs on LAMMPS and its refill is counted."""
    if shutil.which(ENGINES["lammps"].binary) is None:
        pytest.skip("LAMMPS (the lammps[mpi] wheel) is not installed")
    setup = HeapSetup(length=16.0, width=3.0, pile_height=5.0, feed_length=6.0, flow_time=0.05,
                      settle_time=0.05, dump_interval=0.01, seed=2)
    result = heap_experiment(setup, tmp_path, EngineProfile(engine="lammps", timeout=120))
    assert result["engine_version"].startswith("22 Jul 2025")
    assert result["inserted"] == round(setup.rate * setup.flow_time) == 100
    assert result["left_the_box"] >= 0


@pytest.mark.parametrize("command_engine", ["lammps", "liggghts"])
def test_reanalyse_uses_each_runs_own_set_up_not_the_command_lines(tmp_path, command_engine):
    # A run made at dt = 2e-5 s, reanalysed by a command that does not repeat --dt: its times (step x dt)
    # and everything timed from them stay those of its own set-up. Nor need it repeat --engine lammps:
    # the run's log is its own engine's (log.lammps; before, it looked for log.liggghts and failed).
    import dataclasses
    import json

    from granflow.dem.campaign import HeapCampaign

    made = dataclasses.replace(RECORDED, dt=2e-5)
    log = gzip.decompress((DATA / "lammps_heap.log.gz").read_bytes()).decode()
    run_dir = tmp_path / "runs" / "L24-Q2000-s1"
    run_dir.mkdir(parents=True)
    (run_dir / "frames.dump").write_bytes(gzip.decompress((DATA / "lammps_heap_frames.dump.gz").read_bytes()))
    (run_dir / ENGINES["lammps"].log_name).write_text(log)
    old = heap_analysis(made, log, parse_dump(run_dir / "frames.dump"))
    old |= {"wall_time": 1.0, "engine_version": "22 Jul 2025 - Update 4", "setup": made.to_dict(),
            "simulated_time": made.settle_time + made.flow_time, "key": "L24-Q2000-s1", "ranks": 1, "engine": "lammps"}
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "L24-Q2000-s1.json").write_text(json.dumps(old))
    campaign = HeapCampaign(tmp_path, (24.0,), (2000.0,), (1,), HeapSetup(width=4.0, flow_time=0.3, settle_time=0.2),
                            EngineProfile(engine=command_engine))
    assert campaign.setup.dt == 1e-5
    campaign.reanalyse(log=lambda line: None)
    new = json.loads((tmp_path / "results" / "L24-Q2000-s1.json").read_text())
    assert new["times"] == pytest.approx(old["times"]) and new["setup"]["dt"] == 2e-5
    assert new["engine"] == "lammps" and new["inserted"] == old["inserted"] == 600
    assert new["times"] != pytest.approx(heap_analysis(RECORDED, log, parse_dump(run_dir / "frames.dump"))["times"])
