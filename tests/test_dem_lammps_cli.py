"""Choosing the engine: `--engine` on every `granflow dem` command, GRANFLOW_ENGINE, and the engine
recorded in the result tables (one campaign folder, one engine).

The runs here use a stand-in engine that fails at once (no engine time), except the one marked
`lammps`, a real tiny plane campaign through the CLI.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import stat

import pytest

from granflow.cli import main
from granflow.dem.campaign import CSV_NAME, HEAP_CSV_NAME, gather, read_table
from granflow.dem.engine import ENGINES, EngineProfile
from granflow.dem.errors import ConfigError

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "dem"


@pytest.fixture
def failing(tmp_path):
    path = tmp_path / "failing-engine"
    path.write_text("#!/bin/sh\necho 'ERROR: stand-in engine'\nexit 3\n")
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return str(path)


def test_granflow_engine_selects_the_family_and_an_override_wins():
    profile = EngineProfile.from_config(environ={"GRANFLOW_ENGINE": "lammps"})
    assert (profile.engine, profile.binary, profile.launcher, profile.log_name) == (
        "lammps", ENGINES["lammps"].binary, ENGINES["lammps"].launcher, "log.lammps")
    assert EngineProfile.from_config(environ={"GRANFLOW_ENGINE": "lammps"}, engine="liggghts").engine == "liggghts"
    assert EngineProfile.from_config(environ={}).engine == "liggghts"
    with pytest.raises(ConfigError, match=r"engine = 'lamps' is not one of the known engines \('liggghts', 'lammps'\)"):
        EngineProfile.from_config(environ={"GRANFLOW_ENGINE": "lamps"})


@pytest.mark.parametrize("command", [["plane", "--R", "2"], ["heap", "--rates", "2000"]])
def test_every_dem_command_takes_engine(command, tmp_path, failing, monkeypatch):
    """--engine reaches the campaign (campaign.json's profile); GRANFLOW_ENGINE is used without it."""
    out = tmp_path / "c"
    monkeypatch.setenv("GRANFLOW_ENGINE", "liggghts")
    assert main(["dem", *command, "--out", str(out), "--engine", "lammps", "--binary", failing]) == 1
    assert json.loads((out / "campaign.json").read_text())["profile"]["engine"] == "lammps"
    monkeypatch.setenv("GRANFLOW_ENGINE", "lammps")
    out2 = tmp_path / "c2"
    assert main(["dem", *command, "--out", str(out2), "--binary", failing]) == 1
    assert json.loads((out2 / "campaign.json").read_text())["profile"]["engine"] == "lammps"


@pytest.mark.parametrize("command", [["plane", "--R", "2"], ["heap", "--rates", "2000"]])
def test_unknown_engine_is_a_one_line_error(command, tmp_path, capsys, monkeypatch):
    assert main(["dem", *command, "--out", str(tmp_path / "c"), "--engine", "lamps"]) == 2  # argparse's choices
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "argument --engine: invalid choice: 'lamps'" in err
    monkeypatch.setenv("GRANFLOW_ENGINE", "lamps")
    assert main(["dem", *command, "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "engine = 'lamps' is not one of the known engines" in err
    assert not (tmp_path / "c").exists()


def test_a_folder_keeps_its_engine(tmp_path, failing, capsys):
    """A campaign folder run with one engine refuses another (its table would mix engines)."""
    out = tmp_path / "c"
    assert main(["dem", "plane", "--R", "2", "--out", str(out), "--binary", failing]) == 1
    assert main(["dem", "plane", "--R", "2", "--out", str(out), "--engine", "lammps", "--binary", failing]) == 2
    assert f"campaign folder {out} was run with engine = 'liggghts', not 'lammps'" in capsys.readouterr().err
    assert json.loads((out / "campaign.json").read_text())["profile"]["engine"] == "liggghts"


@pytest.mark.parametrize("folder, kind, table", [("plane-20x10", "plane", CSV_NAME), ("heap-rates", "heap", HEAP_CSV_NAME)])
def test_tables_record_the_engine(folder, kind, table, tmp_path):
    """Each row names its engine (typed: a str) beside its version; a result from before the column is LIGGGHTS's."""
    results = tmp_path / folder / "results"
    results.mkdir(parents=True)
    paths = sorted((DATA / folder / "results").glob("*.json"))[:2]
    for i, path in enumerate(paths):
        result = json.loads(path.read_text())
        assert "engine" not in result  # shipped before the column existed
        if i:
            result["engine"] = "lammps"
        (results / path.name).write_text(json.dumps(result))
    rows = gather(tmp_path / folder, kind, warn=pytest.fail)
    back = read_table(tmp_path / folder / table)
    assert [r["engine"] for r in back] == [r["engine"] for r in rows]
    assert sorted(r["engine"] for r in back) == ["lammps", "liggghts"]
    assert all(isinstance(r["engine_version"], str) for r in back)


@pytest.mark.lammps
def test_plane_campaign_on_lammps_through_the_cli(tmp_path, capsys):
    """A tiny real plane campaign with --engine lammps: a bracketed theta_stop, the row names LAMMPS."""
    if shutil.which(ENGINES["lammps"].binary) is None:
        pytest.skip("LAMMPS (the lammps[mpi] wheel) is not installed")
    out = tmp_path / "c"
    status = main(["dem", "plane", "--engine", "lammps", "--R", "2", "--seeds", "1", "--out", str(out),
                   "--length", "6", "--width", "4", "--dwell", "0.3", "--max-dwell", "0.6", "--precision", "8"])
    assert status == 0, capsys.readouterr().err
    (row,) = read_table(out / CSV_NAME)
    assert row["engine"] == "lammps" and row["engine_version"].startswith("22 Jul 2025")
    assert row["bracket_low"] <= row["theta_stop"] <= row["bracket_high"]
    assert 15.0 <= row["bracket_low"] < row["bracket_high"] <= 30.0
