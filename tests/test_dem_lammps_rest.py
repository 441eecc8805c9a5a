""""Stopped" means the same on both engines: a layer at rest decays far below ke_stop on each.

A probe calls a layer stopped when its kinetic energy per grain, translational plus rotational (thermo
column kpg: `compute ke` and `compute erotate/sphere` over the flowing grains, in m g d, on both
engines), stays below ke_stop (default 1e-4) for calm_checks checks. The numbers below were measured
with the translational part alone, before the rotational part was added.
That is one criterion for both engines only if neither keeps a resting layer near ke_stop (an
undamped rolling spring, LAMMPS's ``rolling sds`` with gamma_roll = 0 as LIGGGHTS epsd2, could rock
grains for ever). Measured: R = 2, 6 d x 4 d at 15 deg, KE/grain 5e-13 (LAMMPS) after 0.22 s; R = 6 at
15 and 21 deg, below 4e-11 on both after 1 s; R = 2, 20 d x 10 d at 22 deg, below 1e-17 on both
after 0.6 s. The test asks for a thousand times below ke_stop after 0.3 s at 15 deg, on each engine
(measured there: LIGGGHTS 8.5e-18, LAMMPS 6.8e-19).
"""

from __future__ import annotations

import os
import shutil

import pytest

from granflow.dem.engine import ENGINES, EngineProfile
from granflow.dem.plane import PlaneSetup, prepare, probe

KE_STOP = PlaneSetup.ke_stop


@pytest.mark.parametrize("engine", [pytest.param("liggghts", marks=pytest.mark.liggghts),
                                    pytest.param("lammps", marks=pytest.mark.lammps)])
def test_a_stopped_layer_rests_far_below_ke_stop(engine, tmp_path):
    if shutil.which(ENGINES[engine].binary) is None:
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but {engine} is not installed")
        pytest.skip(f"{engine} is not installed")
    # ke_stop far below any floor: the probe runs its whole dwell instead of ending once calm.
    setup = PlaneSetup(thickness=2.0, length=6.0, width=4.0, dwell=0.3, max_dwell=0.3, seed=1,
                       settle_time=0.15, kick_time=0.05, flow_time=0.1, ke_stop=1e-20)
    profile = EngineProfile(engine=engine, timeout=120)
    prep = prepare(setup, tmp_path / "prepare", profile)
    rest = probe(setup, tmp_path / "probe", 15.0, prep["restart"], profile)
    assert rest.simulated_time == pytest.approx(0.3)
    assert rest.ke_final < 1e-3 * KE_STOP
