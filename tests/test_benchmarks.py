"""The benchmarks' own arithmetic, on recorded engine output and made-up rows (the benchmarks themselves
are run by hand, on an idle machine: benchmarks/)."""

import gzip
import importlib.util
import pathlib
import re

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: The log of a finished reduced heap (LIGGGHTS 3.8, one core): data/dem/heap-wedge-lengths, L = 60 d,
#: Q = 2000 grains/s, seed 1, frozen below 18 d, 8 s of flow in 32 runs of 0.25 s.
HEAP_LOG = ROOT / "tests" / "data" / "heap_wedge_L60.log.gz"


def _benchmark(name):
    """A benchmark script of benchmarks/ as a module (they are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench_heap():
    return _benchmark("bench_heap")


def test_flow_cost_counts_the_flow_runs_after_the_skipped_ones(bench_heap):
    log = gzip.decompress(HEAP_LOG.read_bytes()).decode()
    cost = bench_heap.flow_cost(log, flow_runs=32, first=1, dt=2e-5)
    # the last 31 "Loop time" lines, read here without the parser: 31 x 0.25 s of flow
    loops = [(float(t), int(n)) for t, n in re.findall(r"^Loop time of ([\d.eE+-]+) on \d+ procs for (\d+) steps",
                                                       log, re.MULTILINE)][-31:]
    steps = sum(n for _, n in loops)
    assert steps == 31 * 12500 and cost["measured_s"] == pytest.approx(7.75, rel=1e-12)
    assert cost["wall_per_simulated_s"] == pytest.approx(sum(t for t, _ in loops) / (steps * 2e-5), rel=1e-12)
    # the frozen set's sizes, one per flow run, the first left out
    frozen = [int(n) for n in re.findall(r"^GRANFLOW_FROZEN step=\d+ n=(\d+)", log, re.MULTILINE)]
    assert len(frozen) == 32
    assert cost["grains"] - cost["free"] == pytest.approx(np.mean(frozen[1:]), rel=1e-12)
    # a 60 d heap of 5 d holds about 5000 grains (the run's last thermo line: 5058)
    assert 4500 < cost["grains"] < 5100 and cost["grain_steps_per_s"] == pytest.approx(
        cost["grains"] / cost["wall_per_simulated_s"] / 2e-5, rel=1e-12)
    # LIGGGHTS' sections add up to the loop time (to its printed digits); one core still has the
    # periodic width's ghosts, about half a grain per owned one (the last run: 2627 / 5058)
    assert sum(cost["shares"].values()) == pytest.approx(1.0, abs=1e-4)
    assert cost["shares"]["pair"] > cost["shares"]["neigh"] > cost["shares"]["comm"] > 0.0
    assert cost["ghosts_per_grain"] == pytest.approx(0.52, abs=0.03)
    # more flow runs than the log holds renewals for (32), or a log cut before its flow: refused
    with pytest.raises(ValueError, match="not 33 of each"):
        bench_heap.flow_cost(log, flow_runs=33, first=1, dt=2e-5)
    with pytest.raises(ValueError, match="a cut or foreign log"):
        bench_heap.flow_cost(log[:log.index("GRANFLOW_FROZEN step=")], flow_runs=32, first=1, dt=2e-5)


def test_tables_fit_the_exponents_and_the_ratios(bench_heap):
    lengths = [45.0, 90.0, 180.0]
    shares = {"pair": 0.6, "neigh": 0.2, "comm": 0.02, "output": 0.0, "modify": 0.0, "other": 0.18}

    def row(name, L, cost, grains):
        return {"geometry": name, "L": L, "grains": grains, "free": 0.9 * grains, "wall_per_simulated_s": cost,
                "grain_steps_per_s": 1e6, "measured_s": 0.25, "skipped_s": 0.25, "shares": shares,
                "ghosts_per_grain": 0.5}

    rows = [row("wedge", L, 2.0 * L ** 1.5, 10.0 * L ** 1.2) for L in lengths]
    rows += [row("frozen", L, 1.0 * L ** 1.25, 9.0 * L ** 1.2) for L in lengths]
    text = "\n".join(bench_heap.tables(rows, ["wedge", "frozen"], lengths, 0.5, 0.125))
    assert "wedge: cost ~ L^1.50, grains ~ L^1.20, free grains ~ L^1.20" in text
    assert "frozen: cost ~ L^1.25" in text
    # every section takes the same share here, so each grows as the cost; a zero section is left out
    assert "wedge: per section, cost ~ pair L^1.50, neigh L^1.50, comm L^1.50, other L^1.50" in text
    assert "output" not in text.split("per section")[1].split("\n")[0]
    ratio = 1.0 * 90 ** 1.25 / (2.0 * 90 ** 1.5)
    assert f"L = 90 d: frozen costs {ratio:.2f} of wedge per simulated second" in text
    assert "counted after 0.25 s, in runs of 0.125 s" in text
    assert bench_heap.exponent(lengths, [3.0 * L ** 1.2 for L in lengths]) == pytest.approx(1.2, abs=1e-12)


@pytest.fixture(scope="module")
def bench_plane():
    return _benchmark("bench_plane_protocols")


def test_the_descent_that_reaches_the_precision_is_the_first_within_it_of_the_converged_angle(bench_plane):
    # The R = 4 ladder of 2026-12-20: 2 and 1 deg/s agreed within 0.25 deg, yet both stopped 1.6-1.9 deg
    # under the converged 24.79 deg; only a descent within 0.5 deg of it counts, the first such one.
    descents = [(2.0, {"theta_stop": 22.94}), (1.0, {"theta_stop": 23.19}), (0.5, {"theta_stop": 24.0}),
                (0.25, {"theta_stop": 24.4}), (0.125, {"theta_stop": 24.6})]
    assert bench_plane.reaching(24.793, descents[:2], 0.5) is None
    assert bench_plane.reaching(24.793, descents, 0.5) == 3
    assert bench_plane.reaching(24.793, descents, 0.8) == 2
    # above the converged angle counts as well (a descent cannot be told to come from below)
    assert bench_plane.reaching(24.0, [(1.0, {"theta_stop": 24.4})], 0.5) == 0
