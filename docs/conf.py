"""Sphinx configuration of the granflow documentation.

The build needs no network: no intersphinx, no remote images, no extension that fetches anything.
The test suite builds it with warnings as errors (tests/test_docs.py).
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
# The package is normally installed (editable) in the environment; the source tree comes first so a
# build from a bare checkout documents the code beside it.
sys.path.insert(0, os.path.join(HERE, "..", "src"))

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
]

# MathJax is loaded by the reader's browser from the page, never at build time.
templates_path = []
exclude_patterns = ["_build"]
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
