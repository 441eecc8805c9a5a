"""pvlib-style references (issue 9, "The house"): each physics function of the model cites the paper
in a References section (its equation where the paper has one), the maths in Notes, and the deliberate
departures from the paper are stated in Notes.

The sections are read with numpydoc's own parser, so a section that numpydoc would not render (a
misspelt heading, a wrong underline) does not count.
"""

import inspect
import re

import pytest
from numpydoc.docscrape import FunctionDoc

from granflow import angles, cooperativity, dynamics, energy, units

#: Public functions of the model's modules that are not physics (lookups, messages, dispatch helpers).
NOT_PHYSICS = {"no_solution_reason", "resolve_ansatz", "n_flu_bulk"}
#: Forms the paper does not write as an equation (the alternatives of its Supplementary Fig. S1).
NO_EQUATION = {"n_flu_tanh", "n_flu_rational", "n_flu_algebraic"}
#: Thin wrappers whose maths is that of the function they call, not their own (their Notes would repeat it).
NO_NOTES = {"n_flu", "cooperative_length"}


def physics_functions():
    for module in (angles, energy, cooperativity, dynamics):
        for name, obj in vars(module).items():
            if (inspect.isfunction(obj) and obj.__module__ == module.__name__ and not name.startswith("_")
                    and name not in NOT_PHYSICS):
                yield f"{module.__name__}.{name}", obj


def test_the_list_is_not_empty():
    names = {name.rsplit(".", 1)[1] for name, _ in physics_functions()}
    assert {"theta_sed", "theta_ero", "critical_angles", "barrier_energy", "kinetic_gain", "n_flu_exponential",
            "grain_cycles", "layer_evolution"} <= names
    assert NOT_PHYSICS.isdisjoint(names) and (NO_EQUATION | NO_NOTES) <= names


@pytest.mark.parametrize("name, function", list(physics_functions()))
def test_each_physics_function_cites_the_paper(name, function):
    doc = FunctionDoc(function)
    references = " ".join(" ".join(doc["References"]).split())
    assert "Soulard" in references and "microscopic picture of erosion and sedimentation" in references, (
        f"{name}: no References section citing the paper")
    short = name.rsplit(".", 1)[1]
    if short not in NO_EQUATION:
        assert re.search(r"Eqs?\. \(\d", inspect.getdoc(function)), f"{name}: names no equation of the paper"
    if short not in NO_NOTES:
        assert doc["Notes"], f"{name}: the maths belongs in a Notes section"


def test_the_departures_from_the_paper_are_stated_in_notes():
    notes = " ".join(" ".join(FunctionDoc(angles.critical_angle)["Notes"]).split())
    assert "Departures from the paper, deliberate" in notes
    assert "R is counted vertically" in notes  # the thickness convention
    assert "theta_heap" in notes and "theta_ero" in notes  # which angle the heap is compared with
    # and the one conversion of thicknesses says what it converts and why
    text = " ".join(inspect.getdoc(units.vertical_thickness).split())
    assert "counted vertically" in text and "R_vertical = h_normal / cos(theta)" in text
