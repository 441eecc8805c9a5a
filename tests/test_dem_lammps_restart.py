"""Contact histories survive the LAMMPS restarts between plane probes.

Each probe restarts from the state another run wrote. The tangential springs (Mindlin) and the rolling
springs (sds) are contact histories; if a restart dropped them, a layer at rest on the incline would
lose the static friction that holds it and move until the springs are stretched again. In LAMMPS the
pair's histories (fix NEIGH_HISTORY) and the `floor` wall's (fix wall/gran, restored because the
probe deck re-creates it under the same ID) are in the restart file, and `pair_style granular`
issued again after `read_restart` keeps the pair (it only resets its settings).

Measured on a stopped R = 2 layer at 15 deg (KE/grain 5e-13 m g d when written): restarted with the
shipped probe deck it stays below 1e-12; the same state through write_data/read_data (which keep no
histories) jumps to 2e-5 m g d within 50 steps, and with the floor wall under another ID (wall
histories lost, pair kept) to 1e-7. The test's threshold 1e-10 lies between.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from granflow.dem.deck import deck_includes
from granflow.dem.engine import ENGINES, EngineProfile, run_deck
from granflow.dem.plane import PROBE, PlaneSetup, prepare, probe

pytestmark = pytest.mark.lammps

#: A resting layer restarted with its histories stays below this kinetic energy per grain. [m g d]
AT_REST = 1e-10


@pytest.fixture(scope="module")
def stopped_layer(tmp_path_factory):
    if shutil.which(ENGINES["lammps"].binary) is None:
        pytest.skip("LAMMPS (the lammps[mpi] wheel) is not installed")
    folder = tmp_path_factory.mktemp("restart")
    setup = PlaneSetup(thickness=2.0, length=6.0, width=4.0, dwell=0.3, max_dwell=0.6, seed=1,
                       settle_time=0.15, kick_time=0.05, flow_time=0.1)
    profile = EngineProfile(engine="lammps", timeout=120)
    prep = prepare(setup, folder / "prepare", profile)
    first = probe(setup, folder / "probe", 15.0, prep["restart"], profile)
    assert first.stopped and first.ke_final < AT_REST
    return setup, profile, first, folder


def _max_ke(run):
    return max(float(np.max(block["kpg"])) for block in run.thermo)


def test_a_layer_at_rest_stays_at_rest_across_a_restart(stopped_layer):
    setup, profile, first, folder = stopped_layer
    again = PROBE.execute(setup, folder / "again", profile, theta=15.0, restart_in=first.end_state,
                          restart_out="end.restart", dwell=0.1, part=1)
    assert _max_ke(again) < AT_REST


def test_the_check_sees_lost_histories(stopped_layer):
    """Control: the same state read from a data file (no contact histories) is set moving."""
    setup, profile, first, folder = stopped_layer
    variables = PROBE.variables(setup, theta=15.0, restart_in=first.end_state, dwell=0.1)
    from granflow.dem.deck import resolve_deck

    deck = resolve_deck(PROBE.deck, variables, PROBE.title, "lammps")
    restart_line = next(line for line in deck.splitlines() if line.startswith("read_restart"))
    deck = deck.replace(restart_line, "\n".join([
        restart_line, "write_data state.data", "clear", "include header.in", "boundary p p m",
        "processors * * 1", "read_data state.data", "group flow type 1"]))
    run = run_deck(profile, folder / "no-history", deck, files=deck_includes(PROBE.deck, "lammps"))
    assert _max_ke(run) > 1e3 * AT_REST
