"""Heap cost against box length: the filled box against the reduced heap, side by side in one run.

    python benchmarks/bench_heap.py                    # L = 45, 90, 180 d, both geometries (~30 min, 1 core)
    python benchmarks/bench_heap.py --lengths 45 90    # a quicker look
    python benchmarks/bench_heap.py --initial-angle 28 # the reduced heap overfilled as the equivalence runs
    python benchmarks/bench_heap.py --bed-depth 18 --dt 2e-5   # the set-up of the L >= 120 d campaigns
    python benchmarks/bench_heap.py --variants wedge frozen    # freezing alone (no filled box: minutes)

For each (geometry, L) the real heap deck runs with a short settle and a short flow after the front
wall is opened; the engine's own loop time of that flow run, per simulated second, is the cost; the
grains are those in the box during it. A straight line through log(cost) against log(L) gives the
exponent (target for the reduced heap: <= 1.2; the filled box is near 2). The reduced heap runs twice:
with every grain free, and with the bed deeper than --freeze-depth frozen (dem/bed.py, flow_commands;
the default freezes below the bed's own depth, so the bed is that deep everywhere), its flow in two
intervals (one renewal of the frozen set, as a campaign's runs renew it every 0.25 s). The pile is not at its
steady state after so short a flow, but the grain count and the packing are those of the runs, and
the cost per grain-step does not depend on the rest. Run it with nothing else on the machine.
"""

import argparse
import math
import pathlib
import re
import tempfile

import numpy as np

from granflow.dem.analysis import frozen_renewals, join_thermo
from granflow.dem.engine import EngineProfile
from granflow.dem.heap import HeapSetup, run_heap
from granflow.dem.parsers import parse_thermo

_LOOP = re.compile(r"Loop time of ([\d.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms")


def measure(geometry, length, root, flow_time, initial_angle=25.0, dt=1e-5, bed_depth=14.0, freeze_depth=0.0):
    setup = HeapSetup(length=length, geometry=geometry, pile_height=round(0.5 * length + 4.0, 1),
                      settle_time=0.25, relax_time=0.02, flow_time=flow_time, dump_interval=flow_time,
                      initial_angle=initial_angle, dt=dt, bed_depth=bed_depth, freeze_depth=freeze_depth,
                      freeze_interval=flow_time / 2 if freeze_depth else HeapSetup.freeze_interval)
    name = "frozen" if freeze_depth else geometry
    run = run_heap(setup, root / f"{name}-L{length:g}", EngineProfile())
    loops = _LOOP.findall(run.log)[-setup.flow_runs:]
    seconds = sum(float(s) for s, _, _ in loops)
    steps = sum(int(n) for _, n, _ in loops)
    flow = join_thermo(parse_thermo(run.log)[-setup.flow_runs:])
    grains = float(np.mean(flow["nflow"]))
    frozen = [n for _, n in frozen_renewals(run.log)]
    cost = seconds / (steps * setup.dt)
    return {"geometry": name, "L": length, "grains": grains, "free": grains - (np.mean(frozen) if frozen else 0.0),
            "wall_per_simulated_s": cost, "grain_steps_per_s": grains * steps / seconds}


def exponent(lengths, values):
    slope, _ = np.polyfit(np.log(lengths), np.log(values), 1)
    return float(slope)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--lengths", type=float, nargs="+", default=[45.0, 90.0, 180.0])
    parser.add_argument("--flow-time", type=float, default=0.1, help="simulated flow per run, s [%(default)s]")
    parser.add_argument("--initial-angle", type=float, default=25.0,
                        help="reduced heap's initial surface, deg; the box-length campaign's [%(default)s]")
    parser.add_argument("--dt", type=float, default=1e-5, help="time step, s [%(default)s]")
    parser.add_argument("--bed-depth", type=float, default=14.0, help="reduced heap's bed depth, d [%(default)s]")
    parser.add_argument("--freeze-depth", type=float, help="frozen run's freeze depth, d [the bed depth]; 0: no "
                        "frozen run")
    parser.add_argument("--variants", nargs="+", choices=("box", "wedge", "frozen"), default=["box", "wedge", "frozen"],
                        help="what to run: the filled box, the reduced heap, the reduced heap frozen [all three]")
    parser.add_argument("--out", help="keep the run directories here")
    args = parser.parse_args()
    root = pathlib.Path(args.out or tempfile.mkdtemp(prefix="bench-heap-"))
    freeze = args.bed_depth if args.freeze_depth is None else args.freeze_depth
    known = {"box": ("box", 0.0), "wedge": ("wedge", 0.0), "frozen": ("wedge", freeze)}
    variants = [known[v] for v in args.variants if v != "frozen" or freeze]
    rows = [measure(g, L, root, args.flow_time, args.initial_angle, args.dt, args.bed_depth, f)
            for L in args.lengths for g, f in variants]
    print(f"{'geometry':>8} {'L [d]':>6} {'grains':>8} {'free':>8} {'wall s / sim s':>15} {'grain-steps/s':>14}")
    for r in rows:
        print(f"{r['geometry']:>8} {r['L']:6.0f} {r['grains']:8.0f} {r['free']:8.0f} {r['wall_per_simulated_s']:15.1f} "
              f"{r['grain_steps_per_s']:14.3g}")
    names = [r["geometry"] for r in rows[:len(variants)]]
    for g in names:
        sel = [r for r in rows if r["geometry"] == g]
        if len(sel) >= 2:
            ls = [r["L"] for r in sel]
            print(f"{g}: cost ~ L^{exponent(ls, [r['wall_per_simulated_s'] for r in sel]):.2f}, "
                  f"grains ~ L^{exponent(ls, [r['grains'] for r in sel]):.2f}, "
                  f"free grains ~ L^{exponent(ls, [r['free'] for r in sel]):.2f}")
    reference = names[0]  # the box where it ran, else the unfrozen reduced heap
    for L in args.lengths:
        ref = next(r for r in rows if r["geometry"] == reference and r["L"] == L)
        for g in names[1:]:
            other = next(r for r in rows if r["geometry"] == g and r["L"] == L)
            print(f"L = {L:g} d: {g} costs {other['wall_per_simulated_s'] / ref['wall_per_simulated_s']:.2f} of "
                  f"{reference} per simulated second")


if __name__ == "__main__":
    main()
