"""Engine-free tests are not skipped where LIGGGHTS is absent (issue 9, "Tests that can fail").

A fresh pytest runs, with a PATH that holds no engine, three kinds of test: engine-free ones whose
parameter id is an engine's name (``[liggghts]``: a keyword, not a mark; the conftest once skipped
these), a plain engine-free one, and, as the control, one marked ``liggghts``, which must be the only
one skipped, with the reason that says how to install the engine.
"""

import os
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
SELECTION = [
    "tests/test_issue9_decks.py::test_stage_decks_include_the_shared_blocks_and_copy_none_of_them",
    "tests/test_dem_lammps_launch.py::test_two_rank_argv_names_the_family_launcher",
    "tests/test_dem_faults.py::test_every_rolling_model_is_run_or_refused_before_a_run",
    "tests/test_dem_decks.py::test_gravity_pulls_down_and_down_the_slope",  # marked liggghts: the control
]


def test_only_marked_tests_are_skipped_without_liggghts(tmp_path):
    empty = tmp_path / "bin"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "CI"} | {"PATH": str(empty)}
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", *SELECTION],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    skipped = re.findall(r"^SKIPPED \[(\d+)\] (\S+): (.*)$", out, flags=re.M)
    assert [(n, where.split(":")[0]) for n, where, _ in skipped] == [("1", "tests/test_dem_decks.py")], out[-3000:]
    assert "liggghts not installed (bash scripts/setup.sh installs it)" in skipped[0][2]
    passed = int(re.search(r"(\d+) passed", out).group(1))
    assert passed >= 4, out[-3000:]  # both engines' deck checks, the launchers' argv, the rolling models
