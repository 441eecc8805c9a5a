"""Heap cost against box length: the filled box against the reduced heap, side by side in one run.

    python benchmarks/bench_heap.py                    # L = 45, 90, 180 d, reduced heap free and frozen
    python benchmarks/bench_heap.py --variants box wedge frozen   # with the filled box (~L^2: slow)
    python benchmarks/bench_heap.py --lengths 90 180 360          # past the short heaps' end effects
    python benchmarks/bench_heap.py --initial-angle 25 --bed-depth 18 --dt 2e-5   # the L = 240 d campaign's set-up
    python benchmarks/bench_heap.py --variants frozen parallel    # the wedge at 20 deg against one parallel to the surface
    python benchmarks/bench_heap.py --variants frozen sealed      # the wedge's mesh against a sealed base without it
    python benchmarks/bench_heap.py --variants sealed wide --lengths 90   # 5 d against 15 d wide (--wide-width)

For each (variant, L) the real heap deck runs with a short settle, then --flow-time of flow after the
front wall is opened. The cost is the engine's own loop time per simulated second over the flow after
--skip: the first moments after opening are the pile's front collapsing (in the L = 480 d campaign run
the first 0.25 s interval took 1.4 times the second), not what a campaign's 8 s of flow cost. The
grains are those in the box over the same part. The reduced heap runs twice, in the same --interval
runs: with every grain free (its freeze depth beyond the box: the renewals and neighbour-list
exclusions happen, of an empty set), and with the bed deeper than --freeze-depth frozen (dem/bed.py,
flow_commands; the default freezes below the bed's own depth). Its wedge lies at the set-up's
default 20 deg, below the surface, so the bed thickens uphill as (tan theta - tan 20 deg) L and the
grains grow faster than L; the variant "parallel" lays the wedge parallel to the initial surface (22 deg
by default, near the long heaps' steady angle), a bed of one depth at the start, to tell that geometry
from the engine's own cost per grain; the variant "sealed" lays the wedge's glued grains so densely that they
hold the bed without the wedge's mesh wall (dem/bed.py), which is most of the fixes' time; the variant "wide"
is the sealed one --wide-width wide (15 d by default against the set-up's 5 d) at the same refill rate per
unit width, to estimate what a width test's heap costs against the narrow one's (an estimate: the
benchmark's heap is shorter, shallower and fed at its own rate, not the campaign's). The filled box
runs its flow as one run,
so its cost includes the opening. A straight line through log(cost) against log(L) gives the exponent
(target for the reduced heap: <= 1.2; the filled box is near 2). A second table says where the counted
loop time went (the engine's own breakdown: pair, neighbour lists, communication, output, fixes) and
how many ghost grains each owned grain carries (the 5 d periodic width makes them many), to tell which
part grows faster than the grains. Run it with nothing else on the machine.
"""

import argparse
import math
import pathlib
import sys
import tempfile

import numpy as np

from granflow.dem.analysis import frozen_renewals, join_thermo
from granflow.dem.bed import FREEZE_MIN_DEPTH
from granflow.dem.engine import EngineProfile
from granflow.dem.heap import HeapSetup, run_heap
from granflow.dem.parsers import TIMING_SECTIONS, parse_thermo, parse_timing


#: A freeze depth no grain reaches: the reduced heap "free", run in the same intervals as the frozen one. [d]
UNREACHED_DEPTH = 1.0e4


def measure(geometry, length, root, flow_time, initial_angle=22.0, dt=2e-5, bed_depth=18.0, freeze_depth=0.0,
            interval=0.125, skip=0.25, name=None, wedge_angle=HeapSetup.wedge_angle, base=HeapSetup.base,
            width=HeapSetup.width):
    """Run one heap and return its cost per simulated second over the flow runs that start after `skip`.
    A width other than the set-up's default keeps its refill rate per unit width."""
    intervals = geometry == "wedge"
    setup = HeapSetup(length=length, geometry=geometry, pile_height=round(0.5 * length + 4.0, 1),
                      wedge_angle=wedge_angle, base=base, width=width,
                      rate=HeapSetup.rate * width / HeapSetup.width,
                      settle_time=0.25, relax_time=0.02, flow_time=flow_time, dump_interval=flow_time,
                      initial_angle=initial_angle, dt=dt, bed_depth=bed_depth,
                      freeze_depth=(freeze_depth or UNREACHED_DEPTH) if intervals else 0.0,
                      freeze_interval=interval if intervals else HeapSetup.freeze_interval)
    name = name or geometry
    run = run_heap(setup, root / f"{name}-L{length:g}", EngineProfile())
    first = min(setup.flow_runs - 1, math.ceil(skip / interval - 1e-9)) if intervals else 0
    return {"geometry": name, "L": length} | flow_cost(run.log, setup.flow_runs, first, setup.dt) | {
        "skipped_s": first * interval if intervals else 0.0}


def flow_cost(log, flow_runs, first, dt):
    """The cost of a heap's flow from its engine log: of its last `flow_runs` engine runs (the flow, in
    intervals), those from index `first` on. Returns the grains in the box (mean of the thermo's nflow
    over those runs), the free ones (less the frozen set's mean size, one renewal per flow run), the
    wall seconds per simulated second and grain-steps per wall second, the simulated seconds counted,
    each timing section's share of the loop time (parsers.TIMING_SECTIONS) and the ghost grains per
    owned one (NaN where the log gives none). [-, -, s/s, 1/s, s, -, -]

    Raises ValueError where the log holds fewer flow runs (or renewals) than `flow_runs`: a cut log.
    """
    loops = parse_timing(log)[-flow_runs:]
    blocks = parse_thermo(log)[-flow_runs:]
    frozen = [count for _, count in frozen_renewals(log)][-flow_runs:] or [0] * flow_runs
    if not len(loops) == len(blocks) == len(frozen) == flow_runs:
        raise ValueError(f"the log holds {len(loops)} loop lines, {len(blocks)} thermo blocks and {len(frozen)} "
                         f"frozen renewals, not {flow_runs} of each: a cut or foreign log")
    counted = loops[first:]
    seconds = sum(r["loop"] for r in counted)
    steps = sum(r["steps"] for r in counted)
    flow = join_thermo(blocks[first:])
    grains = float(np.mean(flow["nflow"]))
    free = grains - float(np.mean(frozen[first:]))
    # where the loop time went (LIGGGHTS counts its fixes in Other), and ghosts per owned grain
    shares = {k: sum(r.get(k, 0.0) for r in counted) / seconds for k in TIMING_SECTIONS}
    ghosts = [r["nghost"] / r["nlocal"] for r in counted if r.get("nlocal")]
    return {"grains": grains, "free": free,
            "wall_per_simulated_s": seconds / (steps * dt), "grain_steps_per_s": grains * steps / seconds,
            "measured_s": steps * dt, "shares": shares,
            "ghosts_per_grain": float(np.mean(ghosts)) if ghosts else math.nan}


def exponent(lengths, values):
    slope, _ = np.polyfit(np.log(lengths), np.log(values), 1)
    return float(slope)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--lengths", type=float, nargs="+", default=[45.0, 90.0, 180.0])
    parser.add_argument("--flow-time", type=float, default=0.5, help="simulated flow per run, s [%(default)s]")
    parser.add_argument("--skip", type=float, default=0.25,
                        help="reduced heap: flow after opening not counted, s [%(default)s]")
    parser.add_argument("--interval", type=float, default=0.125,
                        help="reduced heap: flow runs (and renewals of the frozen set) this long, s [%(default)s]")
    parser.add_argument("--initial-angle", type=float, default=22.0,
                        help="initial surface, deg; near the steady heap's keeps the transient short [%(default)s]")
    parser.add_argument("--dt", type=float, default=2e-5, help="time step, s [%(default)s]")
    parser.add_argument("--bed-depth", type=float, default=18.0, help="reduced heap's bed depth, d [%(default)s]")
    parser.add_argument("--freeze-depth", type=float, help="frozen run's freeze depth, d [the bed depth]")
    parser.add_argument("--wide-width", type=float, default=15.0,
                        help="the wide variant's width, d (the others are 5 d wide) [%(default)s]")
    parser.add_argument("--variants", nargs="+", choices=("box", "wedge", "frozen", "parallel", "sealed", "wide"),
                        default=["wedge", "frozen"],
                        help="the filled box, the reduced heap with every grain free, the reduced heap frozen "
                        "(its wedge at the set-up's default angle), the reduced heap frozen with its wedge "
                        "parallel to the initial surface (a bed of one depth everywhere), the reduced heap "
                        "frozen over a sealed base with no wall under the wedge, the sealed one --wide-width wide "
                        "[%(default)s]")
    parser.add_argument("--out", help="keep the run directories here")
    args = parser.parse_args()
    if not 0.0 <= args.skip < args.flow_time:
        parser.error(f"--skip {args.skip:g} must be in [0, --flow-time {args.flow_time:g})")
    if not args.wide_width > 0.0:
        parser.error(f"--wide-width {args.wide_width:g} d: a width must be positive")
    if args.freeze_depth is not None and args.freeze_depth < FREEZE_MIN_DEPTH:
        parser.error(f"--freeze-depth {args.freeze_depth:g} d: at least {FREEZE_MIN_DEPTH:g} d (leave out the "
                     f"frozen variant instead of freezing nothing)")
    root = pathlib.Path(args.out or tempfile.mkdtemp(prefix="bench-heap-"))
    freeze = args.bed_depth if args.freeze_depth is None else args.freeze_depth
    # Each variant: its geometry, and what it changes from the set-up's defaults.
    known = {"box": {"geometry": "box"}, "wedge": {"geometry": "wedge"},
             "frozen": {"geometry": "wedge", "freeze_depth": freeze},
             "parallel": {"geometry": "wedge", "freeze_depth": freeze, "wedge_angle": args.initial_angle},
             "sealed": {"geometry": "wedge", "freeze_depth": freeze, "base": "sealed"},
             "wide": {"geometry": "wedge", "freeze_depth": freeze, "base": "sealed", "width": args.wide_width}}
    rows = []
    for L in args.lengths:
        for v in args.variants:
            rows.append(measure(length=L, root=root, flow_time=args.flow_time, initial_angle=args.initial_angle,
                                dt=args.dt, bed_depth=args.bed_depth, interval=args.interval, skip=args.skip, name=v,
                                **known[v]))
            # progress on stderr as each run ends; the tables come on stdout at the end
            print(f"{v} L = {L:g} d: {rows[-1]['wall_per_simulated_s']:.1f} wall s per simulated s "
                  f"({len(rows)} of {len(args.lengths) * len(args.variants)} runs)", file=sys.stderr, flush=True)
    print("\n".join(tables(rows, args.variants, args.lengths, args.flow_time, args.interval)))


def tables(rows, variants, lengths, flow_time, interval):
    """The benchmark's printout, as lines: the cost table, the breakdown table, per variant the fitted
    exponents (cost, grains, free grains, each timing section), and per L each variant's cost against
    the first one's."""
    out = []
    skipped = max((r["skipped_s"] for r in rows), default=0.0)
    out.append(f"flow {flow_time:g} s; the reduced heap's cost counted after {skipped:g} s, in runs of "
               f"{interval:g} s; the filled box's over its whole flow")
    out.append(f"{'geometry':>8} {'L [d]':>6} {'grains':>8} {'free':>8} {'wall s / sim s':>15} {'grain-steps/s':>14}")
    for r in rows:
        out.append(f"{r['geometry']:>8} {r['L']:6.0f} {r['grains']:8.0f} {r['free']:8.0f} "
                   f"{r['wall_per_simulated_s']:15.1f} {r['grain_steps_per_s']:14.3g}")
    out.append("where the counted loop time went [% of it] (LIGGGHTS 3.8 counts its fixes in Other), and ghost "
               "grains per owned one:")
    out.append(f"{'geometry':>8} {'L [d]':>6} " + " ".join(f"{k:>7}" for k in TIMING_SECTIONS) + f" {'ghosts':>7}")
    for r in rows:
        out.append(f"{r['geometry']:>8} {r['L']:6.0f} " + " ".join(f"{100 * r['shares'][k]:7.1f}" for k in TIMING_SECTIONS)
                   + f" {r['ghosts_per_grain']:7.2f}")
    names = list(variants)
    for g in names:
        sel = [r for r in rows if r["geometry"] == g]
        if len(sel) >= 2:
            ls = [r["L"] for r in sel]
            out.append(f"{g}: cost ~ L^{exponent(ls, [r['wall_per_simulated_s'] for r in sel]):.2f}, "
                       f"grains ~ L^{exponent(ls, [r['grains'] for r in sel]):.2f}, "
                       f"free grains ~ L^{exponent(ls, [r['free'] for r in sel]):.2f}")
            parts = [(k, [r["shares"][k] * r["wall_per_simulated_s"] for r in sel]) for k in TIMING_SECTIONS]
            out.append(f"{g}: per section, cost ~ " + ", ".join(f"{k} L^{exponent(ls, v):.2f}" for k, v in parts
                                                               if all(x > 0.0 for x in v)))
    reference = names[0]  # the first variant given
    for L in lengths:
        ref = next(r for r in rows if r["geometry"] == reference and r["L"] == L)
        for g in names[1:]:
            other = next(r for r in rows if r["geometry"] == g and r["L"] == L)
            out.append(f"L = {L:g} d: {g} costs {other['wall_per_simulated_s'] / ref['wall_per_simulated_s']:.2f} of "
                       f"{reference} per simulated second")
    return out


if __name__ == "__main__":
    main()
