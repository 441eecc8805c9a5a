"""What an installed copy needs: package-data patterns that match real files, and a data folder it can find."""

import importlib.util
import pathlib
import shutil
import tomllib

import pytest

import granflow
from granflow import DataNotFoundError, data_dir

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_every_package_data_pattern_matches_a_file():
    # before: "data/*.csv" and "data/*.json" matched nothing, so a wheel silently lacked them
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["granflow"]
    package = ROOT / "src" / "granflow"
    for pattern in patterns:
        assert list(package.glob(pattern)), f"package-data pattern {pattern!r} matches no file under {package}"
    # and every deck the DEM driver reads is covered by a pattern
    decks = {p.relative_to(package) for p in (package / "dem" / "decks").rglob("*") if p.is_file()}
    covered = {p.relative_to(package) for pattern in patterns for p in package.glob(pattern)}
    assert decks <= covered, sorted(map(str, decks - covered))


def test_data_dir_in_the_source_checkout(monkeypatch):
    monkeypatch.delenv("GRANFLOW_DATA", raising=False)
    assert data_dir() == ROOT / "data" and (data_dir() / "dem").is_dir()


def test_data_dir_from_the_environment(monkeypatch, tmp_path):
    (tmp_path / "dem").mkdir()
    monkeypatch.setenv("GRANFLOW_DATA", str(tmp_path))
    assert data_dir() == tmp_path
    monkeypatch.setenv("GRANFLOW_DATA", str(tmp_path / "dem"))
    with pytest.raises(DataNotFoundError, match="GRANFLOW_DATA = .*: no dem/ folder there"):
        data_dir()


def test_an_installed_copy_says_where_the_data_are_missing(monkeypatch, tmp_path):
    # a copy of the resolver outside any checkout, as in site-packages: it must say so, not skip silently
    site = tmp_path / "site-packages" / "granflow"
    site.mkdir(parents=True)
    shutil.copy(pathlib.Path(granflow.datapath.__file__), site / "datapath.py")
    spec = importlib.util.spec_from_file_location("installed_datapath", site / "datapath.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.delenv("GRANFLOW_DATA", raising=False)
    with pytest.raises(FileNotFoundError, match="is not a source checkout; set GRANFLOW_DATA"):
        module.data_dir()
    (tmp_path / "data" / "dem").mkdir(parents=True)
    monkeypatch.setenv("GRANFLOW_DATA", str(tmp_path / "data"))
    assert module.data_dir() == tmp_path / "data"
