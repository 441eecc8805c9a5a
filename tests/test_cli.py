"""The command line end to end, through main() and through the installed console script."""

import csv
import io
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from granflow import ModelParameters, critical_angles, regime, theta_ero, theta_sed
from granflow.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_angles_table_csv_json(capsys):
    code, out, _ = run(capsys, "angles", "1", "2", "5")
    lines = out.splitlines()
    assert code == 0 and lines[0].split() == ["R", "theta_sed", "theta_ero"]
    sed, ero = critical_angles([1.0, 2.0, 5.0])
    table = np.array([[float(x) for x in line.split()] for line in lines[1:]])
    # the table prints 6 significant digits: equal to the model within half a unit of the last one
    np.testing.assert_allclose(table[:, 1], sed, atol=5e-5)
    np.testing.assert_allclose(table[:, 2], ero, atol=5e-5)
    code, out, _ = run(capsys, "angles", "--range", "1", "3", "1", "--format", "csv", "--phi-sol", "30")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert [float(r["R"]) for r in rows] == [1.0, 2.0, 3.0]
    p30 = ModelParameters(phi_sol=30.0)
    np.testing.assert_allclose([float(r["theta_ero"]) for r in rows], theta_ero([1.0, 2.0, 3.0], p30), atol=5e-5)
    code, out, _ = run(capsys, "angles", "0.2", "4", "--format", "json", "--xi", "6", "--D", "1.1")
    doc = json.loads(out)
    assert doc["meta"]["parameters"]["xi"] == 6.0
    assert doc["rows"][0]["theta_sed"] is None and "alpha" in doc["rows"][0]["note"]
    # JSON keeps full precision: the numbers are the model's
    assert doc["rows"][1]["theta_sed"] == theta_sed(4.0, ModelParameters(xi=6.0, D=1.1))


def test_friction_angle_option_equals_mu_eff(capsys):
    _, by_angle, _ = run(capsys, "angles", "3", "--friction-angle", "25", "--format", "json")
    _, by_mu, _ = run(capsys, "angles", "3", "--mu-eff", "0.46630765815", "--format", "json")
    a, b = json.loads(by_angle)["rows"][0], json.loads(by_mu)["rows"][0]
    p = ModelParameters(mu_eff=math.tan(math.radians(25.0)))
    assert a["theta_sed"] == pytest.approx(theta_sed(3.0, p), abs=1e-12)
    # mu_eff = tan(25 deg) to 11 digits: the angles agree to about 1e-9 deg
    assert b["theta_sed"] == pytest.approx(a["theta_sed"], abs=1e-8)
    assert b["theta_ero"] == pytest.approx(a["theta_ero"], abs=1e-8)


def test_regime(capsys):
    code, out, _ = run(capsys, "regime", "--theta", "20", "22", "30", "--R", "5", "--format", "csv")
    assert code == 0
    names = [r["regime"] for r in csv.DictReader(io.StringIO(out))]
    assert names == [regime(t, 5.0).name.lower() for t in (20.0, 22.0, 30.0)]
    assert names == ["sedimentation", "stationary", "erosion"]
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
        (["angles", "x"], "'x' is not a number"),
        (["frobnicate"], "invalid choice"),
        # NaN and infinities: a clear error, never an answer
        (["layer", "--theta", "nan", "--R0", "5"], "argument --theta: 'nan' is not a number (NaN is refused)"),
        (["regime", "--theta", "nan", "--R", "5"], "argument --theta: 'nan' is not a number"),
        (["regime", "--theta", "25", "--R", "nan"], "argument --R: 'nan' is not a number"),
        (["grain", "--theta", "25", "--R", "0"], "thickness R = 0 is outside its allowed range (0, inf)"),
        (["grain", "--theta", "25", "--R", "5", "--energy", "nan"], "argument --energy: 'nan' is not a number"),
        (["grain", "--theta", "25", "--R", "5", "--energy", "inf"], "argument --energy: 'inf' must be a finite number"),
        (["grain", "--theta", "25", "--R", "5", "--energy", "1e999"], "'1e999' is beyond the range of a float"),
        (["angles", "2_5"], "argument R: '2_5' is not a number"),
        # sizes and overflows
        (["angles", "--range", "0", "1e7", "0.001"], "more than MAX_GRID_POINTS = 1000000"),
        (["angles", "1", "--xi", "1e308"], "xi = 1e+308 and D = 0.94 give a cooperative length xi^(1/D) beyond"),
        (["angles", "1", "--D", "1e-3"], "xi = 4.7 and D = 0.001 give a cooperative length"),
        (["layer", "--theta", "30", "--R0", "5", "--max-thickness", "1e7"], "exceeds MAX_LAYERS = 1000000"),
        (["grain", "--theta", "25", "--R", "5", "--cycles", "100000000"], "MAX_CYCLES = 1000000"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and message in err and err.startswith("granflow: error:")


def test_traceback_flag_reraises(capsys):
    with pytest.raises(ValueError):
        main(["--traceback", "angles", "1", "--a", "2"])
    # also after the subcommand
    with pytest.raises(ValueError, match="a = 2 is outside"):
        main(["angles", "1", "--a", "2", "--traceback"])


def test_layer_at_large_max_thickness_is_linear(capsys):
    # 1e5 layers took about a minute with a membership test on a list; now well under a second
    code, out, _ = run(capsys, "layer", "--theta", "30", "--R0", "5", "--max-thickness", "100000", "--format", "json")
    doc = json.loads(out)
    assert code == 0 and doc["meta"]["state"] == "eroding" and doc["meta"]["final_R"] == 100000
    assert [row["R"] for row in doc["rows"][:3]] == [5, 6, 7] and len(doc["rows"]) == 100000 - 5 + 1


def test_fit_refuses_the_same_file_twice_and_bad_files(tmp_path, capsys):
    path = tmp_path / "points.csv"
    path.write_text("theta,R,kind\n25.4,1,stop\n22.4,2,stop\n21.1,5,stop\n20.8,10,stop\n")
    code, out, err = run(capsys, "fit", str(path), str(tmp_path / "." / "points.csv"))
    assert code == 2 and out == "" and err.count("\n") == 1 and "the same file is given twice" in err
    huge = tmp_path / "huge.csv"
    huge.write_text("theta,R,kind\n25,2," + "x" * 5_000_000 + "\n")
    code, _, err = run(capsys, "fit", str(huge))
    assert code == 2 and err.count("\n") == 1 and "huge.csv line 2: field larger than field limit" in err
    binary = tmp_path / "data.bin"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    code, _, err = run(capsys, "fit", str(binary))
    assert code == 2 and err.count("\n") == 1 and "data.bin: not a UTF-8 text file" in err


def test_fit_json_is_strict_json_with_null_for_nan(tmp_path, capsys):
    from granflow import measurements as m

    p = ModelParameters(xi=6.0, D=1.2)
    r = np.array([1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0])
    path = tmp_path / "points.csv"
    path.write_text(m.dumps(m.make(theta_sed(r, p) + 0.01 * np.sin(r), r, "stop")))  # no theta_err: p_value is NaN
    code, out, _ = run(capsys, "fit", str(path), "--format", "json")
    assert code == 0 and "NaN" not in out
    doc = json.loads(out, parse_constant=lambda name: pytest.fail(f"invalid JSON constant {name}"))
    assert doc["meta"]["p_value"] is None and doc["rows"][0]["boot_2.5%"] is None
    assert doc["meta"]["n_excluded"] == 0


def test_python_dash_m_granflow():
    done = subprocess.run([sys.executable, "-m", "granflow", "angles", "2", "--format", "json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["rows"][0]["theta_sed"] == theta_sed(2.0)
    bad = subprocess.run([sys.executable, "-m", "granflow", "angles", "nan"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and bad.stderr.startswith("granflow: error:")



def test_a_reader_that_leaves_early_is_no_error():
    # `granflow ... | head`: the pipe is closed before granflow writes; it ends quietly, 128 + SIGPIPE.
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        done = subprocess.run([sys.executable, "-m", "granflow", "angles", *map(str, range(1, 200))],
                              stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write_end)
    assert done.returncode == 141 and done.stderr == "", done.stderr



def test_a_broken_pipe_that_is_not_stdout_is_a_one_line_error(monkeypatch, capsys):
    # e.g. a worker's pipe: stdout still works, so it is an error like any other
    import granflow.cli

    def broken(args):
        raise BrokenPipeError(32, "Broken pipe (a worker's)")

    monkeypatch.setattr(granflow.cli, "_cmd_angles", broken)
    assert main(["angles", "2"]) == 2
    assert capsys.readouterr().err == "granflow: error: [Errno 32] Broken pipe (a worker's)\n"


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


def test_reproduce_states_the_parameters_it_used_over_numbers_computed_with_them(tmp_path, capsys):
    # Issue 9: at --xi 1e6 the report said "with the paper's xi = 4.7, D = 0.94" over numbers computed at 1e6.
    from granflow.dem.campaign import read_table, summarize
    from granflow.report import plane_measurements
    from granflow.reproduce import plane_campaign

    code, out, _ = run(capsys, "reproduce", "--out", str(tmp_path), "--xi", "1e6")
    assert code == 0
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert set(MODEL_PRODUCTS + DEM_PRODUCTS) <= set(manifest["files"]) and manifest["parameters"]["xi"] == 1e6
    report = (tmp_path / "report.md").read_text()
    assert "the paper's ξ" not in report and "These are the paper's" not in report
    assert "xi = 1e+06, D = 0.94, ansatz `exponential`. Not the paper's parameters: the paper has xi = 4.7" in report
    # the claim's number is the model at xi = 1e6 on the committed stop angles the report takes, computed here
    p = ModelParameters(xi=1e6)
    data_dir = pathlib.Path(__file__).resolve().parents[1] / "data"
    plane = plane_measurements(summarize(read_table(data_dir / plane_campaign(data_dir) / "stop_angles.csv")))
    rms = float(np.sqrt(np.mean((theta_sed(plane.R, p) - plane.theta) ** 2)))
    assert (f"**θ_stop ≃ θ_sed with ξ = 1e+06, D = 0.94 (not the paper's parameters)**: RMS residual {rms:.2f}° "
            "on the DEM plane.") in report
    # the table is the model at xi = 1e6 (6 significant digits printed)
    rows = list(csv.DictReader(io.StringIO((tmp_path / "critical_angles.csv").read_text())))
    r = np.array([float(row["R"]) for row in rows])
    np.testing.assert_allclose([float(row["theta_ero@phi_sol=23.4"]) for row in rows], theta_ero(r, p), rtol=5e-6)


def test_console_script():
    script = pathlib.Path(sys.executable).with_name("granflow")
    if not script.exists():
        pytest.skip("granflow is not installed as a console script beside this interpreter")
    done = subprocess.run([str(script), "angles", "-5"], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.startswith("granflow: error:")
