"""Real LIGGGHTS runs on tiny inclined planes (about a hundred grains, a fraction of a simulated second).

The tests that need no engine (refusals before a run) carry no `liggghts` mark, so they run everywhere."""

import csv
import json
import math

import pytest

from granflow.dem.campaign import Campaign
from granflow.dem.deck import resolve_deck
from granflow.dem.engine import EngineProfile, run_deck
from granflow.dem.heap import HeapSetup
from granflow.dem.errors import ConfigError, RunFailed, SetupError, TimestepWarning
from granflow.dem.plane import PlaneSetup, find_stop_angle, prepare, probe

TINY = PlaneSetup(thickness=2.0, length=8.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=0.05,
                  dwell=0.5, flow_angle=30.0)


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("plane") / "prepare"
    return run_dir, prepare(TINY, run_dir)


@pytest.mark.liggghts
def test_prepare_builds_runs_and_parses(prepared):
    run_dir, info = prepared
    for name in ("in.deck", "params.json", "stdout.txt", "stderr.txt", "log.liggghts", "base.in",
                 "settled.dump", "flowing.dump", "flowing.restart", "result.json"):
        assert (run_dir / name).exists(), name
    assert info["n_grains"] == TINY.n_grains
    assert 1.0 < info["measured_thickness"] < 2.5
    assert info["engine_version"].startswith("LIGGGHTS-PUBLIC")
    params = json.loads((run_dir / "params.json").read_text())
    assert params["setup"]["thickness"] == 2.0 and params["deck"]["n_grains"] == TINY.n_grains


@pytest.mark.liggghts
def test_stop_well_below_and_flow_well_above(prepared, tmp_path):
    _, info = prepared
    low = probe(TINY, tmp_path / "p10", 10.0, info["restart"], dwell=0.5)
    high = probe(TINY, tmp_path / "p40", 40.0, info["restart"], dwell=0.5)
    assert low.stopped and low.ke_final < TINY.ke_stop
    assert not high.stopped and high.ke_final > 100 * TINY.ke_stop
    assert low.simulated_time < 0.4 and high.simulated_time == pytest.approx(0.5)  # calm ends a probe early


@pytest.mark.liggghts
def test_two_ranks_give_a_run_that_parses(prepared, tmp_path):
    _, info = prepared
    two = probe(TINY, tmp_path / "p10x2", 10.0, info["restart"], EngineProfile(ranks=2))
    assert two.stopped
    assert "2 by 1 by 1 MPI processor grid" in (tmp_path / "p10x2" / "log.liggghts").read_text()


@pytest.mark.liggghts
def test_bisection_brackets_the_stop_angle(tmp_path):
    result = find_stop_angle(TINY, tmp_path, low=15.0, precision=4.0)
    lo, hi = result["bracket_low"], result["bracket_high"]
    assert hi - lo <= 4.0
    assert 15.0 <= lo < result["theta_stop"] == 0.5 * (lo + hi) < hi <= 30.0
    probes = result["probes"]
    # The first probe checks `low`; each later one is the centre of the bracket left by those before it,
    # and the bracket moves to the side of the outcome: replaying the outcomes gives the same angles.
    assert probes[0]["theta"] == 15.0 and probes[0]["stopped"] is True
    a, b = 15.0, TINY.flow_angle
    for p in probes[1:]:
        assert p["theta"] == 0.5 * (a + b)
        a, b = (p["theta"], b) if p["stopped"] else (a, p["theta"])
    assert (a, b) == (lo, hi)
    # Ordering: every angle that stopped lies below every angle that flowed, and the bracket is the
    # highest stop and the lowest flow (or the flow angle, if no probe flowed).
    stopped = [p["theta"] for p in probes if p["stopped"]]
    flowing = [p["theta"] for p in probes if not p["stopped"]]
    assert max(stopped) == lo and min(flowing, default=TINY.flow_angle) == hi
    assert len(probes) == 1 + math.ceil(math.log2((TINY.flow_angle - 15.0) / 4.0))
    assert (tmp_path / "stop_angle.json").exists()


@pytest.mark.liggghts
def test_engine_error_is_raised_with_run_dir_and_tail(tmp_path):
    with pytest.raises(RunFailed, match="ERROR") as info:
        run_deck(EngineProfile(), tmp_path, "units si\nfix nonsense all no/such/style\n")
    assert info.value.run_dir == tmp_path and "no/such/style" in info.value.log_tail


def test_missing_engine_is_a_setup_error_that_says_how_to_install_that_engine(tmp_path):
    with pytest.raises(SetupError, match=r"liggghts \('no-such-liggghts'\) not found; .*Debian package liggghts"):
        run_deck(EngineProfile(binary="no-such-liggghts"), tmp_path, "units si\n")
    with pytest.raises(SetupError, match=r"lammps \('no-such-lmp'\) not found; .*lammps\[mpi\] wheel"):
        EngineProfile(engine="lammps", binary="no-such-lmp").check()


def test_bad_parameter_is_refused_before_running(tmp_path):
    with pytest.raises(ConfigError, match="youngs = -1"):
        PlaneSetup(youngs=-1.0)
    # 1e-4 s is 71 % of the Rayleigh time of the paper's grains (1.41e-4 s); LIGGGHTS' own check stops
    # at 20 %, and LAMMPS has none, so the set-up refuses it for both engines.
    with pytest.raises(ConfigError, match=r"dt = 0.0001 s is 71% of these grains' Rayleigh time \(0.000141 s\)"):
        PlaneSetup(dt=1e-4)
    with pytest.raises(ConfigError, match="Rayleigh time"):
        HeapSetup(youngs=1e9)  # stiffer grains need a smaller step than the default 1e-5 s
    assert PlaneSetup(dt=2e-5).rayleigh_time == pytest.approx(1.408e-4, rel=1e-3)
    with pytest.raises(ConfigError, match="needs values for: .*lx"):
        resolve_deck("plane_prepare.in", {})


@pytest.mark.parametrize("cls, field, bad, what", [
    (HeapSetup, "checkpoint_interval", "1", "a number"),  # was a TypeError from its comparison
    (HeapSetup, "freeze_depth", "18", "a number"),
    (HeapSetup, "rate", True, "a number"),
    (HeapSetup, "seed", 2.0, "an integer"),
    (PlaneSetup, "thickness", "6", "a number"),
    (PlaneSetup, "dt", None, "a number"),
])
def test_a_value_of_the_wrong_type_from_python_is_refused_by_name(cls, field, bad, what):
    with pytest.raises(ConfigError, match=f"^{field} = {bad!r} must be {what}$"):
        cls(**{field: bad})


@pytest.mark.parametrize("field, bad", [("geometry", None), ("freeze_line", 1), ("base", 2.0)])
def test_a_text_field_of_the_wrong_type_is_refused_by_its_own_check(field, bad):
    with pytest.raises(ConfigError, match=f"^{field} = {bad!r} must be one of"):
        HeapSetup(**{"geometry": "wedge", "freeze_depth": 18.0, field: bad})


@pytest.mark.liggghts
def test_campaign_records_no_failed_run(tmp_path, capsys, monkeypatch):
    # Lift the set-up's own time-step limit so that the engine's check/timestep/gran fails the run.
    monkeypatch.setattr("granflow.dem.material.MAX_RAYLEIGH_FRACTION", 1.0)
    bad = Campaign(tmp_path, (2.0,), (1,), TINY.__class__(**{**TINY.to_dict(), "dt": 1e-4}))
    rows = bad.run()
    assert rows == [] and not list((tmp_path / "results").glob("*.json"))
    error = (tmp_path / "results" / "R2-s1.error.txt").read_text()
    assert "time step" in error
    with pytest.raises(TimestepWarning):
        prepare(bad.setups["R2-s1"], tmp_path / "direct")


@pytest.mark.liggghts
def test_campaign_resumes_doing_only_the_rest(tmp_path):
    first = Campaign(tmp_path, (2.0,), (1,), TINY, precision=8.0)
    assert len(first.run(workers=1)) == 1
    done = tmp_path / "results" / "R2-s1.json"
    stamp = done.stat().st_mtime_ns
    (tmp_path / "runs" / "R2-s2").mkdir(parents=True)  # a run killed half-way: folder, no result
    again = Campaign(tmp_path, (2.0,), (1, 2), TINY, precision=8.0)
    assert [s["key"] for s in again.pending()] == ["R2-s2"]
    rows = again.run(workers=2)
    assert done.stat().st_mtime_ns == stamp
    assert [(r["R_nominal"], r["seed"]) for r in rows] == [(2.0, 1), (2.0, 2)]
    with open(tmp_path / "stop_angles.csv") as fh:
        table = list(csv.DictReader(fh))
    assert table[0]["engine_version"].startswith("LIGGGHTS") and float(table[1]["wall_time"]) > 0
    probes = json.loads(done.read_text())["probes"]
    assert not any(p["run_dir"].startswith("/") or p["end_state"].startswith("/") for p in probes)


@pytest.mark.liggghts
def test_tiny_heap_opens_refills_and_counts_what_leaves(tmp_path):
    from granflow.dem.heap import HeapSetup, heap_experiment

    setup = HeapSetup(length=16.0, width=4.0, pile_height=7.0, rate=400.0, feed_length=4.0, settle_time=0.15,
                      flow_time=0.4, dump_interval=0.05)
    result = heap_experiment(setup, tmp_path)
    # inserted at the rate asked: 400 grains/s over 0.4 s, in insertions of 2 every 0.005 s
    assert result["inserted"] == pytest.approx(400 * 0.4, rel=0.05)
    assert result["left_the_box"] > 0  # the open front lets grains out, and the run survives it
    grains = result["grains"]
    assert grains[-1] == grains[0] + result["inserted"] - result["left_the_box"] or abs(
        grains[-1] - (grains[0] + result["inserted"] - result["left_the_box"])) <= 2  # dump vs thermo step
    assert (tmp_path / "result.json").exists() and (tmp_path / "frames.dump").exists()


def test_heap_refill_beyond_the_feed_region_is_refused():
    from granflow.dem.heap import HeapSetup

    with pytest.raises(ConfigError, match="more than the refill region holds"):
        HeapSetup(rate=1e6)
