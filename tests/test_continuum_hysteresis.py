"""Heap hysteresis of the continuum model: a heap angle counts only once the heap has settled; the
numbers file is strict JSON and records the command that made it."""

import json
import math
import pathlib
import shlex

import numpy as np
import pytest

from granflow.continuum.closures import Closure
from granflow.continuum.figures import (
    STEADY_ANGLE_TOL, heap_hysteresis, plot_hysteresis, steady_heap_angle, unsteady_points,
)
from granflow.continuum.io import write_json
from granflow.continuum.scenarios import fed_heap

COMPARE_JSON = pathlib.Path(__file__).resolve().parents[1] / "data" / "continuum" / "compare.json"


def _strict(text):
    """json.loads that refuses the NaN / Infinity tokens Python's json accepts by default."""
    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def _long_run(flux, start, closure=Closure(), t_end=6000.0):
    return fed_heap(flux, length=60.0, closure=closure, start_angle=start, t_end=t_end, saves=2).slope_angle(
        (15.0, 45.0), surface=False)


def test_a_heap_not_settled_at_a_short_run_is_nan_and_flagged_or_extended_to_the_long_run_angle():
    # Q = 0.5 from below (16 deg) fills the heap by t ~ 850: at t = 200 the deposit has not reached
    # the window's lower half and no grain has left
    short = steady_heap_angle(0.5, start_angle=16.0, t_end=200.0, t_max=200.0)
    assert not short["steady"] and math.isnan(short["angle"]) and short["t_end"] == 200.0
    assert short["drift"] > 1.0 and short["flux_error"] == 1.0  # still moving, nothing out yet
    long = _long_run(0.5, 16.0)
    assert abs(short["last_angle"] - long) > 3.0  # what t_end alone would have reported
    extended = steady_heap_angle(0.5, start_angle=16.0, t_end=200.0, t_max=12000.0)
    assert extended["steady"] and extended["t_end"] == 1600.0  # 200 -> 400 -> 800 -> 1600
    # tolerance: the criterion's own 0.01 deg (measured 0.003: the frozen bed depends on the time
    # steps of the transient, which the checks' saved times cut differently)
    assert extended["angle"] == pytest.approx(long, abs=STEADY_ANGLE_TOL)


def test_a_frozen_window_the_feed_has_not_reached_is_not_steady():
    # the angle alone would pass (the bed below the front is untouched), the outflow does not
    got = steady_heap_angle(0.5, start_angle=16.0, t_end=100.0, t_max=100.0, window=(40.0, 50.0))
    assert got["drift"] == 0.0 and got["last_angle"] == pytest.approx(16.0, abs=1e-9)
    assert got["flux_error"] == 1.0 and not got["steady"] and math.isnan(got["angle"])


@pytest.mark.parametrize("flux, start", [(0.5, 16.0), (0.5, 34.0), (2.0, 16.0), (2.0, 34.0)])
def test_a_steady_angle_agrees_with_a_four_times_longer_run(flux, start):
    got = steady_heap_angle(flux, start_angle=start)
    assert got["steady"] and got["t_end"] == 1500.0 and got["angle"] == got["last_angle"]
    assert got["angle"] == pytest.approx(_long_run(flux, start), abs=STEADY_ANGLE_TOL)  # the criterion's tolerance


def test_hysteresis_keeps_unsteady_points_off_the_curves_and_the_figure_marks_them():
    hyst = heap_hysteresis([0.5, 10.57], t_end=300.0, t_max=300.0)
    bad = unsteady_points(hyst)
    # Q = 0.5 from below fills by t ~ 850 (both closures); Q = 10.57 settles by t ~ 150 from either side
    assert ("two", "below", 0) in bad and ("single", "below", 0) in bad
    assert not any(i == 1 for *_, i in bad)
    for name, side, i in bad:
        assert math.isnan(hyst[f"{name}_{side}"][i]) and not hyst[f"{name}_{side}_steady"][i]
        assert math.isfinite(hyst[f"{name}_{side}_last_angle"][i])
    assert np.all(np.isfinite(hyst["two_above"][1:])) and hyst["steadiness"]["angle_tol_deg"] == STEADY_ANGLE_TOL
    ax = plot_hysteresis(hyst)
    crosses = [line for line in ax.lines if line.get_marker() == "x"]
    assert len(crosses) == len(bad)
    assert [c.get_label() for c in crosses][0].startswith("not steady by t = 300")
    assert math.isnan(next(l for l in ax.lines if l.get_label() == "two angles, from below").get_ydata()[0])
    notes = [t.get_text() for t in ax.get_legend().get_texts() if t.get_text().startswith("steady:")]
    assert len(notes) == 1 and notes[0].startswith(f"steady: {8 - len(bad)} of 8 points")


def test_steadiness_settings_out_of_range_are_refused():
    with pytest.raises(ValueError, match="t_end = 2000 must not exceed t_max = 1000"):
        steady_heap_angle(1.0, start_angle=16.0, t_end=2000.0, t_max=1000.0)
    with pytest.raises(ValueError, match="angle_tol"):
        steady_heap_angle(1.0, start_angle=16.0, angle_tol=-0.1)


def test_write_json_writes_nan_and_inf_as_null_and_refuses_what_json_cannot_hold(tmp_path):
    path = write_json({"a": math.nan, "b": [1.0, math.inf, -math.inf], "c": np.array([np.nan, 2.0]),
                       "d": np.float64(np.nan), "e": np.bool_(True), "f": (np.int64(3), None)}, tmp_path / "x.json")
    assert _strict(path.read_text()) == {"a": None, "b": [1.0, None, None], "c": [None, 2.0], "d": None, "e": True,
                                         "f": [3, None]}
    with pytest.raises(TypeError):
        write_json({"path": tmp_path}, tmp_path / "y.json")
    assert not (tmp_path / "y.json").exists()


def test_compare_prints_and_records_unsteady_points_and_its_command(tmp_path, capsys):
    from granflow.cli import main

    argv = ["flow", "compare", "--Q", "0.5", "--t-end", "200.0", "--t-max", "200.0", "--out", str(tmp_path / "c")]
    assert main(argv) == 0
    out = capsys.readouterr().out
    numbers = _strict((tmp_path / "c" / "compare.json").read_text())
    hyst = numbers["hysteresis"]
    assert hyst["two_below"] == [None] and hyst["two_below_steady"] == [False]
    steady = sum(hyst[f"{c}_{s}_steady"][0] for c in ("two", "single") for s in ("above", "below"))
    assert "from below NOT STEADY by t = 200 (last " in out and f"steady: {steady} of 4 heap angles" in out
    assert steady >= 1 and hyst["single_above"][0] == pytest.approx(hyst["theta_star"], abs=1e-9)  # BCRE from above: fast
    assert numbers["all_steady"] is False
    assert numbers["made_by"]["command"] == shlex.join(["granflow", *argv])
    assert main([*argv, "--require-steady"]) == 1
    capsys.readouterr()
    assert main(["flow", "compare", "--Q", "1", "--t-end", "2000", "--t-max", "1000", "--out", str(tmp_path / "d")]) == 2
    assert "t_end = 2000 must not exceed t_max = 1000" in capsys.readouterr().err


def test_committed_compare_json_is_strict_steady_and_what_its_recorded_command_gives(tmp_path, capsys):
    from granflow import __version__
    from granflow.cli import main

    committed = _strict(COMPARE_JSON.read_text())
    made_by = committed["made_by"]
    assert made_by["granflow"] == __version__
    words = shlex.split(made_by["command"])
    assert words[:3] == ["granflow", "flow", "compare"]
    assert words[words.index("--json") + 1] == "data/continuum/compare.json"
    # the same command, writing elsewhere
    words[words.index("--out") + 1] = str(tmp_path / "out")
    words[words.index("--json") + 1] = str(tmp_path / "compare.json")
    assert main(words[1:]) == 0
    capsys.readouterr()
    again = _strict((tmp_path / "compare.json").read_text())
    assert committed["all_steady"] is True
    for key in ("hysteresis", "release", "closure", "params"):
        _assert_same(again[key], committed[key], key)


def _assert_same(got, want, where):
    """Equal structure; numbers equal to 1e-9 (relative), nulls, flags and strings equal."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), where
        for key in want:
            _assert_same(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for k, (a, b) in enumerate(zip(got, want)):
            _assert_same(a, b, f"{where}[{k}]")
    elif isinstance(want, float) and not isinstance(want, bool):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), where
    else:
        assert got == want, where


def test_committed_dem_fit_json_is_strict_and_records_its_command():
    from granflow import __version__

    recorded = _strict((COMPARE_JSON.parent / "dem_fit.json").read_text())
    assert recorded["made_by"] == {"command": "granflow flow fit-dem --out data/continuum/dem_fit.json",
                                   "granflow": __version__}


def test_docs_hysteresis_table_is_the_committed_compare_json():
    import re

    text = (COMPARE_JSON.parents[2] / "docs" / "continuum.rst").read_text()
    block = text[text.index("* **Heap hysteresis**"):text.index("* **Released mass**")]
    rows = re.findall(r"^     \* - (\d+\.\d+)\n((?:       - \d+\.\d+\n){6})", block, flags=re.M)
    assert len(rows) == 4
    hyst = _strict(COMPARE_JSON.read_text())["hysteresis"]
    for i, (flux, rest) in enumerate(rows):
        q, r, sed, below, above, ero, loop = [float(flux)] + [float(v) for v in re.findall(r"\d+\.\d+", rest)]
        # the table rounds to 0.01
        for shown, value in ((q, hyst["flux"][i]), (r, hyst["R"][i]), (sed, hyst["theta_sed"][i]),
                             (below, hyst["two_below"][i]), (above, hyst["two_above"][i]), (ero, hyst["theta_ero"][i]),
                             (loop, hyst["two_above"][i] - hyst["two_below"][i])):
            assert shown == pytest.approx(value, abs=0.005 + 1e-12)
