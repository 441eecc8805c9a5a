"""Each engine family is launched by the MPI its binary links, whatever PATH says.

The `lammps[mpi]` wheel installs MPICH's `mpirun`/`mpiexec` into the virtual environment's bin, which
shadows Debian's Open MPI `mpirun` (the one LIGGGHTS links) once the environment is activated; Open
MPI's `mpirun` starting the wheel's `lmp` runs N one-rank copies instead of one N-rank run. So each
family resolves its own launcher to an absolute path (granflow.dem.engine.ENGINES[...].launcher).
The real-launcher checks run the launchers (and, marked, the engines) on this machine.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import pytest

from granflow.dem import engine as engine_module
from granflow.dem.engine import ENGINES, EngineProfile, run_deck
from granflow.dem.material import GrainMaterial

# What each launcher says of itself with --version: Open MPI's mpirun (OpenRTE), MPICH's Hydra.
_LAUNCHER_BANNER = {"liggghts": re.compile(r"Open MPI|OpenRTE"), "lammps": re.compile(r"HYDRA")}


def _executable(path, text="#!/bin/sh\nexit 0\n"):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(0o755)
    return path


def test_openmpi_launcher_skips_the_venv_mpich(tmp_path, monkeypatch):
    """With the environment's bin first on PATH (an activated venv holding the wheel's MPICH `mpirun`),
    LIGGGHTS's launcher is the `mpirun` found after it, as an absolute path."""
    venv_bin, system_bin = tmp_path / "venv" / "bin", tmp_path / "usr" / "bin"
    _executable(venv_bin / "mpirun")
    system_mpirun = _executable(system_bin / "mpirun")
    monkeypatch.setattr(sys, "executable", str(venv_bin / "python"))
    monkeypatch.setenv("PATH", os.pathsep.join([str(venv_bin), str(system_bin)]))
    assert engine_module.openmpi_launcher() == (str(system_mpirun), "-np", "{ranks}")
    # Debian's unambiguous name wins over a plain `mpirun` wherever it is.
    openmpi = _executable(venv_bin.parent.parent / "alt" / "mpirun.openmpi")
    monkeypatch.setenv("PATH", os.pathsep.join([str(venv_bin), str(system_bin), str(openmpi.parent)]))
    assert engine_module.openmpi_launcher()[0] == str(openmpi)


def test_openmpi_launcher_without_any_mpirun_is_the_bare_name(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "executable", str(tmp_path / "venv" / "bin" / "python"))
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    assert engine_module.openmpi_launcher() == ("mpirun", "-np", "{ranks}")


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
def test_two_rank_argv_names_the_family_launcher(engine):
    """A 2-rank argv starts with the family's launcher; ranks = 1 has none; an explicit launcher wins."""
    argv = EngineProfile(engine=engine, ranks=2).argv()
    launcher = ENGINES[engine].launcher
    assert argv[:3] == [launcher[0], launcher[1], "2"]
    assert argv[-5:] == [EngineProfile(engine=engine).binary, "-in", "in.deck", "-log", ENGINES[engine].log_name]
    assert EngineProfile(engine=engine).argv()[0] != launcher[0]
    assert EngineProfile(engine=engine, ranks=3, launcher=("srun", "-n", "{ranks}")).argv()[:3] == ["srun", "-n", "3"]
    assert EngineProfile.from_config(environ={"GRANFLOW_ENGINE": engine, "GRANFLOW_RANKS": "2"}).launcher == launcher


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
def test_family_launcher_is_the_mpi_its_engine_links(engine):
    """On this machine: LIGGGHTS's launcher is Open MPI's, outside the venv; LAMMPS's is the wheel's
    MPICH Hydra `mpiexec`, beside `lmp`."""
    launcher = ENGINES[engine].launcher[0]
    binary = shutil.which(EngineProfile(engine=engine).binary)
    if binary is None or not os.path.isabs(launcher) or not os.access(launcher, os.X_OK):
        pytest.skip(f"{engine} or its MPI launcher is not installed here")
    venv_bin = os.path.realpath(os.path.dirname(sys.executable))
    if engine == "liggghts":
        assert os.path.realpath(os.path.dirname(launcher)) != venv_bin
    else:
        assert os.path.dirname(launcher) == os.path.dirname(os.path.abspath(binary))
    done = subprocess.run([launcher, "--version"], capture_output=True, text=True, timeout=30, check=False)
    assert _LAUNCHER_BANNER[engine].search(done.stdout + done.stderr), done.stdout[-500:]


def test_missing_launcher_names_how_to_install_it(tmp_path):
    from granflow.dem.errors import SetupError

    profile = EngineProfile(engine="lammps", ranks=2, binary=sys.executable, launcher=(str(tmp_path / "nompi"), "-n", "{ranks}"))
    with pytest.raises(SetupError, match=r"MPI launcher .*nompi.* not found for ranks = 2; install the lammps\[mpi\] wheel"):
        profile.check()


# ------------------------------------------------------------------------------------------------
# One real 2-rank run per engine: the log must report a 2-rank processor grid (two one-rank copies
# started by the wrong launcher would each report 1 by 1 by 1).



def _tiny_deck():
    material = GrainMaterial()
    d = material.diameter
    lines = [f"variable {k} index {v:.10g}" if isinstance(v, float) else f"variable {k} index {v}"
             for k, v in material.variables().items()]
    lines += ["include header.in", "boundary p p f",
              f"region box block 0 {8 * d:.6g} 0 {4 * d:.6g} 0 {4 * d:.6g} units box",
              "create_box 2 box", "include material.in",
              f"create_atoms 1 single {2 * d:.6g} {2 * d:.6g} {0.6 * d:.6g} units box",
              f"create_atoms 1 single {6 * d:.6g} {2 * d:.6g} {0.6 * d:.6g} units box",
              "set type 1 diameter ${d}", "set type 1 density ${density}", "group flow type 1",
              "fix integr flow nve/sphere", "fix grav all gravity ${gravity} vector 0.0 0.0 -1.0",
              "thermo 100", "run 500"]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("engine", [pytest.param("liggghts", marks=pytest.mark.liggghts),
                                    pytest.param("lammps", marks=pytest.mark.lammps)])
def test_two_rank_run_is_one_two_rank_engine(engine, tmp_path):
    from granflow.dem.deck import deck_includes

    profile = EngineProfile(engine=engine, ranks=2, timeout=120)
    try:
        profile.check()
    except Exception as exc:  # SetupError: engine or launcher missing
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but {exc}")
        pytest.skip(str(exc))
    files = {name: text for name, text in deck_includes("plane_probe.in", engine).items()
             if name in ("header.in", "material.in")}
    run = run_deck(profile, tmp_path, _tiny_deck(), files=files)
    grid = re.search(r"(\d+) by (\d+) by (\d+) MPI processor grid", run.log)
    assert grid, run.log[-1500:]
    assert int(grid[1]) * int(grid[2]) * int(grid[3]) == 2
    assert run.log.count("Loop time of") == 1
    assert re.search(r"Loop time of [\d.eE+-]+ on 2 procs", run.log)
