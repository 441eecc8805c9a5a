"""Write docs/api/: one page per module of granflow, and the index that groups them.

Run it after adding, renaming or removing a module: ``python docs/api_pages.py``. With ``--check`` it
writes nothing and exits 1 if a page is missing, stale or different (tests/test_docs.py runs that).
A module not named in GROUPS is listed under "DEM" if it is one, else under "Other modules".
"""

import pathlib
import pkgutil
import sys

import granflow

API = pathlib.Path(__file__).resolve().parent / "api"

GROUPS = {
    "The model": ["granflow", "granflow.parameters", "granflow.constants", "granflow.cooperativity",
                  "granflow.energy", "granflow.angles", "granflow.dynamics"],
    "Continuum model": ["granflow.continuum", "granflow.continuum.solver", "granflow.continuum.closures",
                        "granflow.continuum.analytic", "granflow.continuum.scenarios", "granflow.continuum.dem",
                        "granflow.continuum.io", "granflow.continuum.figures", "granflow.continuum.cli"],
    "Data and fitting": ["granflow.measurements", "granflow.fitting", "granflow.friction", "granflow.report",
                         "granflow.datapath"],
    "Your own grains": ["granflow.study"],
    "Figures, tables and the command line": ["granflow.reproduce", "granflow.plotting", "granflow.tables",
                                             "granflow.cli"],
    "DEM": ["granflow.dem", "granflow.dem.engine", "granflow.dem.lammps", "granflow.dem.templates",
            "granflow.dem.deck", "granflow.dem.material", "granflow.dem.bed", "granflow.dem.plane", "granflow.dem.heap",
            "granflow.dem.campaign", "granflow.dem.analysis", "granflow.dem.parsers", "granflow.dem.files",
            "granflow.dem.errors", "granflow.dem.compare", "granflow.dem.cli"],
    "Internals": ["granflow.checks", "granflow.units", "granflow.files"],
    "Other modules": [],
}

#: Packages whose page shows the package docstring only: their names are documented on their modules' pages.
DOCSTRING_ONLY = {
    "granflow": [
        "",
        "The package re-exports the model's main functions and classes; each is documented on its own",
        "module's page (:mod:`granflow.angles`, :mod:`granflow.energy`, :mod:`granflow.cooperativity`,",
        ":mod:`granflow.parameters`).",
    ],
    "granflow.dem": [],
}

INTRO = [
    "API reference",
    "=============",
    "",
    "One page per module, generated from the docstrings. The names most used are also importable from the",
    "package itself (``import granflow as gf; gf.critical_angles(...)``): see :doc:`granflow`.",
    "",
]


def modules():
    """Every public module of granflow, the package itself included (not ``_private`` ones, nor
    ``__main__``, which only runs the command)."""
    names = ["granflow"] + [m.name for m in pkgutil.walk_packages(granflow.__path__, "granflow.")]
    return sorted(n for n in names if not any(part.startswith("_") for part in n.split(".")))


def _group_of(name):
    for group, members in GROUPS.items():
        if name in members:
            return group
    return "DEM" if name.startswith("granflow.dem.") else "Other modules"


def pages():
    """The wanted content of docs/api/, as {file name: text}."""
    present = modules()
    out = {}
    for name in present:
        title = f"``{name}``"
        lines = [title, "=" * len(title), "", f".. automodule:: {name}"]
        if name in DOCSTRING_ONLY:
            lines += ["   :no-members:", *DOCSTRING_ONLY[name]]
        out[f"{name}.rst"] = "\n".join(lines) + "\n"
    index = list(INTRO)
    for group, members in GROUPS.items():
        listed = [m for m in members if m in present]
        listed += sorted(m for m in present if m not in sum(GROUPS.values(), []) and _group_of(m) == group)
        if not listed:
            continue
        index += [group, "-" * len(group), "", ".. toctree::", "   :maxdepth: 1", "", *(f"   {m}" for m in listed), ""]
    out["index.rst"] = "\n".join(index)
    return out


def main(argv):
    check = "--check" in argv
    wanted = pages()
    existing = {p.name for p in API.glob("*.rst")}
    differ = sorted(n for n, text in wanted.items() if not (API / n).is_file() or (API / n).read_text() != text)
    stale = sorted(existing - set(wanted))
    if check:
        if differ or stale:
            print(f"docs/api is out of date (run python docs/api_pages.py): differ {differ}, stale {stale}")
            return 1
        return 0
    API.mkdir(exist_ok=True)
    for name in differ:
        (API / name).write_text(wanted[name])
    for name in stale:
        (API / name).unlink()
    print(f"docs/api: wrote {len(differ)}, removed {len(stale)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
