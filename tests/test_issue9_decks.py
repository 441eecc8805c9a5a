"""Decks share their common blocks by inclusion, not by copies (issue 9, "The house").

Every stage deck of each engine (plane prepare, probe, descent; heap; reduced heap) includes the shared
header.in, material.in and thermo.in, and none of them repeats what those blocks define: the atom style
and units (header), the material's property/global values and the pair style (material), the kinetic
energy computes (thermo). Engine-free: it reads the shipped templates and what the include resolver
finds for each.
"""

import pathlib
import re

import pytest

from granflow.dem.deck import deck_includes, template_text

DECKS = pathlib.Path(__file__).resolve().parents[1] / "src" / "granflow" / "dem" / "decks"
SHARED = ("header.in", "material.in", "thermo.in")
#: What only the shared blocks may define (a line starting so in a stage deck is a copy).
OWNED = {
    "header.in": (r"atom_style\s", r"units\s"),
    "material.in": (r"fix\s+\S+\s+all\s+property/global\s", r"pair_style\s", r"pair_coeff\s", r"timestep\s"),
    "thermo.in": (r"compute\s+kef\s", r"compute\s+ker\s", r"variable\s+kpg\s"),
}
ENGINES = {"liggghts": DECKS, "lammps": DECKS / "lammps"}


def stage_decks(engine):
    return sorted(p.name for p in ENGINES[engine].glob("*.in") if p.name not in SHARED)


def test_each_engine_has_the_same_stages():
    assert stage_decks("liggghts") == stage_decks("lammps")
    assert {"plane_prepare.in", "plane_probe.in", "heap.in", "heap_bed.in"} <= set(stage_decks("liggghts"))


@pytest.mark.parametrize("engine", sorted(ENGINES))
def test_stage_decks_include_the_shared_blocks_and_copy_none_of_them(engine):
    for name in stage_decks(engine):
        text = template_text(name, engine)
        assert set(SHARED) <= set(deck_includes(name, engine)), f"{engine} {name} lacks a shared include"
        for block, patterns in OWNED.items():
            for pattern in patterns:
                copied = [line for line in text.splitlines() if re.match(pattern, line.strip())]
                assert not copied, f"{engine} {name} repeats what {block} defines: {copied}"
    # and the shared blocks do define them (else the check above would pass on nothing)
    for block, patterns in OWNED.items():
        text = template_text(block, engine)
        for pattern in patterns:
            if engine == "lammps" and pattern.startswith(r"fix\s+\S+\s+all\s+property"):
                continue  # LAMMPS sets the material in the pair style's coefficients, not by fixes
            assert any(re.match(pattern, line.strip()) for line in text.splitlines()), (engine, block, pattern)
