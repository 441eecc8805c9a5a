"""What the decks hand the engine: material values, gravity's direction and sign, rolling models.

Engine-free tests read the resolved decks and the recorded logs in tests/data; the `liggghts` ones read
the commands the engine actually ran (its log echoes each command with the variables substituted).
"""

import dataclasses
import math
import pathlib

import numpy as np
import pytest

from granflow.dem.deck import deck_includes, resolve_deck
from granflow.dem.heap import HEAP, HeapSetup
from granflow.dem.parsers import echoed_commands, parse_dump
from granflow.dem.plane import PREPARE, PROBE, PlaneSetup, prepare, probe

DATA = pathlib.Path(__file__).parent / "data"


def material_of(commands):
    """Material values and contact model from the fix and pair_style commands the engine ran."""
    out = {}
    for words in commands:
        if words[0] == "fix" and words[3] == "property/global":
            values = {float(v) for v in words[7 if words[5] == "peratomtypepair" else 6:]}
            assert len(values) == 1, words  # one value for every type (pair): flowing and glued alike
            out[words[4]] = values.pop()
        if words[0] == "pair_style" or (words[0] == "fix" and words[3] == "wall/gran"):
            out.setdefault("rolling_models", set()).add(words[words.index("rolling_friction") + 1])
        if words[0] == "timestep":
            out["dt"] = float(words[1])
    return out


def expected_material(setup):
    return {"youngsModulus": setup.youngs, "poissonsRatio": setup.poisson, "coefficientRestitution": setup.restitution,
            "coefficientFriction": setup.friction, "coefficientRollingFriction": setup.rolling,
            "rolling_models": {setup.rolling_model}, "dt": setup.dt}


def gravity_of(commands):
    """(magnitude, unit vector) of the last `fix ... gravity` the engine ran."""
    words = [w for w in commands if w[0] == "fix" and w[3] == "gravity"][-1]
    vector = np.array([float(v) for v in words[6:9]])
    return float(words[4]), vector / np.linalg.norm(vector)


def test_recorded_runs_used_the_papers_material():
    """The paper's Supplementary Materials: E = 1 MPa, nu = 0.45, e = 0.5, mu = 0.5, mu_r = 0.01."""
    for log in ("prepare.log", "probe.log"):
        assert material_of(echoed_commands(DATA / log)) == expected_material(PlaneSetup())


def test_recorded_probe_tilts_gravity_down_the_slope():
    """Gravity at theta: g (sin theta, 0, -cos theta): downslope is +x, the bed's normal +z."""
    commands = echoed_commands(DATA / "probe.log")
    theta = [float(w[3]) for w in commands if w[:2] == ["variable", "theta"]][0]
    g, direction = gravity_of(commands)
    assert g == 9.81
    t = math.radians(theta)
    np.testing.assert_allclose(direction, [math.sin(t), 0.0, -math.cos(t)], atol=1e-12)


def test_resolved_deck_carries_the_setups_material():
    """Every stage's deck and its shared includes: the values given, no copy of the material block."""
    setup = PlaneSetup(youngs=2e6, poisson=0.3, restitution=0.6, friction=0.4, rolling=0.02, rolling_model="cdt")
    heap = HeapSetup(**{k: getattr(setup, k) for k in ("youngs", "poisson", "restitution", "friction", "rolling",
                                                       "rolling_model")})
    for template, s, context in ((PREPARE, setup, {}), (PROBE, setup, {"theta": 20.0}), (HEAP, heap, {})):
        name = template.deck_for("liggghts")
        variables = template.variables(s, **context)
        deck = resolve_deck(name, variables)
        assert "include         material.in" in deck and "property/global" not in deck
        material = deck_includes(name)["material.in"]
        lines = {f"variable {k} index {v:.10g}" if isinstance(v, float) else f"variable {k} index {v}"
                 for k, v in variables.items()}
        assert lines <= set(deck.splitlines())
        assert variables["youngs"] == 2e6 and variables["rolling_model"] == "cdt" and variables["friction"] == 0.4
        assert "coefficientRollingFriction peratomtypepair 2 ${rolling}" in material


# --------------------------------------------------------------------------------------------------
# Real runs

TINY = PlaneSetup(thickness=2.0, length=8.0, width=6.0, settle_time=0.1, kick_time=0.03, flow_time=0.05, dwell=0.5)


@pytest.mark.liggghts
@pytest.mark.parametrize("model", ["epsd2", "cdt"])
def test_every_runnable_rolling_model_runs_with_the_material_asked(tmp_path, model):
    """A real preparation with non-default material values: the engine ran exactly those."""
    setup = dataclasses.replace(TINY, youngs=2e6, poisson=0.3, restitution=0.6, friction=0.4, rolling=0.02,
                                rolling_model=model, settle_time=0.03, kick_time=0.01, flow_time=0.02)
    info = prepare(setup, tmp_path)
    assert material_of(echoed_commands(tmp_path / "log.liggghts")) == expected_material(setup)
    assert info["n_grains"] == setup.n_grains


@pytest.mark.liggghts
def test_gravity_pulls_down_and_down_the_slope(tmp_path):
    """Settled at 0 deg, the grains lie on the base (gravity -z); flowing at 30 deg, they move to +x."""
    info = prepare(TINY, tmp_path / "prepare")
    d = TINY.diameter
    settled = parse_dump(tmp_path / "prepare" / "settled.dump")[-1]["columns"]
    z = settled["z"] / d
    assert z.min() > 0.5 - 0.05  # on the base or, in its holes, on the floor (a centre at 0.5 d): not through
    assert z.max() < 1.5 + TINY.thickness * 1.6  # fallen from the loose pour, not floating up
    ran = echoed_commands(tmp_path / "prepare" / "log.liggghts")
    assert ["variable", "gz", "equal", "-cos(v_th*PI/180)"] in ran and ["variable", "th", "equal", "30"] in ran
    flowing = parse_dump(tmp_path / "prepare" / "flowing.dump")[-1]["columns"]
    vx, vy, vz = (float(np.mean(flowing[k])) for k in ("vx", "vy", "vz"))
    assert vx > 0.01 and abs(vy) < 0.2 * vx and abs(vz) < 0.2 * vx  # [m/s]: along +x, in the plane
    steep = probe(TINY, tmp_path / "p40", 40.0, info["restart"], dwell=0.2)
    ran = echoed_commands(tmp_path / "p40" / "log.liggghts")
    np.testing.assert_allclose(gravity_of(ran)[1], [math.sin(math.radians(40)), 0, -math.cos(math.radians(40))],
                               atol=1e-12)
    assert not steep.stopped
