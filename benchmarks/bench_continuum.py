"""Speed of the continuum solver: cells x steps per second on one core, numpy reference and compiled path side by side.

    .venv/bin/python benchmarks/bench_continuum.py                    # 1e4 cells: 2000 steps each path, then 1e5 compiled
    .venv/bin/python benchmarks/bench_continuum.py --long-steps 0     # skip the 1e4 x 1e5 runs

For each closure, a heap 10^4 cells long is run for the same ``--steps`` steps by the numpy reference
(``method="numpy"``) and by the compiled kernel (``method="numba"``) in this one process, so that the
ratio holds whatever else loads the machine; the two results are compared cell by cell. Then the
compiled path runs the issue's 10^4 cells x 10^5 steps (``--long-steps``, exactly that many: the
run is stopped by ``max_steps``) and its wall time is printed. Speeds are given per wall second and per CPU second of this process (``time.process_time``:
the one-core speed when other jobs share the core); the load average is printed with them.

Set-ups: "eroding": started at 30 deg with R ~ 2 d, steeper than theta_ero(R) (erosion, transport);
"depositing": started at 18 deg with R = 2 d, below theta_sed everywhere (the cycles law's deposition
rate, with its logarithms, is evaluated in every cell that still rolls: the compiled path's worst case).
The compilation (first call in a fresh environment, cached on disk) is done before timing. Not a timed test.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from granflow.continuum.closures import Closure
from granflow.continuum.solver import simulate


def initial_state(cells, angle, dx=0.5):
    x = (np.arange(cells) + 0.5) * dx
    length = cells * dx
    if angle == "eroding":
        return np.tan(np.radians(30.0)) * (length - x) + 0.2 * np.sin(x / 7.0), 2.0 + np.sin(x / 11.0), dx
    return np.tan(np.radians(18.0)) * (length - x), np.full(cells, 2.0), dx


def span(closure, state, steps):
    """t_end over which this set-up takes about ``steps`` steps (dt shrinks as R grows), found on the compiled path."""
    h0, r0, dx = state
    t_end = 1.0
    for _ in range(8):
        taken = simulate(h0, r0, dx, t_end, closure, inflow=1.0, saves=2, method="numba").steps
        if abs(taken - steps) <= 0.02 * steps:
            break
        t_end *= (steps / max(taken, 1)) ** 0.7  # damped: the step count grows faster than t_end
    return t_end


def timed(closure, state, t_end, method):
    h0, r0, dx = state
    simulate(h0, r0, dx, 1e-3, closure, inflow=1.0, saves=2, method=method)  # compiled before timing
    wall0, cpu0 = time.perf_counter(), time.process_time()
    res = simulate(h0, r0, dx, t_end, closure, inflow=1.0, saves=2, method=method)
    return res, time.perf_counter() - wall0, time.process_time() - cpu0


def timed_steps(closure, state, steps):
    """Wall and CPU time of exactly ``steps`` compiled steps: run towards a far t_end, stopped by max_steps."""
    h0, r0, dx = state
    wall0, cpu0 = time.perf_counter(), time.process_time()
    try:
        simulate(h0, r0, dx, 1e12, closure, inflow=1.0, saves=2, method="numba", max_steps=steps)
    except ValueError as stop:
        if "max_steps" not in str(stop):
            raise
    else:
        raise RuntimeError("the long run reached t_end before max_steps")
    return time.perf_counter() - wall0, time.process_time() - cpu0


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", type=int, default=10_000)
    p.add_argument("--steps", type=int, default=2000, help="steps of the side-by-side runs")
    p.add_argument("--long-steps", type=int, default=100_000, help="steps of the compiled path's long run (0: none)")
    args = p.parse_args()
    cases = {
        "two angles, linear, eroding": (Closure(deposition="linear", deposition_rate=0.05), "eroding"),
        "two angles, cycles, eroding": (Closure(), "eroding"),
        "two angles, cycles, depositing": (Closure(), "depositing"),
        "single angle (BRdG), eroding": (Closure(angles="single", theta_star=23.0, deposition="linear",
                                                  deposition_rate=0.05), "eroding"),
    }
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} "
          f"on {os.cpu_count()} cores; {args.cells} cells")
    print(f"{'closure':32s} {'path':6s} {'steps':>7s} {'wall [s]':>9s} {'cell*step/s':>12s} "
          f"{'per CPU s':>10s} {'speed-up':>9s} {'max |diff|':>10s} {'mass err':>9s}")
    long_runs = []
    for name, (closure, angle) in cases.items():
        state = initial_state(args.cells, angle)
        t_end = span(closure, state, args.steps)
        rows = {method: timed(closure, state, t_end, method) for method in ("numpy", "numba")}
        ref, fast = rows["numpy"][0], rows["numba"][0]
        diff = max(float(np.max(np.abs(ref.h - fast.h))), float(np.max(np.abs(ref.R - fast.R))))
        cpu_rates = {}
        for method, (res, wall, cpu) in rows.items():
            work = args.cells * res.steps
            cpu_rates[method] = work / cpu
            gain = f"{cpu_rates[method] / cpu_rates['numpy']:8.1f}x" if method == "numba" else ""
            shown = f"{diff:10.1e}" if method == "numba" else ""
            print(f"{name:32s} {method:6s} {res.steps:7d} {wall:9.2f} {work / wall:12.3g} {work / cpu:10.3g} "
                  f"{gain:>9s} {shown:>10s} {res.mass_error():9.1e}")
        if args.long_steps:
            long_runs.append((name, *timed_steps(closure, state, args.long_steps)))
    if long_runs:
        print(f"\ncompiled path, {args.cells} cells x {args.long_steps} steps "
              f"(load average {os.getloadavg()[0]:.2f}):")
        print(f"{'closure':32s} {'steps':>7s} {'wall [s]':>9s} {'CPU [s]':>8s} {'cell*step/s':>12s} {'per CPU s':>10s} "
              f"{'1e9 wall [s]':>12s} {'1e9 CPU [s]':>11s}")
        for name, wall, cpu in long_runs:
            work = args.cells * args.long_steps
            print(f"{name:32s} {args.long_steps:7d} {wall:9.2f} {cpu:8.2f} {work / wall:12.3g} {work / cpu:10.3g} "
                  f"{1e9 * wall / work:12.1f} {1e9 * cpu / work:11.1f}")


if __name__ == "__main__":
    main()
