"""Closed-form critical angles against a per-point bracketed root finder, side by side in one run.

    python benchmarks/bench_angles.py [--n 1000000] [--loop-n 20000]

Prints (1) the speed-up of the closed form over a brentq loop on the same thicknesses, and (2) pairs
(theta_sed, theta_ero) per second on one core. Targets (issue 2): >= 100x and >= 3e6 pairs/s.
By default the loop runs on all --n points (about 25 s for 1e6); --loop-n times it on fewer and
scales per point, for a quick look.
"""

import argparse
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from granflow import DEFAULT_PARAMETERS, critical_angles  # noqa: E402


def root_loop(thicknesses, p):
    """Per-point brentq on Eqs. (6) and (7) in their original variables, with scalar math."""
    mu, a, xi = p.mu_eff, p.a, p.xi
    s = math.radians(p.phi_sol)
    ell = xi ** (1 / p.D)
    lo, hi = math.atan(mu) + 1e-12, math.atan(mu) + s

    def gain(t, r):
        return 2 * r * (math.sin(t) - mu * math.cos(t)) * math.sin(s)

    def barrier(t, r):
        return r * (math.sqrt(1 + mu * mu) - math.cos(s - t) + mu * math.sin(s - t))

    out = np.empty((len(thicknesses), 2))
    for i, r in enumerate(thicknesses):
        nf = xi * (1 - math.exp(-r / ell))
        kappa = (nf - a) / a
        out[i, 0] = brentq(lambda t: kappa * gain(t, r) - barrier(t, r), lo, hi, xtol=1e-12)
        out[i, 1] = brentq(lambda t: nf / xi * gain(t, r) - barrier(t, r + 1), lo, hi, xtol=1e-12)
    return np.degrees(out)


def best_of(repeats, func, *args):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = func(*args)
        times.append(time.perf_counter() - start)
    return min(times), result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000)
    parser.add_argument("--loop-n", type=int, default=None, help="points for the loop [all of --n]")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    r = rng.uniform(1.0, 100.0, args.n)  # all above the minimum thickness, so every root exists
    p = DEFAULT_PARAMETERS

    t_closed, (sed, ero) = best_of(5, critical_angles, r, p)
    args.loop_n = args.n if args.loop_n is None else args.loop_n
    sub = r[: args.loop_n]
    t_loop, reference = best_of(1, root_loop, sub, p)
    err = max(np.abs(sed[: args.loop_n] - reference[:, 0]).max(), np.abs(ero[: args.loop_n] - reference[:, 1]).max())
    loop_per_point = t_loop / len(sub)
    closed_per_point = t_closed / args.n

    print(f"thicknesses: {args.n} (loop timed on {len(sub)})")
    print(f"closed form: {t_closed:.4f} s for {args.n} pairs -> {args.n / t_closed:.3e} pairs/s on one core")
    print(f"brentq loop: {loop_per_point * 1e6:.1f} us per pair -> {loop_per_point * args.n:.1f} s for {args.n}")
    print(f"speed-up (closed form / root-finder loop): {loop_per_point / closed_per_point:.0f}x")
    print(f"max |closed - brentq| = {err:.2e} deg")


if __name__ == "__main__":
    main()
