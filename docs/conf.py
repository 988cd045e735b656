"""Sphinx configuration of globalcoop's documentation (built with warnings as errors by the test suite)."""

import globalcoop

project = "globalcoop"
author = "the globalcoop developers"
copyright = "2026, the globalcoop developers"
version = release = globalcoop.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
myst_heading_anchors = 3
autosummary_generate = False
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"  # the numpydoc Parameters sections give the types and shapes
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
intersphinx_mapping = {}  # offline builds: no inventories fetched

html_theme = "pydata_sphinx_theme"
html_title = "globalcoop"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
html_static_path = []
