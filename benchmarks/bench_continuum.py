"""Speed of the continuum solver: cells x steps per second on one core, for each closure.

    .venv/bin/python benchmarks/bench_continuum.py                 # 1e4 cells, 2000 steps per closure
    .venv/bin/python benchmarks/bench_continuum.py --steps 100000  # the issue's 1e4 x 1e5 run

A fed heap 10^4 cells long, started steeper than theta_ero so that erosion, transport and (with the
feed's deposition) every branch of the step runs. Prints cells*steps/s and the projected time of
10^4 cells x 10^5 steps. Not a timed test.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from granflow.continuum.closures import Closure
from granflow.continuum.solver import simulate


def run(closure, cells, steps):
    dx = 0.5
    x = (np.arange(cells) + 0.5) * dx
    length = cells * dx
    h0 = np.tan(np.radians(30.0)) * (length - x) + 0.2 * np.sin(x / 7.0)
    r0 = 2.0 + np.sin(x / 11.0)
    # one step's dt is cfl dx / max speed; run long enough for `steps` steps
    probe = simulate(h0, r0, dx, 1.0, closure, inflow=1.0, saves=2)
    dt = 1.0 / max(probe.steps, 1)
    t0 = time.perf_counter()
    res = simulate(h0, r0, dx, dt * steps, closure, inflow=1.0, saves=2)
    wall = time.perf_counter() - t0
    return res.steps, wall, res.mass_error()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", type=int, default=10_000)
    p.add_argument("--steps", type=int, default=2000)
    args = p.parse_args()
    closures = {
        "two angles, linear rates": Closure(deposition="linear", deposition_rate=0.05),
        "two angles, cycles deposition": Closure(),
        "single angle (BRdG), linear": Closure(angles="single", theta_star=23.0, deposition="linear",
                                               deposition_rate=0.05),
    }
    print(f"{'closure':34s} {'steps':>8s} {'wall [s]':>9s} {'cells*steps/s':>14s} {'1e4 x 1e5 [s]':>14s} {'mass err':>9s}")
    for name, closure in closures.items():
        steps, wall, err = run(closure, args.cells, args.steps)
        rate = args.cells * steps / wall
        print(f"{name:34s} {steps:8d} {wall:9.2f} {rate:14.3g} {1e9 / rate:14.1f} {err:9.1e}")


if __name__ == "__main__":
    main()
