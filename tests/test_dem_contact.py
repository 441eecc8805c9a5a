"""Contact-level checks of the grain model, the same test body run on each DEM engine.

Three one- or two-grain runs, each a fraction of a second of engine time: a head-on collision (the
restitution coefficient), a grain at rest on the floor (the Hertz overlap under its weight), and a grain
rolling on the floor (the deceleration the rolling-resistance torque mu_r R F_n gives). Each engine runs
its own shipped material deck (LIGGGHTS: decks/material.in; LAMMPS: decks/lammps/material.in with the
mapped parameters of granflow.dem.lammps), so these tests check the decks and the mapping, not a copy.

In CI (CI set) a missing engine fails these tests; elsewhere they are skipped.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
from importlib import resources

import numpy as np
import pytest

from granflow.dem import lammps
from granflow.dem.material import GrainMaterial
from granflow.dem.parsers import parse_thermo

MATERIAL = GrainMaterial()
MASS = MATERIAL.density * math.pi / 6.0 * MATERIAL.diameter**3
RADIUS = 0.5 * MATERIAL.diameter

# The lines each engine's decks start with (LIGGGHTS 3.8 and LAMMPS name the same settings differently).
_HEADERS = {
    "liggghts": "atom_style granular\natom_modify map array\nnewton off\ncommunicate single vel yes\nunits si\n",
    "lammps": "include header.in\n",
}
_DECK_FILES = {"liggghts": ("material.in",), "lammps": ("header.in", "material.in")}
_DECK_DIRS = {"liggghts": "decks", "lammps": lammps.DECK_DIR}


def _binary(engine):
    return "liggghts" if engine == "liggghts" else lammps.default_binary()


ENGINES = [
    pytest.param("liggghts", marks=pytest.mark.liggghts),
    pytest.param("lammps", marks=pytest.mark.lammps),
]


@pytest.fixture
def engine_binary(request):
    engine = request.param
    path = shutil.which(_binary(engine))
    if path is None:
        message = f"DEM engine {engine} is not installed (bash scripts/setup.sh installs it)"
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but {message}")
        pytest.skip(message)
    return engine, path


def _variables(engine):
    return MATERIAL.variables()


def run_contact(engine, binary, body, tmp_path, box=10.0, gravity=False):
    """Run `body` (commands after the material deck) on `engine` in tmp_path; returns the thermo blocks.

    The box is `box` grain diameters on a side, periodic in x and y, the floor wall at z = 0.
    """
    d = MATERIAL.diameter
    folder = resources.files("granflow.dem").joinpath(*_DECK_DIRS[engine].split("/"))
    for name in _DECK_FILES[engine]:
        (tmp_path / name).write_text(folder.joinpath(name).read_text())
    lines = [f"variable {k} index {v:.10g}" if isinstance(v, float) else f"variable {k} index {v}"
             for k, v in _variables(engine).items()]
    lines += [_HEADERS[engine], "boundary p p f",
              f"region box block 0 {box * d:.6g} 0 {box * d:.6g} 0 {box * d:.6g} units box",
              "create_box 2 box", "include material.in"]
    if gravity:
        lines.append("fix grav all gravity ${gravity} vector 0.0 0.0 -1.0")
    (tmp_path / "in.deck").write_text("\n".join(lines) + "\n" + body)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    done = subprocess.run([binary, "-in", "in.deck", "-log", "log.txt"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120, check=False)
    log = (tmp_path / "log.txt").read_text(errors="replace") if (tmp_path / "log.txt").exists() else ""
    assert done.returncode == 0 and "Loop time of" in log, f"{engine} run failed:\n{done.stdout[-2000:]}"
    # LIGGGHTS names a thermo column by the bare variable or compute name, LAMMPS keeps the v_ or c_ prefix.
    return [{name.removeprefix("v_").removeprefix("c_"): column for name, column in block.items()} for block in parse_thermo(log)]


def _grain(x, y, z):
    return (f"create_atoms 1 single {x:.9e} {y:.9e} {z:.9e} units box\n")


_GRAINS = "set type 1 diameter ${d}\nset type 1 density ${density}\ngroup flow type 1\nfix integr flow nve/sphere\n"


@pytest.mark.parametrize("engine_binary", ENGINES, indirect=True)
def test_head_on_collision_restitution(engine_binary, tmp_path):
    """Two grains meeting head-on at 0.1 m/s part at e times that speed; e = 0.5 within 2 % (the issue's bound)."""
    engine, binary = engine_binary
    d, speed = MATERIAL.diameter, 0.05
    body = (_grain(4.4 * d, 5 * d, 5 * d) + _grain(5.6 * d, 5 * d, 5 * d) + _GRAINS
            + "group a id 1\ngroup b id 2\n"
            + f"velocity a set {speed} 0 0 units box\nvelocity b set {-speed} 0 0 units box\n"
            + "variable vrel equal vx[2]-vx[1]\nthermo_style custom step v_vrel\nthermo 100\nrun 2000\n")
    thermo = run_contact(engine, binary, body, tmp_path)[-1]
    assert thermo["vrel"][0] == pytest.approx(-2 * speed)
    restitution = thermo["vrel"][-1] / (2 * speed)
    assert thermo["vrel"][-1] == thermo["vrel"][-2], "the grains must have parted by the end"
    assert restitution == pytest.approx(MATERIAL.restitution, rel=0.02)


@pytest.mark.parametrize("engine_binary", ENGINES, indirect=True)
def test_grain_at_rest_on_floor_hertz_overlap(engine_binary, tmp_path):
    """A grain dropped from 0.02 d onto the floor comes to rest with the Hertz overlap under its weight.

    Expected overlap (3 m g / (4 E* sqrt(R)))^(2/3), E* = E / (2 (1 - nu^2)) (the wall has the grains'
    material): 7.8e-7 m. Tolerance 1 % (the residual bounce after 0.1 s at e = 0.5 is far smaller).
    """
    engine, binary = engine_binary
    body = (_grain(5e-3, 5e-3, RADIUS + 0.02 * MATERIAL.diameter) + _GRAINS
            + "variable z1 equal z[1]\nvariable vz1 equal vz[1]\n"
            + "thermo_style custom step v_z1 v_vz1\nthermo 500\nrun 10000\n")
    thermo = run_contact(engine, binary, body, tmp_path, gravity=True)[-1]
    expected = lammps.hertz_overlap(MASS * MATERIAL.gravity, RADIUS, MATERIAL.youngs, MATERIAL.poisson)
    overlap = RADIUS - thermo["z1"][-1]
    assert abs(thermo["vz1"][-1]) < 1e-5  # at rest: [m/s]
    assert overlap == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("engine_binary", ENGINES, indirect=True)
def test_rolling_grain_deceleration(engine_binary, tmp_path):
    """A grain launched sliding at 0.1 m/s rolls after a few ms, then slows at a = (5/7) mu_r g.

    The rolling torque is at its limit mu_r F_n R while the grain rolls (F_n = m g), so
    (m + I/R^2) a = mu_r m g with I = (2/5) m R^2: a = 0.0701 m/s^2 for mu_r = 0.01. The deceleration is
    a least-squares slope of v_x over 0.1..0.4 s; tolerance 3 % (the slope's own scatter is far smaller;
    the margin covers the normal force's oscillation about m g at the start).
    """
    engine, binary = engine_binary
    overlap = lammps.hertz_overlap(MASS * MATERIAL.gravity, RADIUS, MATERIAL.youngs, MATERIAL.poisson)
    body = (_grain(2e-3, 5e-3, RADIUS - overlap) + _GRAINS + "velocity flow set 0.1 0 0 units box\n"
            + "compute spin all property/atom omegay\ncompute wy1 flow reduce sum c_spin\nvariable vx1 equal vx[1]\n"
            + "thermo_style custom step v_vx1 c_wy1\nthermo 500\nrun 40000\n")
    thermo = run_contact(engine, binary, body, tmp_path, box=60.0, gravity=True)[-1]
    t = thermo["Step"] * MATERIAL.dt
    window = (t >= 0.1) & (t <= 0.4)
    vx, wy = thermo["vx1"][window], thermo["wy1"][window]
    np.testing.assert_allclose(wy * RADIUS, vx, rtol=1e-3)  # rolling, not sliding
    slope = np.polyfit(t[window], vx, 1)[0]
    assert -slope == pytest.approx(lammps.rolling_deceleration(MATERIAL.rolling, MATERIAL.gravity), rel=0.03)


@pytest.mark.parametrize("engine_binary", [ENGINES[1]], indirect=True)
def test_lammps_deck_derives_the_mapped_parameters(engine_binary, tmp_path):
    """The LAMMPS material deck computes x_gamma_t and k_roll itself; they equal granflow.dem.lammps's."""
    engine, binary = engine_binary
    body = _grain(5e-3, 5e-3, 5e-3) + _GRAINS + (
        'print "MAPPED xgammat=${xgammat} k_roll=${k_roll} gamma_roll=${gamma_roll}"\n'
        "thermo_style custom step\nrun 0\n")
    run_contact(engine, binary, body, tmp_path)
    line = next(l for l in (tmp_path / "log.txt").read_text().splitlines() if l.startswith("MAPPED"))
    printed = {k: float(v) for k, v in (word.split("=") for word in line.split()[1:])}
    expected = lammps.contact_variables(MATERIAL)
    assert printed == pytest.approx(expected, rel=1e-6)
