"""An installed (non-editable) copy, end to end (issue 9: "an installed copy silently skips every DEM
product, because the data are found through the source tree and the packaged data pattern matches
nothing").

The package is copied outside the checkout as setuptools installs it (every module, plus the files the
package-data patterns of pyproject.toml name) and run from there in a fresh interpreter: its decks are
found, ``granflow reproduce`` refuses in one line naming GRANFLOW_DATA where it cannot find the data,
and with GRANFLOW_DATA it writes every DEM product.
"""

import json
import os
import pathlib
import shutil
import subprocess
import sys
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "granflow"
DEM_PRODUCTS = {"fig2_plane_snapshot.png", "fig2_heap_snapshot.png", "heap_velocity_profile.png",
                "figS2_heap_box_length.png"}


def install_copy(site):
    """What a wheel holds: the package's .py files and its package data, nothing else of the checkout."""
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["granflow"]
    files = set(PACKAGE.rglob("*.py")) | {p for pattern in patterns for p in PACKAGE.glob(pattern)}
    for path in files:
        target = site / "granflow" / path.relative_to(PACKAGE)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
    return site


def run_installed(site, cwd, *argv, data=None):
    env = {k: v for k, v in os.environ.items() if k != "GRANFLOW_DATA"}
    env.update(PYTHONPATH=str(site), MPLBACKEND="Agg")
    if data is not None:
        env["GRANFLOW_DATA"] = str(data)
    return subprocess.run([sys.executable, *argv], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_an_installed_copy_finds_its_decks_and_says_where_the_data_are(tmp_path):
    site = install_copy(tmp_path / "site-packages")
    where = run_installed(site, tmp_path, "-c", "import granflow, granflow.dem.deck as d; print(granflow.__file__); "
                          "print(len(d.template_text('plane_probe.in', 'lammps')), len(d.template_text('heap.in')))")
    assert where.returncode == 0, where.stderr
    first, sizes = where.stdout.splitlines()
    assert pathlib.Path(first).is_relative_to(site), "the test imported the checkout, not the copy"
    assert all(int(n) > 0 for n in sizes.split())

    refused = run_installed(site, tmp_path, "-m", "granflow", "reproduce", "--out", str(tmp_path / "none"))
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert refused.stderr.count("\n") == 1 and "GRANFLOW_DATA" in refused.stderr, refused.stderr
    assert "Traceback" not in refused.stderr

    done = run_installed(site, tmp_path, "-m", "granflow", "reproduce", "--out", str(tmp_path / "out"),
                         data=ROOT / "data")
    assert done.returncode == 0, done.stderr[-3000:]
    files = set(json.loads((tmp_path / "out" / "manifest.json").read_text())["files"])
    assert DEM_PRODUCTS <= files, sorted(files)
