"""The documentation: the Sphinx site builds without a warning, every module has an API page, and every
example script of the gallery runs and prints what the library computes."""

import csv
import importlib.util
import os
import pathlib
import pkgutil
import re
import shlex
import subprocess
import sys

import numpy as np
import pytest

import granflow as gf
from granflow import measurements
from granflow.dynamics import grain_cycles, layer_evolution
from granflow.fitting import fit

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
EXAMPLES = DOCS / "examples"
PLANE_TABLE = ROOT / "data" / "dem" / "plane-20x10" / "stop_angles.csv"
NUMBER = r"(-?\d+(?:\.\d+)?)"


def _modules():
    names = ["granflow"]
    names += [m.name for m in pkgutil.walk_packages(gf.__path__, "granflow.")]
    return sorted(n for n in names if not any(part.startswith("_") for part in n.split(".")))  # public ones


def _toctree_entries(index):
    return set(re.findall(r"^   (\S+)\s*$", index.read_text(), flags=re.M))


# ---------------------------------------------------------------------------------------------- the build


def test_docs_build_without_warnings(tmp_path):
    out = tmp_path / "html"
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(DOCS), str(out)],
        capture_output=True, text=True, timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    # -q leaves only warnings and errors on stderr: any line there is a defect of the docs or a docstring.
    assert proc.returncode == 0 and not proc.stderr.strip(), proc.stderr[-4000:]
    angles = (out / "api" / "granflow.angles.html").read_text()
    assert "granflow.angles.critical_angles" in angles  # autodoc really documented the functions
    assert "Parameters" in angles  # numpydoc turned the sections into field lists
    example = (out / "examples" / "fit_glass_beads.html").read_text()
    assert "sample_stop_law" in example  # the script itself is on the page
    assert (out / "guide" / "dem_plane.html").is_file()
    cli = (out / "guide" / "cli.html").read_text()
    for option in ("--max-thickness", "--non-erodible", "--bootstrap", "--traceback"):
        assert option in cli, f"the command reference lacks {option}"  # written from the real parser


def test_every_module_has_an_api_page():
    listed = _toctree_entries(DOCS / "api" / "index.rst")
    for name in _modules():
        page = DOCS / "api" / f"{name}.rst"
        assert page.is_file(), f"{name} has no page docs/api/{name}.rst (run python docs/api_pages.py)"
        assert f".. automodule:: {name}\n" in page.read_text(), f"docs/api/{name}.rst documents another module"
        assert name in listed, f"docs/api/index.rst does not list {name} (run python docs/api_pages.py)"
    stale = {p.stem for p in (DOCS / "api").glob("*.rst")} - set(_modules()) - {"index"}
    assert not stale, f"API pages for modules that no longer exist: {sorted(stale)} (run python docs/api_pages.py)"
    check = subprocess.run([sys.executable, str(DOCS / "api_pages.py"), "--check"], capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr


EXAMPLE_NAMES = ["phase_diagram", "grain_cycles", "layer_thinning", "fit_glass_beads", "dem_table"]


def test_every_example_has_a_page_and_a_test():
    scripts = sorted(p.stem for p in EXAMPLES.glob("*.py"))
    assert scripts == sorted(EXAMPLE_NAMES), "an example without a test below, or a test without its example"
    listed = _toctree_entries(EXAMPLES / "index.rst")
    for name in scripts:
        page = (EXAMPLES / f"{name}.rst").read_text()
        assert f".. granflow-example:: {name}.py" in page
        assert name in listed


# ---------------------------------------------------------------------------------------------- examples


def run_example(name, out_dir, *args):
    """Run one example as a user would, in a fresh interpreter; return its standard output."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / f"{name}.py"), str(out_dir), *map(str, args)],
        capture_output=True, text=True, timeout=120, cwd=out_dir,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not proc.stderr.strip(), f"{name} wrote to stderr:\n{proc.stderr[-3000:]}"
    return proc.stdout


def assert_figure(path):
    """A real PNG with something drawn on it (not one flat colour)."""
    import matplotlib.image

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    pixels = matplotlib.image.imread(path)
    assert pixels.shape[0] > 100 and pixels.shape[1] > 100
    assert len(np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0)) > 10, f"{path.name} is blank"


def test_example_phase_diagram(tmp_path):
    stdout = run_example("phase_diagram", tmp_path)
    rows = re.findall(rf"^\s*{NUMBER}\s+{NUMBER}\s+{NUMBER}\s+(\w+)\s*$", stdout, flags=re.M)
    assert len(rows) == 5
    material = gf.ModelParameters(mu_eff=np.tan(np.radians(21.0)), phi_sol=26.0)
    r = np.array([float(row[0]) for row in rows])
    sed, ero = gf.critical_angles(r, material)
    # printed with 3 decimals: equal to the library within half a unit of the last digit
    np.testing.assert_allclose([float(row[1]) for row in rows], sed, atol=5e-4)
    np.testing.assert_allclose([float(row[2]) for row in rows], ero, atol=5e-4)
    names = {-1: "sedimentation", 0: "stationary", 1: "erosion"}
    expected = [names[int(k)] for k in gf.regime(26.0, r, material)]
    assert [row[3] for row in rows] == expected
    assert set(expected) == set(names.values())  # the chosen slope shows all three regimes
    assert_figure(tmp_path / "phase_diagram.png")


def test_example_grain_cycles(tmp_path):
    stdout = run_example("grain_cycles", tmp_path)
    critical = float(re.search(rf"theta_sed\(5\) = {NUMBER} deg", stdout).group(1))
    assert critical == pytest.approx(gf.theta_sed(5.0), abs=5e-5)
    below = re.search(rf"theta = {NUMBER} deg: stops at cycle (\d+), alpha = {NUMBER}", stdout)
    above = re.search(rf"theta = {NUMBER} deg: flows, energy -> {NUMBER} m g d \(fixed point {NUMBER}\)", stdout)
    assert below and above, stdout
    assert float(below.group(1)) < critical < float(above.group(1))
    assert int(below.group(2)) == grain_cycles(gf.theta_sed(5.0) - 0.5, 5.0, 2.0).stop_cycle
    # above theta_sed the grain ends at the fixed point alpha dE_K / (1 - alpha), Eq. (5), computed here
    # from the energy functions directly (6 printed decimals)
    theta = gf.theta_sed(5.0) + 0.5
    alpha = gf.collision_ratio(gf.n_flu(5.0, gf.DEFAULT_PARAMETERS))
    limit = alpha * gf.kinetic_gain(theta, 5.0) / (1.0 - alpha)
    assert float(above.group(2)) == pytest.approx(limit, abs=5e-6)
    assert float(above.group(3)) == pytest.approx(limit, abs=5e-6)
    assert_figure(tmp_path / "grain_cycles.png")


def test_example_layer_thinning(tmp_path):
    stdout = run_example("layer_thinning", tmp_path)
    found = re.findall(r"^theta = (\S+) deg: (\w+), R: ([\d >-]+)$", stdout, flags=re.M)
    histories = {theta: (state, steps) for theta, state, steps in found}
    assert set(histories) == {"20.5", "22"}
    # below theta_sed(10) the layer thins one layer per step to nothing; above it, it keeps flowing
    assert 20.5 < gf.theta_sed(10) < 22.0
    state, steps = histories["20.5"]
    assert state == "stopped"
    assert [int(x) for x in steps.split("->")] == list(range(10, -1, -1))
    state, steps = histories["22"]
    assert state == "stationary" and steps.strip() == "10"
    assert layer_evolution(20.5, 10, erodible=False).state == "stopped"
    assert_figure(tmp_path / "layer_thinning.png")


def test_example_fit_glass_beads(tmp_path):
    stdout = run_example("fit_glass_beads", tmp_path)
    found = {name: re.search(rf"^{name} = {NUMBER} \+- {NUMBER}  \(95 % bootstrap: {NUMBER} \.\. {NUMBER}\)",
                             stdout, flags=re.M) for name in ("xi", "D")}
    assert all(found.values()), stdout
    values = {name: float(m.group(1)) for name, m in found.items()}
    for m in found.values():
        assert float(m.group(3)) <= float(m.group(1)) <= float(m.group(4))
    # the same fit run here
    data = measurements.sample_stop_law([1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0])
    result = fit(data, ("xi", "D"))
    for name in ("xi", "D"):
        assert values[name] == pytest.approx(result.values[name], abs=1e-4)
        assert float(found[name].group(2)) == pytest.approx(result.errors[name], abs=1e-4)
    # the printed rms, recomputed from the published law itself and theta_sed at the printed values
    # (the law's h is normal to the plane; the model's R vertical: R = h / cos theta)
    rms = float(re.search(rf"rms residual = {NUMBER} deg on 7 points", stdout).group(1))
    h = np.array([1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0])
    law = measurements.stop_angle_law(h)
    model = gf.theta_sed(h / np.cos(np.radians(law)), gf.DEFAULT_PARAMETERS.replace(**values))
    assert rms == pytest.approx(np.sqrt(np.mean((model - law) ** 2)), abs=2e-3)
    assert_figure(tmp_path / "fit_glass_beads.png")


def _table_means(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for row in rows:
        out.setdefault(float(row["R_nominal"]), []).append((float(row["R_measured"]), float(row["theta_stop"])))
    return {r: np.mean(v, axis=0) for r, v in out.items()}, len(rows)


def _printed_table(stdout):
    return re.findall(rf"^\s*{NUMBER}\s+{NUMBER}\s+{NUMBER}\s+{NUMBER} \+- {NUMBER}\s+{NUMBER}\s*$", stdout, flags=re.M)


@pytest.mark.parametrize("which", ["shipped", "given"])
def test_example_dem_table(tmp_path, which):
    if which == "shipped":
        table = PLANE_TABLE
        stdout = run_example("dem_table", tmp_path)
    else:  # a table of the user's: two seeds at one thickness, the script must read that one
        table = tmp_path / "mine.csv"
        with open(PLANE_TABLE, newline="") as fh:
            rows = list(csv.DictReader(fh))
        shifted = ("theta_stop", "bracket_low", "bracket_high")  # one degree steeper, bracket and all
        keep = [dict(row, **{k: str(float(row[k]) + 1.0) for k in shifted}) for row in rows if row["R_nominal"] == "10.0"]
        with open(table, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(keep)
        stdout = run_example("dem_table", tmp_path, table)
    means, n_rows = _table_means(table)
    assert f"{n_rows} runs in {table.name}, {len(means)} thicknesses" in stdout
    printed = _printed_table(stdout)
    assert [float(p[0]) for p in printed] == sorted(means)
    for r_nom, r_normal, r_vertical, theta, _err, model in printed:
        mean_r, mean_theta = means[float(r_nom)]
        assert float(r_normal) == pytest.approx(mean_r, abs=5e-4)
        assert float(theta) == pytest.approx(mean_theta, abs=5e-4)
        # the settled layer is measured normal to the plane; the model's R is vertical at the stop angle
        vertical = mean_r / np.cos(np.radians(mean_theta))
        assert float(r_vertical) == pytest.approx(vertical, abs=5e-4)
        assert float(model) == pytest.approx(gf.theta_sed(vertical), abs=5e-4)
    assert_figure(tmp_path / "dem_table.png")


def test_docstring_bars_are_escaped_only_in_plain_text():
    spec = importlib.util.spec_from_file_location("granflow_docs_conf", DOCS / "conf.py")
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    lines = [
        "Ends once |E_n - E_inf| <= rtol |E_inf|.",
        "Literal ``|x|`` and :math:`|x|` stay.",
        "",
        ".. math::",
        "",
        "   |F_n| \\le \\mu |F_t|",
        "",
        "After the block, |y| again.",
        "A table rule | like this | is not a value.",
    ]
    conf.escape_absolute_values(None, "function", "f", None, {}, lines)
    assert lines[0] == "Ends once \\|E_n - E_inf\\| <= rtol \\|E_inf\\|."
    assert lines[1] == "Literal ``|x|`` and :math:`|x|` stay."
    assert lines[5] == "   |F_n| \\le \\mu |F_t|"
    assert lines[7] == "After the block, \\|y\\| again."
    assert lines[8] == "A table rule | like this | is not a value."


def _shell_lines(page):
    """The lines of a page's shell blocks: rst ``.. code-block:: bash`` bodies, Markdown ```bash fences;
    a line ending in a backslash is joined with the next, as the shell joins them."""
    lines, inside, fence = [], False, page.suffix == ".md"
    for line in page.read_text().splitlines():
        if fence:
            if line.startswith("```"):
                inside = line.strip() in ("```bash", "```sh", "```console")
                continue
        elif line.strip().startswith(".. code-block::"):
            inside = line.split("::")[1].strip() in ("bash", "sh", "console")
            continue
        elif line.strip() and not line.startswith(" "):
            inside = False
        if inside:
            if lines and lines[-1].endswith("\\"):  # a command continued on the next line
                lines[-1] = lines[-1][:-1] + " " + line.strip()
            else:
                lines.append(line)
    return lines


def _documented_commands():
    """Every `granflow ...` command line in a shell block of the docs pages and the README."""
    found = []
    for page in sorted(DOCS.rglob("*.rst")) + [ROOT / "README.md"]:
        for line in _shell_lines(page):
            for part in line.split("&&"):
                part = part.split(" #")[0].strip()
                if part.startswith(("granflow ", ".venv/bin/granflow ")):
                    found.append((page.name, shlex.split(part)[1:]))
    return found


def test_documented_commands_parse():
    from granflow.cli import build_parser

    commands = _documented_commands()
    assert len(commands) >= 15  # the guide's command lines were found
    for page, argv in commands:
        try:
            build_parser().parse_args(argv)
        except Exception as exc:  # noqa: BLE001 - any refusal of a documented command is the failure
            pytest.fail(f"{page}: 'granflow {' '.join(argv)}' is refused: {exc}")


def _python_blocks(page):
    """The bodies of a page's ``.. code-block:: python`` blocks, dedented."""
    blocks, current = [], None
    for line in page.read_text().splitlines() + ["end"]:
        if current is not None:
            if line.strip() and not line.startswith("   "):
                blocks.append("\n".join(current))
                current = None
            else:
                current.append(line[3:])
                continue
        if line.strip() == ".. code-block:: python":
            current = []
    return blocks


@pytest.mark.parametrize("page", ["guide/model.rst", "guide/dynamics.rst"])
def test_guide_python_blocks_run(page):
    blocks = _python_blocks(DOCS / page)
    assert blocks, f"{page} has no Python block"
    namespace = {}
    for code in blocks:
        exec(compile(code, page, "exec"), namespace)  # noqa: S102 - our own documentation's code
    if page == "guide/model.rst":
        # what the comments of the block claim
        assert np.isnan(gf.theta_sed(0.3)) and gf.no_solution_reason("sedimentation", 0.3)
        assert f"{gf.minimum_thickness('sedimentation'):.4f}" == "0.5835"
        assert namespace["theta_sed"].shape == (5,) and np.all(namespace["theta_sed"] < namespace["theta_ero"])
    else:
        # 21 deg is below theta_sed(5) = 21.12 deg: the grain stops; 22 deg is above it: the layer flows on
        assert namespace["tr"].stopped and namespace["h"].state == "stationary"


def test_docs_say_that_rank_counts_give_different_trajectories():
    page = (DOCS / "guide" / "dem_plane.rst").read_text()
    assert "different trajectory" in page
    assert "At R = 2 on a 6 d × 6 d footprint, 1 and 2 ranks gave" in " ".join(page.split())
    assert "26.0° and 20.9°" in " ".join(page.split())


# ---------------------------------------------------------------------------------------------- the README


README = ROOT / "README.md"


def _fenced(text, lang):
    """The bodies of the README's ```lang fences, in order."""
    return re.findall(rf"^```{lang}\n(.*?)^```$", text, flags=re.M | re.S)


def test_readme_commands_are_those_ci_and_the_fresh_clone_check_run():
    text = README.read_text()
    # the fresh-clone check runs the first two command lines of the first shell fence, comments stripped
    first = re.search(r"^```(?:bash|sh|console)?\n(.*?)^```$", text, flags=re.M | re.S).group(1)
    commands = [line.split(" #")[0].strip() for line in first.splitlines() if line.strip()][:2]
    assert commands == ["bash scripts/setup.sh && .venv/bin/granflow reproduce",
                        "bash scripts/setup.sh && .venv/bin/python -m pytest"]
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.startswith(("#", "set ", "cd "))]
    assert ci == [commands[1]], ".ci/run no longer runs the README's test command"


def test_readme_links_resolve():
    links = re.findall(r"\]\(([^)#\s]+)\)", README.read_text())
    local = [link for link in links if "://" not in link]
    assert len(local) >= 15, local  # the README points at the docs pages
    missing = [link for link in local if not (ROOT / link).exists()]
    assert not missing, f"README links to files that do not exist: {missing}"
    pages = {str(p.relative_to(ROOT)) for p in DOCS.rglob("*.rst") if "api" not in p.parts and "examples" not in p.parts}
    unlinked = sorted(pages - set(local) - {"docs/index.rst"})
    assert not unlinked, f"docs pages the README does not link: {unlinked}"


def test_readme_python_example_runs():
    (code,) = _fenced(README.read_text(), "python")
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102 - our own README's code
    assert namespace["theta_sed"].shape == (5,) and np.all(namespace["theta_sed"] < namespace["theta_ero"])


def test_readme_study_file_is_a_valid_study(tmp_path):
    from granflow import study

    text = README.read_text()
    (toml,) = _fenced(text, "toml")
    assert "granflow study --check my-grains.toml" in text and "granflow study my-grains.toml" in text
    loaded = study.loads(toml, tmp_path / "my-grains.toml")
    assert loaded.plane.setup.friction == 0.3 and loaded.plane.setup.density == 2600.0
    assert sorted(loaded.plane.thicknesses) == [2, 6, 10, 20] and sorted(loaded.plane.seeds) == [1, 2]
    assert loaded.heap is None


def test_campaigns_page_names_what_the_runner_uses():
    """The README's campaign section moved to docs/guide/dem_campaigns.rst: it names the runner's real
    files, exit statuses and engine variables (taken from the code, so a rename shows here)."""
    from granflow.dem import campaign, engine

    page = " ".join((DOCS / "guide" / "dem_campaigns.rst").read_text().split())
    for name in (campaign.LOCK_NAME, "results/<key>.json", "results/<key>.error.txt", campaign.CSV_NAME,
                 campaign.HEAP_CSV_NAME, engine.CONFIG_VARIABLE, *engine.ENV_VARIABLES):
        assert f"``{name}``" in page, f"docs/guide/dem_campaigns.rst does not name {name}"
    assert "0 when every run is done; 1 when some failed" in page and "2 for a bad option" in page
    assert "128 + the signal's number" in page
    assert set(engine.ENGINES) == {"liggghts", "lammps"} and "``--engine`` (``liggghts``" in page
