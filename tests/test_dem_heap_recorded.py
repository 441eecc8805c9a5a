"""The heap analysis on a recorded reduced-heap run, against the shipped result of that run.

`tests/data/heap_wedge_frames.dump.gz` holds 5 frames (every 4th of the last 20, t = 3.05-4.05 s) of
`data/dem/heap-hysteresis-pilot-below`'s run L60-Q2000-s1 (LIGGGHTS 3.8.0, L = 60 d, started at 19 deg),
columns x y z [m, to 1e-5] and vx vz [m/s, to 1e-3]. Its shipped result was computed from all 65 steady
frames; a fifth of them in its last second must give the same interface, surface, thickness and guard
within the errors stated below, and the guard must catch a base that reaches into the recorded flow.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

import numpy as np
import pytest

from granflow.dem import analysis
from granflow.dem.heap import HeapSetup
from granflow.dem.parsers import parse_dump

ROOT = pathlib.Path(__file__).resolve().parents[1]
FRAMES = ROOT / "tests" / "data" / "heap_wedge_frames.dump.gz"
RESULT = ROOT / "data" / "dem" / "heap-hysteresis-pilot-below" / "results" / "L60-Q2000-s1.json"


@pytest.fixture(scope="module")
def recorded():
    result = json.loads(RESULT.read_text())
    setup = HeapSetup(**{k: v for k, v in result["setup"].items() if k in HeapSetup.__dataclass_fields__})
    frames = parse_dump(FRAMES)
    d, x_range = setup.diameter, tuple(result["x_fit_range"])
    lines = []
    for frame in frames:
        c = frame["columns"]
        angle, _, intercept = analysis.surface_line(c["x"] / d, c["y"] / d, c["z"] / d, x_range, setup.width)
        lines.append((angle, intercept))
    return result, setup, frames, lines, x_range


def block(recorded, setup=None):
    result, own, frames, lines, x_range = recorded
    return analysis.profile_block(frames, list(range(len(frames))), lines, setup or own, x_range)


def test_recorded_frames_give_the_runs_interface_surface_and_thickness(recorded):
    result = recorded[0]
    got = block(recorded)
    # the interface: within 2 combined sigma of the full run's (the subsample's own error is 1.6 deg)
    sigma = math.hypot(got["theta_interface_err"], result["theta_interface_err"])
    assert abs(got["theta_interface"] - result["theta_interface"]) <= 2.0 * sigma
    # the surface within 0.5 deg (3 x the run's block spread, 0.16 deg), R within 1 d (3 x its 0.34 d)
    assert got["theta_surface"] == pytest.approx(result["theta_surface"], abs=0.5)
    assert got["R"] == pytest.approx(result["R"], abs=1.0)
    # steady and long enough: interface parallel to the surface within 2 sigma, as the run was
    assert abs(got["theta_interface"] - got["theta_surface"]) <= analysis.PARALLEL_SIGMAS * got["theta_interface_err"]
    assert result["parallel"] is True and result["usable"] is True


def test_recorded_guard_per_window_and_a_base_reaching_into_the_flow(recorded):
    result, setup = recorded[0], recorded[1]
    got = block(recorded)
    assert got["guard_windows"]["x"] == pytest.approx(result["guard_windows"]["x"])
    # each window's distance from the deepest flowing depth to the glued base within 1 d of the full run's
    assert got["guard_windows"]["distance"] == pytest.approx(result["guard_windows"]["distance"], abs=1.0)
    assert got["guard_distance"] >= analysis.GUARD_MIN
    # The same recorded flow over a bed assumed 8 d thinner (the wedge 8 d higher): under 2 d everywhere.
    high = block(recorded, dataclasses.replace(setup, bed_depth=setup.bed_depth - 8.0))
    assert max(high["guard_windows"]["distance"]) < analysis.GUARD_MIN
    assert high["guard_distance"] < analysis.GUARD_MIN


def _frozen_below(recorded, depth):
    """The recorded frames with every grain deeper than `depth` (normal to each frame's surface line, in
    d) given a velocity of exactly zero, as a frozen grain is dumped (dem/bed.py, flow_commands)."""
    setup, frames, lines = recorded[1], recorded[2], recorded[3]
    out = []
    for frame, (angle, intercept) in zip(frames, lines):
        c = dict(frame["columns"])
        deep = analysis.depth_below_surface(c["x"] / setup.diameter, c["z"] / setup.diameter, angle, intercept) > depth
        c["vx"], c["vz"] = np.where(deep, 0.0, c["vx"]), np.where(deep, 0.0, c["vz"])
        out.append(dict(frame, columns=c))
    return out


def test_recorded_guard_sees_a_frozen_bed_reaching_into_the_flow(recorded):
    result, setup, frames, lines, x_range = recorded
    unfrozen = block(recorded)
    assert unfrozen["guard_distance"] >= analysis.GUARD_MIN  # the glued base alone: 3.8 d clear
    # Frozen from 12 d below the surface: the recorded flow (mean speed > GUARD_SPEED to about 10.5 d)
    # comes within 2 d of the frozen top in every window, so the guard fails the run.
    frozen_frames = _frozen_below(recorded, 12.0)
    indices = list(range(len(frames)))
    frozen = analysis.profile_block(frozen_frames, indices, lines, dataclasses.replace(setup, freeze_depth=12.0), x_range)
    assert max(frozen["guard_windows"]["distance"]) < analysis.GUARD_MIN
    assert frozen["guard_distance"] < unfrozen["guard_distance"]
    # The same frames read as a run without freezing: zero velocities do not move its base.
    plain = analysis.profile_block(frozen_frames, indices, lines, setup, x_range)
    assert plain["guard_windows"]["distance"] == pytest.approx(unfrozen["guard_windows"]["distance"], abs=0.3)


def test_a_flow_in_freeze_intervals_is_read_as_one_run(recorded):
    # A log as a frozen run writes it (dem/bed.py, flow_commands): a settle run, then the flow in two
    # intervals, a GRANFLOW_FROZEN line at each renewal and the refill's insertion lines. Times count
    # from the first interval's start, the refill and the grains over all intervals.
    result, setup, frames = recorded[0], recorded[1], recorded[2]
    frozen = dataclasses.replace(setup, freeze_depth=10.0, freeze_interval=setup.flow_time / 2)
    assert frozen.flow_runs == 2
    step0 = frames[0]["step"] - 20000
    mid = step0 + frozen.steps(frozen.freeze_interval)
    end = step0 + frozen.steps(frozen.flow_time)

    def block(steps, grains):
        rows = "".join(f"{s:10d} {n + 600:8d} {n:8d} 1e-5 0.5\n" for s, n in zip(steps, grains))
        return f"    Step    Atoms          nflow            kef            kpg \n{rows}Loop time of 1.0 on 1 procs\n"

    log = block([0, 100], [5000, 5000])
    log += f"GRANFLOW_FROZEN step={step0} n=1200\n"
    log += block([step0, mid], [5000, 5100])
    log += "".join(f"INFO: Particle insertion feeder: inserted 20 particle templates (mass 1e-5) at step {s}\n"
                   for s in range(step0 + 250, mid + 1, 250))
    log += f"GRANFLOW_FROZEN step={mid} n=1300\n"
    log += block([mid, end], [5100, 5050])
    log += "".join(f"INFO: Particle insertion feeder: inserted 20 particle templates (mass 1e-5) at step {s}\n"
                   for s in range(mid + 250, end + 1, 250))
    got = analysis.heap_analysis(frozen, log, frames)
    assert got["times"][0] == pytest.approx(20000 * frozen.dt)
    assert got["frozen_times"] == pytest.approx([0.0, frozen.freeze_interval])
    assert got["frozen_grains"] == [1200, 1300]
    n_events = (end - step0) // 250
    assert got["insertions"] == n_events and got["inserted"] == 20 * n_events
    assert got["left_the_box"] == 20 * n_events - (5050 - 5000)  # the grains at the flow's start and end
    # read as a one-run flow, only the last interval counts: the set-up says how many there are
    plain = analysis.heap_analysis(setup, log, frames)
    assert plain["left_the_box"] == 20 * n_events - (5050 - 5100)
