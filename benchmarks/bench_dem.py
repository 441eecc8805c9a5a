"""DEM driver benchmarks, each measured side by side in one run.

    python benchmarks/bench_dem.py overhead   # driver vs the same deck run by hand (target: < 3 %)
    python benchmarks/bench_dem.py ranks      # 1 vs 2 MPI ranks on about 1e4 grains (parallel efficiency)
    python benchmarks/bench_dem.py protocol   # simulated time: bisection from restarts vs the paper's descent

Each part prints its numbers and a ratio; --out keeps the run directories (a temporary folder otherwise).
"""

import argparse
import dataclasses
import pathlib
import subprocess
import tempfile
import time

from granflow.dem.deck import deck_includes, resolve_deck
from granflow.dem.engine import EngineProfile, run_deck
from granflow.dem.plane import PROBE, PlaneSetup, descend, find_stop_angle, prepare


def _probe_deck(setup, restart, theta, seconds):
    """A probe deck that never ends early (ke_stop = 0): a fixed amount of work. Returns the deck, the
    shared files it includes (name -> text) and the step count."""
    variables = PROBE.variables(setup, theta=theta, restart_in=restart, dwell=seconds) | {
        "n_chunks": max(1, round(seconds / setup.check_interval)), "calm_chunks": 10**6, "ke_stop": 0.0,
    }
    name = PROBE.deck_for("liggghts")
    return resolve_deck(name, variables), deck_includes(name), setup.steps(seconds)


def _grains(setup, run_dir):
    return setup.n_grains + int((pathlib.Path(run_dir) / "base.in").read_text().count("create_atoms"))


def overhead(root, repeats):
    setup = PlaneSetup(thickness=10.0, settle_time=0.1, kick_time=0.02, flow_time=0.05)
    info = prepare(setup, root / "prepare")
    n = _grains(setup, root / "prepare")
    deck, includes, steps = _probe_deck(setup, info["restart"], 30.0, 0.3)
    profile = EngineProfile()
    driver, hand = [], []
    for i in range(repeats):
        start = time.perf_counter()
        run_deck(profile, root / f"driver-{i}", deck, files=includes)
        driver.append(time.perf_counter() - start)
        folder = root / f"hand-{i}"
        folder.mkdir()
        (folder / "in.deck").write_text(deck)
        for name, text in includes.items():
            (folder / name).write_text(text)
        start = time.perf_counter()
        subprocess.run(["liggghts", "-in", "in.deck"], cwd=folder, env=profile.environment(),
                       stdout=subprocess.DEVNULL, check=True)
        hand.append(time.perf_counter() - start)
    d, h = min(driver), min(hand)
    print(f"overhead: {n} grains x {steps} steps, best of {repeats}")
    print(f"  by hand: {n * steps / h:.3e} grain-steps/s ({h:.2f} s)")
    print(f"  driver:  {n * steps / d:.3e} grain-steps/s ({d:.2f} s)")
    print(f"  driver overhead: {100 * (d - h) / h:+.1f} %")


def ranks(root):
    setup = PlaneSetup(thickness=10.0, length=40.0, width=25.0, settle_time=0.1, kick_time=0.02, flow_time=0.02)
    info = prepare(setup, root / "prepare")
    n = _grains(setup, root / "prepare")
    deck, includes, steps = _probe_deck(setup, info["restart"], 30.0, 0.1)
    times = {}
    for r in (1, 2):
        start = time.perf_counter()
        run_deck(EngineProfile(ranks=r), root / f"ranks-{r}", deck, files=includes)
        times[r] = time.perf_counter() - start
    speedup = times[1] / times[2]
    print(f"ranks: {n} grains x {steps} steps")
    for r, t in times.items():
        print(f"  {r} rank(s): {t:.2f} s, {n * steps / t:.3e} grain-steps/s")
    print(f"  speed-up {speedup:.2f}, parallel efficiency {100 * speedup / 2:.0f} %")


def protocol(root, thickness, precision):
    setup = PlaneSetup(thickness=thickness, flow_angle=30.0)
    start = time.perf_counter()
    bis = find_stop_angle(setup, root / "bisection", low=15.0, precision=precision)
    t_bis = time.perf_counter() - start
    start = time.perf_counter()
    desc = descend(dataclasses.replace(setup), root / "descent", step=precision, low=15.0)
    t_desc = time.perf_counter() - start
    print(f"protocol: R = {thickness:g}, same precision {precision:g} deg, same flowing state")
    print(f"  bisection: theta_stop in [{bis['bracket_low']:.3f}, {bis['bracket_high']:.3f}], "
          f"{len(bis['probes'])} probes, {bis['simulated_time_probes']:.2f} s simulated, {t_bis:.0f} s wall")
    print(f"  descent:   theta_stop in [{desc['bracket_low']:.3f}, {desc['bracket_high']:.3f}], "
          f"{len(desc['probes'])} steps, {desc['simulated_time_probes']:.2f} s simulated, {t_desc:.0f} s wall")
    ratio = bis["simulated_time_probes"] / desc["simulated_time_probes"]
    print(f"  simulated time, bisection / descent: {ratio:.2f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("part", choices=("overhead", "ranks", "protocol"))
    parser.add_argument("--out", help="keep run directories here")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--R", type=float, default=6.0, help="thickness for the protocol part")
    parser.add_argument("--precision", type=float, default=0.5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(args.out or tmp) / args.part
        root.mkdir(parents=True, exist_ok=True)
        if args.part == "overhead":
            overhead(root, args.repeats)
        elif args.part == "ranks":
            ranks(root)
        else:
            protocol(root, args.R, args.precision)


if __name__ == "__main__":
    main()
