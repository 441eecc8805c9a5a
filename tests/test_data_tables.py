"""Every comparison table shipped under data/dem is what its recorded command makes of the shipped runs.

`data/dem/run_plane.sh` and `run_heap.sh` record the `granflow dem compare`, `dem hysteresis` and
`dem sweep` commands that made each table (some as comments, run once their campaigns are done). Each
is run here on the committed campaign tables into a temporary folder: its Markdown must equal the
shipped one byte for byte, its CSV cell for cell (numbers within a relative 1e-9, the last digits of a
float sum differ between builds of numpy). A campaign that gained runs after its table was made, or a
change to the comparison code, shows up as a table to regenerate. A command whose campaigns are not
all shipped yet (a planned one) is skipped.
"""

from __future__ import annotations

import csv
import io
import math
import pathlib
import re
import shlex

import pytest

from granflow.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPTS = (ROOT / "data" / "dem" / "run_plane.sh", ROOT / "data" / "dem" / "run_heap.sh")
SUBCOMMANDS = ("compare", "hysteresis", "sweep")


def recorded_commands(script):
    """The table commands of one script, as argument lists after `granflow`: comment markers and
    backslash continuations undone, `$gf` dropped."""
    lines = [re.sub(r"^#\s*", "", line.strip()) for line in script.read_text().splitlines()]
    text = "\n".join(lines).replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        words = shlex.split(line, comments=True) if line.startswith("$gf dem ") else []
        if len(words) > 2 and words[2] in SUBCOMMANDS and "--out" in words:
            out.append(words[1:])
    return out


COMMANDS = [c for script in SCRIPTS for c in recorded_commands(script)]


def _same_cell(a, b):
    if a == b:
        return True
    try:
        x, y = float(a), float(b)
    except ValueError:
        return False
    return (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12)


def differing_cells(made, shipped):
    """(line, column, made, shipped) of the cells where two CSV texts differ; a header or row count
    that differs is one entry."""
    a, b = list(csv.reader(io.StringIO(made))), list(csv.reader(io.StringIO(shipped)))
    if len(a) != len(b) or (a and a[0] != b[0]):
        return [("rows or header", len(a), len(b), a[:1] == b[:1])]
    return [(i, a[0][j], x, y) for i, (ra, rb) in enumerate(zip(a, b), 1) if len(ra) == len(rb)
            for j, (x, y) in enumerate(zip(ra, rb)) if not _same_cell(x, y)] + [
        (i, "length", len(ra), len(rb)) for i, (ra, rb) in enumerate(zip(a, b), 1) if len(ra) != len(rb)]


def test_the_scripts_record_the_shipped_tables():
    # every comparison table has its command (the count guards the parser against reading none)
    outs = {c[c.index("--out") + 1] for c in COMMANDS}
    assert len(COMMANDS) >= 15
    for name in ("data/dem/heap-equivalence", "data/dem/heap-hysteresis", "data/dem/cross-engine-plane",
                 "data/dem/issue11/footprint"):
        assert name in outs


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda c: c[c.index("--out") + 1].removeprefix("data/dem/"))
def test_a_recorded_table_is_what_its_command_makes_of_the_shipped_runs(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    out = argv[argv.index("--out") + 1]
    inputs = [a for a in argv[2:argv.index("--out")] if a.startswith("data/")]
    # a campaign folder counts once it has a table: one in progress has its runs and no table yet
    if not all((ROOT / a).is_file() or any((ROOT / a).glob("*.csv")) for a in inputs):
        pytest.skip(f"not all of {inputs} are shipped yet")
    shipped = [ROOT / f"{out}{ext}" for ext in (".csv", ".md")]
    assert all(p.exists() for p in shipped), f"{out}: its command is recorded but its table is not shipped"
    again = argv[:argv.index("--out") + 1] + [str(tmp_path / "table")]
    assert main(again) == 0
    capsys.readouterr()
    remake = f"regenerate it: granflow {shlex.join(argv)}"
    made_csv, made_md = ((tmp_path / f"table{ext}").read_text() for ext in (".csv", ".md"))
    assert not differing_cells(made_csv, shipped[0].read_text()), f"{shipped[0].relative_to(ROOT)} differs; {remake}"
    assert made_md == shipped[1].read_text(), f"{shipped[1].relative_to(ROOT)} differs; {remake}"


def test_cells_compare_numbers_within_a_relative_1e_9_and_text_exactly():
    head = "a,b,c\n"
    assert not differing_cells(head + "x,0.27835993670065845,nan\n", head + "x,0.2783599367006591,nan\n")
    assert differing_cells(head + "x,0.2784,nan\n", head + "x,0.2783,nan\n") == [(2, "b", "0.2784", "0.2783")]
    assert differing_cells(head + "x,1,True\n", head + "y,1,True\n") == [(2, "a", "x", "y")]
    assert differing_cells(head + "x,1,2\n", head) and differing_cells("a,b\n", head)
