"""Cost of the converged stop angle against the paper's descent at the same precision, side by side.

    python benchmarks/bench_plane_protocols.py            # R = 4 on 20 d x 10 d (about 30 min of one core: run alone)
    python benchmarks/bench_plane_protocols.py --quick    # R = 2 on 6 d x 6 d, coarse: checks that it works
    python benchmarks/bench_plane_protocols.py --seed 2   # another seed of the same (its grains, its base)

Both start from the same prepared flowing state (same set-up and seed). The converged bisection
(:func:`granflow.dem.plane.converged_stop_angle`) doubles the dwell until theta_stop moves by less than
the precision. The descent (:func:`granflow.dem.plane.descend_at_rate`) is run down a ladder of rates,
each half the one before, until it stops within the precision of the converged bisection's angle: that
descent measures the same angle to the same precision (issue 11's descents at 1 and 0.25 deg/s rise
towards the converged angle as the rate falls, data/dem/issue11/descent-rate.md), and its simulated time
is the descent's cost, which leaves out the ladder above it (in the descent's favour). Two successive
rates agreeing within the precision is not enough: at R = 4 the descents at 2 and 1 deg/s differed by
0.25 deg and both stopped 1.6-1.9 deg under the converged angle (2026-12-20). A ladder that ends
before it gets there gives a lower bound on the descent's cost, so an upper bound on the ratio.
Simulated times are the probes' and the descents' own (the preparation, the same for both, is printed
apart). Target (issue 11): converged bisection <= 1/3 of the descent's simulated time, and no more than it.
"""

import argparse
import dataclasses
import pathlib
import sys
import tempfile
import time

from granflow.dem.engine import EngineProfile
from granflow.dem.errors import ConfigError
from granflow.dem.plane import PlaneSetup, converged_stop_angle, descend_at_rate

TARGET = 1.0 / 3.0


def reaching(theta, descents, precision):
    """Index of the first descent, in the ladder's order, whose stop angle lies within `precision` of
    `theta` (the converged bisection's), or None. `descents` holds (rate, result) pairs. [deg]"""
    for k, (_, d) in enumerate(descents):
        if abs(d["theta_stop"] - theta) <= precision:
            return k
    return None


def progress(line):
    """A stage's line on stderr as it ends (the table comes on stdout at the end)."""
    print(line, file=sys.stderr, flush=True)


def run(root, setup, profile, *, precision, longest_dwell, rates, low):
    start = time.perf_counter()
    conv = converged_stop_angle(setup, root / "converged", profile, low=low, precision=precision,
                                longest_dwell=longest_dwell, log=lambda line: progress(f"converged: {line}"))
    conv_wall = time.perf_counter() - start
    descents = []
    for rate in rates:
        start = time.perf_counter()
        d = descend_at_rate(setup, root / f"descent-{rate:g}", profile, rate=rate, low=low,
                            log=lambda line, rate=rate: progress(line if line.startswith("descent") else
                                                                 f"descent at {rate:g} deg/s: {line}"))
        descents.append((rate, d, time.perf_counter() - start))
        if reaching(conv["theta_stop"], [(r, x) for r, x, _ in descents], precision) is not None:
            break
    return conv, conv_wall, descents


def report(setup, precision, conv, conv_wall, descents):
    print(f"plane protocols: R = {setup.thickness:g} on {setup.length:g} d x {setup.width:g} d, seed {setup.seed}, "
          f"precision {precision:g} deg, dt {setup.dt:g} s, engine {conv['engine_version']}")
    print(f"  preparation (each protocol, not counted): {conv['simulated_time_prepare']:.2f} s simulated")
    print(f"  {'protocol':<28} {'theta_stop':>10} {'bracket':>17} {'simulated s':>12} {'wall s':>8}")
    passes = ", ".join(f"{p['dwell']:g} s: {p['theta_stop']:.2f}" for p in conv["passes"])
    print(f"  {'converged bisection':<28} {conv['theta_stop']:10.3f} "
          f"[{conv['bracket_low']:6.2f}, {conv['bracket_high']:6.2f}] {conv['simulated_time_probes']:12.2f} "
          f"{conv_wall:8.0f}   ({len(conv['probes'])} probes; {passes}; converged {conv['converged']}, "
          f"systematic {conv['systematic_error'] if conv['systematic_error'] is None else round(conv['systematic_error'], 3)})")
    for rate, d, wall in descents:
        print(f"  {f'descent at {rate:g} deg/s':<28} {d['theta_stop']:10.3f} "
              f"[{d['bracket_low']:6.2f}, {d['bracket_high']:6.2f}] {d['simulated_time_probes']:12.2f} {wall:8.0f}"
              f"   ({d['theta_stop'] - conv['theta_stop']:+.2f} deg from the converged bisection)")
    k = reaching(conv["theta_stop"], [(r, d) for r, d, _ in descents], precision)
    cost = conv["simulated_time_probes"]
    if k is None:
        rate, d, _ = descents[-1]
        print(f"  no descent down to {rate:g} deg/s stopped within {precision:g} deg of the converged bisection: "
              f"simulated time, converged bisection / descent < {cost / d['simulated_time_probes']:.2f} "
              "(add slower rates)")
        return
    rate, d, _ = descents[k]
    ratio = cost / d["simulated_time_probes"]
    print(f"  descent reaching {precision:g} deg of the converged angle: {rate:g} deg/s")
    print(f"  simulated time, converged bisection / descent: {ratio:.2f} (target <= {TARGET:.2f}: "
          f"{'met' if ratio <= TARGET else 'NOT met'}; no more than the descent: {'yes' if ratio <= 1.0 else 'NO'})")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny and coarse: R = 2, 6 d x 6 d, precision 4 deg")
    parser.add_argument("--R", type=float, default=4.0)
    parser.add_argument("--precision", type=float, default=0.5, help="deg")
    parser.add_argument("--longest-dwell", type=float, default=4.0, help="s")
    parser.add_argument("--rates", type=float, nargs="+", default=[2.0, 1.0, 0.5, 0.25, 0.125],
                        help="descent rates tried in order, deg/s")
    parser.add_argument("--dt", type=float, default=2e-5,
                        help="time step, s (issue 11's campaigns ran 2e-5) [%(default)s]")
    parser.add_argument("--seed", type=int, default=1, help="the layer's and the base's seed [%(default)s]")
    parser.add_argument("--engine", default="liggghts")
    parser.add_argument("--out", help="keep run directories here")
    args = parser.parse_args()
    try:
        setup = PlaneSetup(thickness=args.R, dt=args.dt, seed=args.seed)
    except ConfigError as exc:
        parser.error(str(exc))
    options = {"precision": args.precision, "longest_dwell": args.longest_dwell, "rates": args.rates, "low": 15.0}
    if args.quick:
        setup = dataclasses.replace(setup, thickness=2.0, length=6.0, width=6.0, settle_time=0.1, kick_time=0.03,
                                    flow_time=0.05, dwell=0.25, max_dwell=0.5)
        options = {"precision": 4.0, "longest_dwell": 0.5, "rates": [40.0, 20.0, 10.0], "low": 10.0}
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(args.out or tmp) / "plane-protocols"
        root.mkdir(parents=True, exist_ok=True)
        conv, conv_wall, descents = run(root, setup, EngineProfile(engine=args.engine), **options)
        report(setup, options["precision"], conv, conv_wall, descents)


if __name__ == "__main__":
    main()
