"""Parsers and log checks on recorded LIGGGHTS output (tests/data), no engine needed."""

import pathlib

import numpy as np
import pytest

from granflow.dem.engine import check_log, engine_version
from granflow.dem.errors import LostGrains, OutputError, RunFailed, RunIncomplete, TimestepWarning
from granflow.dem.parsers import parse_ave_time, parse_dump, parse_thermo, parse_timing, thermo_step
from granflow.dem.plane import PlaneSetup, measure_thickness

DATA = pathlib.Path(__file__).parent / "data"


def test_thermo_blocks_of_a_probe_log():
    blocks = parse_thermo(DATA / "probe.log")
    assert len(blocks) == 15  # one block per 0.02 s chunk of a 0.3 s dwell
    assert set(blocks[0]) == {"Step", "Atoms", "kef", "kpg"}
    steps = np.concatenate([b["Step"] for b in blocks])
    assert np.all(np.diff(steps) >= 0)
    assert blocks[0]["Atoms"][0] == 137  # 106 flowing + 31 base grains
    assert engine_version((DATA / "probe.log").read_text()) == "LIGGGHTS-PUBLIC 3.8.0"


def test_thermo_skips_warning_lines_and_reads_text():
    text = "Step Atoms kpg\n0 10 1.5\nWARNING: something\n100 10 2.5\nLoop time of 1.0 on 1 procs\n"
    (block,) = parse_thermo(text)
    np.testing.assert_array_equal(block["kpg"], [1.5, 2.5])


def test_timing_breakdowns_of_both_engines_recorded_logs():
    # LIGGGHTS 3.8 (a probe's 15 runs): "Pair  time (%) = T (P)" lines, no Modify line; the sections add
    # up to the loop time within the rounding of the printed numbers.
    runs = parse_timing(DATA / "probe.log")
    assert len(runs) == 15
    first = runs[0]
    assert (first["loop"], first["procs"], first["steps"], first["atoms"]) == (0.048938, 1, 2000, 137)
    assert first["pair"] == 0.0399823 and first["other"] == 0.00700872 and "modify" not in first
    assert (first["nlocal"], first["nghost"]) == (137.0, 117.0)
    assert sum(first[k] for k in ("pair", "neigh", "comm", "output", "other")) == pytest.approx(first["loop"], rel=1e-4)
    # Each run's last thermo step: the probe's runs of 2000 steps go on from step 30000.
    assert [run["last_step"] for run in runs[:3]] == [32000, 34000, 36000]
    # LAMMPS (the recorded heap log): the section table's average column, Modify apart, Other's lone cell.
    runs = parse_timing(DATA / "lammps_heap.log.gz")
    assert len(runs) == 5
    first = runs[0]
    assert (first["loop"], first["steps"], first["atoms"]) == (0.136114, 2000, 391)
    assert first["modify"] == 0.078449 and first["other"] == 0.002106 and first["nghost"] == 248.0
    assert sum(first[k] for k in ("pair", "neigh", "comm", "output", "modify", "other")) == pytest.approx(
        first["loop"], rel=1e-3)
    # LAMMPS's default thermo (step, then a temperature in floating point) gives the last step too.
    assert [run["last_step"] for run in runs] == [2000, 4000, 6000, 26000, 56000]
    # a run cut short has no loop line: nothing; a loop line on its own: the loop alone
    assert parse_timing("Step Atoms\n0 10\n") == []
    assert parse_timing("Loop time of 2.5 on 2 procs for 100 steps with 50 atoms, finish time x\n") == [
        {"loop": 2.5, "procs": 2, "steps": 100, "atoms": 50, "last_step": None}]


def test_thermo_step_reads_both_engines_thermo_lines_and_nothing_else(tmp_path):
    assert thermo_step("   12500   123171   4021   1.5e-3") == 12500  # a deck's custom thermo: step atoms ...
    assert thermo_step("2000    0.35121   0   0") == 2000  # LAMMPS's default: step, then a temperature
    for line in ("Step Atoms nflow", "WARNING: 3 atoms lost", "Loop time of 2.5 on 2 procs for 100 steps",
                 "Pair  time (%) = 0.04 (81.7)", "  1 by 2 by 1 MPI processor grid", "-5 10", "12 x", "", "7"):
        assert thermo_step(line) is None, line
    # dem status's last step reads by the same rule: a LAMMPS log whose last thermo line has a temperature
    from granflow.dem.campaign import _last_step

    path = tmp_path / "log.lammps"
    path.write_text("Step Temp E_pair\n0 0 0\n1000 0.0231 -1.5\nLoop time of 1.0 on 1 procs for 1000 steps with 9 atoms\n")
    assert _last_step(path) == 1000


def test_prepare_log_has_settle_kick_and_flow_runs():
    blocks = parse_thermo(DATA / "prepare.log")
    assert [b["th"][-1] for b in blocks] == [0.0, 35.0, 28.0]


def test_dump_frames_sorted_by_id_with_changing_count():
    frames = parse_dump(DATA / "settled.dump")
    assert [len(f["columns"]["id"]) for f in frames] == [0, 106]  # before and after the pour
    ids = frames[-1]["columns"]["id"]
    assert np.all(np.diff(ids) > 0)
    assert frames[-1]["box"].shape == (3, 2)


def test_dump_sorting_and_truncation():
    text = ("ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp ff\n0 1\n0 1\n0 1\n"
            "ITEM: ATOMS id z x\n7 0.5 0.1\n3 0.2 0.9\n")
    (frame,) = parse_dump(text)
    np.testing.assert_array_equal(frame["columns"]["id"], [3, 7])
    np.testing.assert_array_equal(frame["columns"]["x"], [0.9, 0.1])  # mapped by header name
    with pytest.raises(OutputError, match="truncated"):
        parse_dump(text.rsplit("\n", 2)[0] + "\n")


def test_ave_time_by_header_names():
    cols = parse_ave_time("# Time-averaged data\n# TimeStep c_ke v_h\n100 1.0 2.0\n200 3.0 4.0\n")
    np.testing.assert_array_equal(cols["v_h"], [2.0, 4.0])
    with pytest.raises(OutputError, match="header"):
        parse_ave_time("1 2 3\n")


def test_measured_thickness_of_recorded_layer():
    columns = parse_dump(DATA / "settled.dump")[-1]["columns"]
    setup = PlaneSetup(thickness=2, length=8, width=6)
    # 106 grains poured as R = 2 nominal; the measured surface sits a little lower (grains nest in the base)
    assert measure_thickness(columns, setup) == pytest.approx(1.77, abs=0.01)


GOOD = "LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, compiled)\nStep Atoms\n0 1\nLoop time of 0.1 on 1 procs\n"


@pytest.mark.parametrize(
    "text, code, error, match",
    [
        (GOOD.replace("Loop time of", "Loop tim"), 0, RunIncomplete, "no 'Loop time of'"),
        (GOOD + "ERROR: Illegal fix command\n", 0, RunFailed, "Illegal fix command"),
        (GOOD, 1, RunFailed, "exited with status 1"),
        (GOOD + "ERROR: Lost atoms: original 20 current 19\n", 1, LostGrains, "lost"),
        (GOOD + "WARNING: time-step is 43.2 % of rayleigh time\n", 0, TimestepWarning, "rayleigh"),
        # LIGGGHTS sent SIGTERM from outside: it writes a forced restart, ends the loop and exits 0 (the
        # lines as a 100 d x 20 d probe logged them, 2026-12-21)
        (GOOD.replace("Loop time", "  145000    14566  3.06e-05  2.92e-06  0.1966\n"
                      "WARNING: Forced restart written (./src/output.cpp:427)\n"
                      "  145179    14566  3.02e-05  3.00e-06  0.1947\nLoop time"), 0, RunIncomplete, "stopped by a signal"),
    ],
)
def test_check_log_tells_failures_apart(tmp_path, text, code, error, match):
    with pytest.raises(error, match=match) as info:
        check_log(text, code, tmp_path)
    assert info.value.run_dir == tmp_path and info.value.log_tail


def test_check_log_accepts_a_good_run(tmp_path):
    check_log(GOOD, 0, tmp_path)
    check_log((DATA / "probe.log").read_text(), 0, tmp_path, end_marker="GRANFLOW_PROBE")
    check_log((DATA / "prepare.log").read_text(), 0, tmp_path, end_marker="GRANFLOW_PREPARED")


def test_check_log_reads_a_stop_said_on_the_screen_only(tmp_path):
    with pytest.raises(RunIncomplete, match="stopped by a signal"):
        check_log(GOOD, 0, tmp_path, screen_text="WARNING: Forced restart written (./src/output.cpp:427)\n")


def test_check_log_refuses_a_deck_that_did_not_reach_its_end(tmp_path):
    with pytest.raises(RunIncomplete, match="no 'GRANFLOW_PROBE' in the log"):
        check_log(GOOD, 0, tmp_path, end_marker="GRANFLOW_PROBE")
    probe = (DATA / "probe.log").read_text()
    with pytest.raises(RunIncomplete, match="did not reach its end"):
        check_log(probe[:probe.index("GRANFLOW_PROBE")], 0, tmp_path, end_marker="GRANFLOW_PROBE")


def test_last_frame_round_trip_through_gzip(tmp_path):
    from granflow.dem.parsers import write_last_frame

    target = write_last_frame(DATA / "settled.dump", tmp_path / "snap.dump.gz", columns=("id", "x", "y", "z"))
    (frame,) = parse_dump(target)
    original = parse_dump(DATA / "settled.dump")[-1]["columns"]
    np.testing.assert_allclose(frame["columns"]["z"], original["z"], rtol=1e-6)


def test_deceleration_rule_on_kinetic_energy_series():
    from granflow.dem.plane import _decelerating

    setup = PlaneSetup(check_interval=0.02, trend_window=0.2, decel_ratio=0.8)
    t = np.arange(40) * 0.02
    assert _decelerating(np.exp(-t / 0.3), setup)  # falls by e^(-0.2/0.3) = 0.51 per window
    assert not _decelerating(0.5 + 0.01 * np.sin(7 * t), setup)  # steady flow
    assert not _decelerating(np.exp(-t / 0.3)[:15], setup)  # too short to judge
