#!/usr/bin/env bash
# Set up granflow on a fresh Debian machine: system packages (LIGGGHTS, Open MPI), then a virtual
# environment in .venv with the package installed in editable mode, its test dependencies and LAMMPS
# (the second DEM engine: the `lammps[mpi]` wheel with MPICH, installed from wheels only).
# Safe to run again: it installs only what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
command -v liggghts >/dev/null 2>&1 || missing+=(liggghts)
command -v mpirun >/dev/null 2>&1 || missing+=(openmpi-bin)
if ((${#missing[@]})); then
    echo "setup: installing Debian packages: ${missing[*]}"
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$python" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check --only-binary lammps,mpich -e '.[test,lammps]'
echo "setup: ready ($(.venv/bin/python --version), $(command -v liggghts), $(pwd)/.venv/bin/lmp)"
