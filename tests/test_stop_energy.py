"""What "stopped" counts (issue 11 follow-up): the set-up's `stop_energy`, "total" (translational plus
rotational kinetic energy, the default) or "translational" (the rule of every table shipped before it).

Engine-free: the decks' kpg on both engines for each value, the tables and results that record it
(old ones read as translational), a folder that keeps its rule, `dem compare` and the CLI refusing to
mix rules. With an engine: tiny real probes whose thermo columns show kpg = (kef + w ker) / (N m g d),
w = 1 for total and 0 for translational.
"""

import json
import math
import pathlib
import re

import numpy as np
import pytest

from granflow.cli import main
from granflow.dem.campaign import (CSV_COLUMNS, CSV_NAME, SETUP_COLUMNS, TABLES, Campaign, gather, plane_defaults,
                                   read_table)
from granflow.dem.compare import compare_rows, compare_tables
from granflow.dem.deck import check_variables, deck_includes, resolve_deck
from granflow.dem.engine import EngineProfile
from granflow.dem.errors import ConfigError
from granflow.dem.files import write_json
from granflow.dem.heap import HEAP, WEDGE_HEAP, HeapSetup
from granflow.dem.plane import (DESCENT, PREPARE, PROBE, ROTATIONAL_WEIGHT, STOP_ENERGIES, PlaneSetup,
                                probe)

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "dem"
SHIPPED = DATA / "plane-20x10" / CSV_NAME
NEVER_RUN = EngineProfile(binary="true")  # found on PATH, so the checks before the lock pass; never started
ENGINE_NAMES = ("liggghts", "lammps")
#: The kpg definition every deck includes, with the set-up's rotational weight still a variable.
KPG_LINE = "variable        kpg equal (c_kef+${rot_weight}*c_ker)/((v_nflow+1.0e-9)*v_mgd)"


def _kpg_formula(deck, includes):
    """kpg's formula as the engine reads it: thermo.in's line with the deck's rot_weight put in."""
    weight = re.search(r"^variable rot_weight index (\S+)$", deck, re.M).group(1)
    (line,) = [row for row in includes["thermo.in"].splitlines() if row.startswith("variable        kpg")]
    return line.replace("${rot_weight}", weight).split("equal ", 1)[1]


# --------------------------------------------------------------------------------------------------
# The set-up and the decks


def test_the_default_is_total_and_a_bad_value_is_refused_by_name():
    assert PlaneSetup().stop_energy == STOP_ENERGIES[0] == "total"
    assert PlaneSetup(stop_energy="translational").variables()["rot_weight"] == 0
    assert PlaneSetup().variables()["rot_weight"] == 1
    for bad in ("rotational", "Total", "", None, 1):
        with pytest.raises(ConfigError, match=re.escape(f"stop_energy = {bad!r} must be one of "
                                                        "('total', 'translational')")):
            PlaneSetup(stop_energy=bad)


@pytest.mark.parametrize("engine", ENGINE_NAMES)
@pytest.mark.parametrize("stop_energy, formula", [
    ("total", "(c_kef+1*c_ker)/((v_nflow+1.0e-9)*v_mgd)"),
    ("translational", "(c_kef+0*c_ker)/((v_nflow+1.0e-9)*v_mgd)"),
])
def test_every_plane_deck_computes_kpg_from_the_setups_rule(engine, stop_energy, formula):
    setup = PlaneSetup(thickness=2.0, length=6.0, width=6.0, stop_energy=stop_energy)
    for template, context in ((PREPARE, {}), (PROBE, {"theta": 20.0}), (DESCENT, {"rate": 1.0})):
        name = template.deck_for(engine)
        deck = resolve_deck(name, template.variables(setup, **context), template.title, engine)
        includes = deck_includes(name, engine)
        assert "include         thermo.in" in deck and KPG_LINE in includes["thermo.in"], (engine, name)
        assert _kpg_formula(deck, includes) == formula, (engine, name)
        # both parts stay in the log whichever the rule
        assert re.search(r"thermo_style\s+custom step atoms c_kef c_ker v_kpg", deck), (engine, name)


@pytest.mark.parametrize("engine", ENGINE_NAMES)
def test_the_heap_decks_get_the_total_rule(engine):
    for template, setup in ((HEAP, HeapSetup()), (WEDGE_HEAP, HeapSetup(geometry="wedge"))):
        name = template.deck_for(engine)
        deck = resolve_deck(name, template.variables(setup), template.title, engine)
        assert _kpg_formula(deck, deck_includes(name, engine)) == "(c_kef+1*c_ker)/((v_nflow+1.0e-9)*v_mgd)"


@pytest.mark.parametrize("engine", ENGINE_NAMES)
def test_a_deck_without_the_rule_or_with_another_weight_is_refused(engine):
    variables = PROBE.variables(PlaneSetup(), theta=20.0)
    name = PROBE.deck_for(engine)
    with pytest.raises(ConfigError, match="needs values for: rot_weight"):
        check_variables(name, {k: v for k, v in variables.items() if k != "rot_weight"}, engine)
    with pytest.raises(ConfigError, match="rot_weight = 2 cannot be run"):
        check_variables(name, variables | {"rot_weight": 2}, engine)
    assert set(ROTATIONAL_WEIGHT) == set(STOP_ENERGIES) and sorted(ROTATIONAL_WEIGHT.values()) == [0, 1]


# --------------------------------------------------------------------------------------------------
# Results and tables


def _result(stop_energy=None, theta=24.0, seed=1):
    setup = PlaneSetup(thickness=2.0, seed=seed).to_dict()
    if stop_energy is None:
        del setup["stop_energy"]  # a result from before the field
    else:
        setup["stop_energy"] = stop_energy
    return {"setup": setup, "theta_stop": theta, "bracket_low": theta - 0.25, "bracket_high": theta + 0.25,
            "measured_thickness": 1.7, "probes": [], "n_grains": 443, "n_base": 127, "simulated_time_probes": 4.0,
            "simulated_time_prepare": 0.9, "wall_time": 90.0, "engine_version": "test", "precision": 0.5}


def test_the_rule_is_a_set_up_column_of_every_row():
    assert "stop_energy" in SETUP_COLUMNS and "stop_energy" in CSV_COLUMNS
    assert TABLES["plane"].row(_result("total"))["stop_energy"] == "total"
    assert TABLES["plane"].row(_result("translational"))["stop_energy"] == "translational"
    # a result from before the field: translational, the rule of every run made before it
    assert TABLES["plane"].row(_result(None))["stop_energy"] == "translational"
    assert plane_defaults(_result(None))["setup"]["stop_energy"] == "translational"
    assert plane_defaults(_result("total"))["setup"]["stop_energy"] == "total"
    assert plane_defaults({"theta_stop": 24.0})["stop_energy"] == "translational"


def test_shipped_tables_read_as_translational(tmp_path):
    for table in (SHIPPED, *sorted((DATA / "checks").glob(f"*/{CSV_NAME}"))):
        rows = read_table(table)
        assert rows and {r["stop_energy"] for r in rows} == {"translational"}, table
    # a table gathered now writes the column, and reads it back as written
    (tmp_path / "results").mkdir()
    write_json(tmp_path / "results" / "R2-s1.json", _result("total"))
    write_json(tmp_path / "results" / "R2-s2.json", _result(None, seed=2))
    assert [r["stop_energy"] for r in gather(tmp_path)] == ["total", "translational"]
    assert "stop_energy" in (tmp_path / CSV_NAME).read_text().splitlines()[0].split(",")


def _with_rule(rows, rule):
    return [dict(r, stop_energy=rule) for r in rows]


def test_compare_refuses_tables_of_two_rules(tmp_path, capsys):
    shipped = read_table(SHIPPED)
    with pytest.raises(ValueError, match=r"differ in their set-up \(stop_energy: \['translational'\] vs \['total'\]\)"):
        compare_rows(shipped, _with_rule(shipped, "total"), names=("a", "b"))
    assert compare_rows(shipped, _with_rule(shipped, "translational"), names=("a", "b"))  # the same rule compares
    # through the CLI: a table written with the column against the shipped one without it
    folder = tmp_path / "total"
    folder.mkdir()
    TABLES["plane"].write(folder / CSV_NAME, _with_rule(shipped, "total"))
    with pytest.raises(ValueError, match=r"stop_energy: \['translational'\] vs \['total'\]"):
        compare_tables(SHIPPED, folder)
    assert main(["dem", "compare", str(SHIPPED), str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stop_energy: ['translational'] vs ['total']" in err[0], err


# --------------------------------------------------------------------------------------------------
# A campaign folder keeps its rule


def _old_folder(out, stop_energy=None):
    """A campaign.json as the shipped folders have it (a bisection; no stop_energy unless given)."""
    campaign = Campaign(out, (2.0,), (1,), PlaneSetup(), NEVER_RUN, protocol="bisection")
    recorded = campaign.describe() | {"kind": "plane", "profile": {"engine": "liggghts"}}
    if stop_energy is None:
        del recorded["setup"]["stop_energy"]
    else:
        recorded["setup"]["stop_energy"] = stop_energy
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "campaign.json", recorded)


def test_a_folder_from_before_the_rule_is_resumed_only_as_translational(tmp_path):
    out = tmp_path / "c"
    _old_folder(out)
    total = Campaign(out, (2.0,), (1,), PlaneSetup(), NEVER_RUN, protocol="bisection")
    with pytest.raises(ConfigError) as info:
        total._check_folder()
    assert str(info.value) == (f"campaign folder {out.resolve()} holds runs stopped on translational kinetic energy, "
                               "not total: give --stop-energy translational to resume it, or use another --out")
    Campaign(out, (2.0,), (1,), PlaneSetup(stop_energy="translational"), NEVER_RUN, protocol="bisection")._check_folder()
    # a folder that recorded its rule keeps that one
    _old_folder(out, "total")
    total._check_folder()
    with pytest.raises(ConfigError, match="holds runs stopped on total kinetic energy, not translational: give "
                                          "--stop-energy total"):
        Campaign(out, (2.0,), (1,), PlaneSetup(stop_energy="translational"), NEVER_RUN,
                 protocol="bisection")._check_folder()


def test_the_cli_refuses_to_resume_with_another_rule_in_one_line(tmp_path, capsys):
    out = tmp_path / "c"
    _old_folder(out)
    argv = ["dem", "plane", "--R", "2", "--out", str(out), "--binary", "true", "--protocol", "bisection"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("granflow: error: campaign folder") \
        and "give --stop-energy translational to resume it" in err[0], err
    assert not (out / "results").exists()
    recorded = json.loads((out / "campaign.json").read_text())
    assert "stop_energy" not in recorded["setup"]  # the refusal wrote nothing


@pytest.mark.parametrize("option, message", [
    (["--stop-energy", "rotational"], "argument --stop-energy: invalid choice: 'rotational' (choose from 'total', "
                                      "'translational')"),
    (["--stop-energy"], "argument --stop-energy: expected one argument"),
])
def test_the_option_is_checked_as_parsed(tmp_path, capsys, option, message):
    assert main(["dem", "plane", "--R", "2", "--out", str(tmp_path / "c"), "--binary", "true", *option]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("granflow: error:") and message in err[0], err
    assert not (tmp_path / "c").exists()


def test_the_option_reaches_the_set_up(tmp_path, monkeypatch):
    """`--stop-energy` builds the campaign's set-up (the run itself is replaced: nothing starts)."""
    seen = {}

    def fake_run(self, workers=None, **kwargs):
        seen["setup"] = self.setup
        return []

    monkeypatch.setattr(Campaign, "run", fake_run)
    for argv, expected in (([], "total"), (["--stop-energy", "translational"], "translational")):
        assert main(["dem", "plane", "--R", "2", "--out", str(tmp_path / "c"), "--binary", "true", *argv]) == 0
        assert seen["setup"].stop_energy == expected


# --------------------------------------------------------------------------------------------------
# Tiny real probes: kpg from the thermo columns (R = 2 on 6 d x 6 d, 0.1 s at 29 deg, still flowing)

TINY = PlaneSetup(thickness=2.0, length=6.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=0.05,
                  dwell=0.1, max_dwell=0.1)


def test_kpg_counts_what_the_rule_says(tmp_path, engine_profile):
    profile = engine_profile
    prep = PREPARE.execute(TINY, tmp_path / "prepare", profile)
    mgd = TINY.density * math.pi / 6 * TINY.diameter ** 3 * TINY.gravity * TINY.diameter
    for stop_energy, weight in (("translational", 0.0), ("total", 1.0)):
        setup = PlaneSetup(**{**TINY.to_dict(), "stop_energy": stop_energy})
        folder = tmp_path / stop_energy
        run = PROBE.execute(setup, folder, profile, theta=29.0, restart_in=prep["restart"], dwell=setup.dwell)
        kef, ker, kpg = (np.concatenate([block[name] for block in run.thermo]) for name in ("kef", "ker", "kpg"))
        # kpg = (kef + w ker) / (N m g d), N the flowing grains; to the thermo output's 8 printed digits
        np.testing.assert_allclose(kpg, (kef + weight * ker) / (prep["n_grains"] * mgd), rtol=1e-6, atol=1e-14)
        # the rules differ here: the layer flows and spins (ker more than 1 % of the total, every line)
        assert np.all(kpg > TINY.ke_stop) and np.all(ker > 0.01 * (kef + ker))
        assert json.loads((folder / "params.json").read_text())["deck"]["rot_weight"] == int(weight)
    # a probe (the bisection's unit) records the rule in its set-up's run: its stop test reads this kpg
    p = probe(PlaneSetup(**{**TINY.to_dict(), "stop_energy": "translational"}), tmp_path / "probe", 29.0,
              prep["restart"], profile)
    assert not p.stopped and p.ke_final > TINY.ke_stop
