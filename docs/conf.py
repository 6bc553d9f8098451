"""Sphinx configuration of the vrs-symbolic documentation (``sphinx-build -W docs docs/_build``)."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

from vrs_symbolic import __version__  # noqa: E402

project = "vrs-symbolic"
author = "vrs-symbolic contributors"
copyright = "2024-2026, vrs-symbolic contributors"
release = version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "numpydoc",
    "sphinx.ext.viewcode",
]

# numpydoc: the docstrings are numpydoc; class member tables are listed explicitly in api.rst
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
autodoc_typehints = "none"  # the types are in the numpydoc Parameters sections
autodoc_member_order = "bysource"
autodoc_default_options = {"undoc-members": False}

exclude_patterns = ["_build"]
html_theme = "alabaster"
html_static_path = ["_static"]
html_theme_options = {
    "description": "CasADi design, verification, tuning and C export of virtual-rigid-structure controllers",
    "page_width": "1100px",
    "sidebar_width": "240px",
}
