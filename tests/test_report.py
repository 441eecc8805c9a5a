"""The confrontation report on small hand-made tables."""

import math

import pytest

from granflow import ModelParameters, measurements, theta_ero, theta_sed
from granflow.report import confront, heap_measurements, plane_measurements


def heap_row(length, rate, seed, theta, r, theta_std=0.2, r_std=0.1, steady="True", intermittent="False"):
    return {"length": length, "rate": rate, "seed": seed, "theta_heap": theta, "R": r, "theta_heap_std": theta_std,
            "R_std": r_std, "steady": steady, "intermittent": intermittent}


def test_heap_points_average_seeds_and_drop_unsteady_or_intermittent_runs():
    rows = [heap_row(45, 2000, 1, 24.0, 5.0), heap_row(45, 2000, 2, 25.0, 6.0),
            heap_row(45, 4000, 1, 23.0, 8.0, theta_std="nan"),
            heap_row(45, 1000, 1, 26.0, 3.0, intermittent="True"), heap_row(45, 500, 1, 27.0, 2.0, steady="False")]
    data = heap_measurements(rows)
    assert len(data) == 2
    assert data.theta[0] == pytest.approx(24.5) and data.R[0] == pytest.approx(5.5)
    assert data.theta_err[0] == pytest.approx(math.hypot(0.2, math.sqrt(0.5)))  # blocks with seeds
    assert data.theta_err[1] == pytest.approx(0.5)  # the stated floor where no block spread exists
    assert heap_measurements([heap_row(45, 500, 1, 27.0, 2.0, steady="False")]) is None


def test_report_on_model_made_data_supports_the_claims():
    p = ModelParameters()
    summary = [{"R_nominal": r, "R_measured": r, "theta_stop": theta_sed(r, p), "error": 0.2, "seed_std": 0.0,
                "low": 0, "high": 0} for r in (1.5, 3.0, 5.0, 8.0, 12.0, 20.0)]
    heap = measurements.make([theta_ero(r, p) for r in (4.0, 6.0, 9.0)], [4.0, 6.0, 9.0], "heap", 0.2)
    out = confront({"DEM plane": plane_measurements(summary), "DEM heap": heap}, p, bootstrap=0)
    text = out["markdown"]
    joint = out["fits"]["DEM plane + heap (joint)"]
    assert joint.values["xi"] == pytest.approx(4.7, rel=1e-4) and joint.values["D"] == pytest.approx(0.94, rel=1e-4)
    assert "θ_stop decreases with R** (θ_sed does): 5 of 5" in text
    assert "RMS residual 0.00° on the DEM plane. Supported." in text
    assert "yes, two angles are clearly preferred" in text
