"""Grain-steps per second of LIGGGHTS and LAMMPS on the same plane deck, side by side in one run.

Each engine runs the plane prepare stage (settle, kick, flow) of one set-up, at each rank count asked
for; the figure of merit is (flowing grains x steps) / wall time, and the table gives the LAMMPS /
LIGGGHTS ratio at each rank count. Run on a quiet machine:

    .venv/bin/python benchmarks/bench_engines.py --ranks 1 2

Each engine is launched by its family's default launcher: LIGGGHTS by Open MPI's ``mpirun``, LAMMPS by
the wheel's own MPICH ``mpiexec``.
"""

from __future__ import annotations

import argparse
import tempfile

from granflow.dem.engine import EngineProfile
from granflow.dem.plane import PlaneSetup, prepare


def measure(engine, ranks, setup, folder):
    profile = EngineProfile(engine=engine, ranks=ranks)  # each family's own launcher (engine.ENGINES)
    info = prepare(setup, f"{folder}/{engine}-{ranks}", profile)
    steps = setup.steps(setup.settle_time) + setup.steps(setup.kick_time) + setup.steps(setup.flow_time)
    return info["n_grains"] * steps / info["wall_time"], info["engine_version"]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--thickness", type=float, default=6.0)
    parser.add_argument("--time", type=float, default=0.1, help="simulated seconds per phase (settle, kick, flow)")
    args = parser.parse_args(argv)
    setup = PlaneSetup(thickness=args.thickness, length=20.0, width=10.0, settle_time=args.time,
                       kick_time=args.time, flow_time=args.time)
    print(f"plane prepare, R = {args.thickness:g} d, 20 d x 10 d, {setup.n_grains} grains, 3 x {args.time:g} s")
    print(f"{'ranks':>5} {'LIGGGHTS grain-steps/s':>24} {'LAMMPS grain-steps/s':>22} {'LAMMPS/LIGGGHTS':>16}")
    with tempfile.TemporaryDirectory(prefix="bench-engines-") as folder:
        for ranks in args.ranks:
            rates = {engine: measure(engine, ranks, setup, folder)[0] for engine in ("liggghts", "lammps")}
            print(f"{ranks:>5} {rates['liggghts']:>24.3g} {rates['lammps']:>22.3g} "
                  f"{rates['lammps'] / rates['liggghts']:>16.2f}")


if __name__ == "__main__":
    main()
