"""The command line end to end, through main() and through the installed console script."""

import csv
import io
import json
import pathlib
import subprocess
import sys

import pytest

from granflow.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_angles_table_csv_json(capsys):
    code, out, _ = run(capsys, "angles", "1", "2", "5")
    assert code == 0 and "theta_sed" in out and "25.4355" in out
    code, out, _ = run(capsys, "angles", "--range", "1", "3", "1", "--format", "csv", "--phi-sol", "30")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert [float(r["R"]) for r in rows] == [1.0, 2.0, 3.0]
    code, out, _ = run(capsys, "angles", "0.2", "4", "--format", "json", "--xi", "6", "--D", "1.1")
    doc = json.loads(out)
    assert doc["meta"]["parameters"]["xi"] == 6.0
    assert doc["rows"][0]["theta_sed"] is None and "alpha" in doc["rows"][0]["note"]


def test_friction_angle_option_equals_mu_eff(capsys):
    _, by_angle, _ = run(capsys, "angles", "3", "--friction-angle", "25", "--format", "csv")
    _, by_mu, _ = run(capsys, "angles", "3", "--mu-eff", "0.46630765815", "--format", "csv")
    assert by_angle.splitlines()[1][:12] == by_mu.splitlines()[1][:12]


def test_regime(capsys):
    code, out, _ = run(capsys, "regime", "--theta", "20", "22", "30", "--R", "5", "--format", "csv")
    assert code == 0
    assert [r["regime"] for r in csv.DictReader(io.StringIO(out))] == ["sedimentation", "stationary", "erosion"]
    _, out, _ = run(capsys, "regime", "--theta", "30", "--R", "5", "--non-erodible")
    assert "stationary" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["angles", "1", "--xi", "-2"], "xi = -2 is outside its allowed range"),
        (["angles", "-1"], "thickness R = -1"),
        (["angles"], "give thicknesses"),
        (["angles", "1", "--range", "1", "2", "0"], "step = 0 must be > 0"),
        (["regime", "--theta", "100", "--R", "2"], "theta = 100"),
        (["angles", "x"], "invalid float value"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and message in err and err.startswith("granflow: error:")


def test_traceback_flag_reraises(capsys):
    with pytest.raises(ValueError):
        main(["--traceback", "angles", "1", "--a", "2"])


MODEL_PRODUCTS = ("fig1_potential_profile.png", "fig3_phase_diagram.png", "figS1_ansatz_forms.png", "dynamics.png",
                  "critical_angles.csv", "critical_angles.json", "report.md")
DEM_PRODUCTS = ("fig2_plane_snapshot.png", "fig2_heap_snapshot.png", "heap_velocity_profile.png",
                "figS2_heap_box_length.png")


def test_reproduce_without_dem_data_skips_only_the_dem_products(tmp_path, capsys):
    code, out, _ = run(capsys, "reproduce", "--out", str(tmp_path / "out"), "--data", str(tmp_path / "none"))
    assert code == 0 and "skipped (no DEM data" in out
    files = json.loads((tmp_path / "out" / "manifest.json").read_text())["files"]
    assert set(MODEL_PRODUCTS) <= set(files) and not set(DEM_PRODUCTS) & set(files)
    assert "No DEM data were found" in (tmp_path / "out" / "report.md").read_text()


def test_reproduce_writes_every_product(tmp_path, capsys):
    code, out, _ = run(capsys, "reproduce", "--out", str(tmp_path))
    assert code == 0
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    for name in MODEL_PRODUCTS + DEM_PRODUCTS:
        assert name in manifest["files"]
        assert (tmp_path / name).stat().st_size > 0
    rows = list(csv.DictReader(io.StringIO((tmp_path / "critical_angles.csv").read_text())))
    assert {"R", "theta_sed@phi_sol=23.4", "theta_ero@phi_sol=30"} <= set(rows[0])


def test_console_script():
    script = pathlib.Path(sys.executable).with_name("granflow")
    if not script.exists():
        pytest.skip("granflow is not installed as a console script beside this interpreter")
    done = subprocess.run([str(script), "angles", "-5"], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.startswith("granflow: error:")
