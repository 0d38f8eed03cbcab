"""Sphinx configuration of flexase's documentation site (``sphinx-build -W docs OUT``)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

project = "flexase"
author = "the flexase developers"
copyright = "the flexase developers, BSD-3-Clause"

import flexase  # noqa: E402

release = version = flexase.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "flexase_pages",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "data/*.md"]
root_doc = "index"

autosummary_generate = False
autodoc_typehints = "none"
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
myst_heading_anchors = 4
myst_enable_extensions = ["dollarmath"]

html_theme = "pydata_sphinx_theme"
html_title = "flexase"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
html_static_path = []
