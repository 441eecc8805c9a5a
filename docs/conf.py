"""Sphinx configuration of the granflow documentation.

The build needs no network: no intersphinx, no remote images, no extension that fetches anything.
The test suite builds it with warnings as errors (tests/test_docs.py).
"""

import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
# The package is normally installed (editable) in the environment; the source tree comes first so a
# build from a bare checkout documents the code beside it.
sys.path.insert(0, os.path.join(HERE, "..", "src"))
sys.path.insert(0, os.path.join(HERE, "_ext"))  # local directives: the command reference, the example pages

import granflow  # noqa: E402

project = "granflow"
author = "granflow contributors"
copyright = "granflow contributors"
version = granflow.__version__
release = granflow.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
    "granflow_docs",
]

# MathJax is loaded by the reader's browser from the page, never at build time.
templates_path = []
exclude_patterns = ["_build", "_ext"]
root_doc = "index"
language = "en"

# autodoc: members in source order, no import side effects beyond importing the modules.
autodoc_default_options = {
    "members": True,
    "member-order": "bysource",
}
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types and units
autoclass_content = "class"

# numpydoc: no autosummary tables of class members (they would need stub pages of their own).
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_static_path = []
html_theme_options = {"description": "erosion and sedimentation in dense granular flows", "fixed_sidebar": False}
html_show_sourcelink = False


# granflow's docstrings are plain text in numpydoc sections, and write an absolute value as |x| (for
# example "|E_n - E_inf| <= rtol |E_inf|"). reStructuredText reads |x| as a substitution reference and
# fails on it, so the bars are escaped before the docstring is parsed. Left alone: ``literals``,
# `roles`, :math:`...` and the bodies of ``.. math::`` blocks, where |x| is LaTeX's absolute value.
_LITERAL = re.compile(r"(``.+?``|:\w+:`[^`]*`|`[^`]*`_?)")
_BARS = re.compile(r"(?<![\\|])\|(?=[^\s|])([^|\n]*?[^\s|\\])\|(?![|_])")


def _escape_bars_in_text(line):
    parts = _LITERAL.split(line)
    return "".join(p if i % 2 else _BARS.sub(r"\\|\1\\|", p) for i, p in enumerate(parts))


def escape_absolute_values(app, what, name, obj, options, lines):
    math_indent = None
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if math_indent is not None:
            if not stripped or indent > math_indent:
                continue
            math_indent = None
        if stripped.startswith(".. math::"):
            math_indent = indent
            continue
        lines[i] = _escape_bars_in_text(line)


def setup(app):
    app.connect("autodoc-process-docstring", escape_absolute_values)
