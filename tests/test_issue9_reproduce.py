"""`reproduce` receives results and runs no fit itself (issue 9, "The house": "reproduce receives
results and does not run fits itself").

The results are collected once (that is where the fits run); then every least-squares call is made to
fail, and reproduce must still write every product from those results, its report unchanged.
"""

import json
import pathlib

import pytest

import granflow.fitting
from granflow import ModelParameters
from granflow.reproduce import collect, reproduce

DATA_DIR = pathlib.Path(__file__).resolve().parents[1] / "data"
pytestmark = pytest.mark.skipif(not (DATA_DIR / "dem" / "plane-20x10").is_dir(), reason="no DEM results in this copy")


def test_reproduce_draws_and_writes_without_fitting(tmp_path, monkeypatch):
    results = collect(DATA_DIR, ModelParameters(), bootstrap=0, log=lambda line: None)
    calls = []

    def no_fit(*args, **kwargs):
        calls.append(args)
        raise AssertionError("reproduce ran a least-squares fit")

    monkeypatch.setattr(granflow.fitting, "least_squares", no_fit)
    written = reproduce(tmp_path, results, log=lambda line: None)
    assert calls == []
    names = json.loads((tmp_path / "manifest.json").read_text())["files"]
    assert names == [p.name for p in written] and {"fig3_phase_diagram.png", "report.md"} <= set(names)
    assert (tmp_path / "report.md").read_text() == results.confrontation.markdown()
