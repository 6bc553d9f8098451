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
    "sphinx.ext.intersphinx",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx.ext.viewcode",
    "sphinxarg.ext",  # the CLI reference, generated from the parser (sphinx-argparse)
]

# one page per public object (api.rst's autosummary tables; the stubs are generated in api/)
autosummary_generate = True
templates_path = ["_templates"]
# nitpicky: every cross-reference must resolve (the test builds with -W -n). The standard
# library's and numpy's types are named in the docstrings in plain words; the build reaches no
# network, so no online intersphinx inventories (the standard library's local one below, where
# python3-doc is installed): the names below are left as text.
nitpicky = True
nitpick_ignore_regex = [
    ("py:class", r"(numpy\.)?ndarray|array_like|array-like|casadi\..*|ca\..*|optional|default.*|callable"
                 r"|path-like|os\.PathLike|pathlib\..*|str|int|float|bool|dict|list|tuple|None|sequence.*|mapping.*"
                 r"|iterable.*|matplotlib\..*|numpy\..*|np\..*|dask\..*|distributed\..*|concurrent\..*|{.*}|.* of .*"
                 r"|shape.*|\(.*|.*\)|object|type|Any|Path-like|file-like|TextIO|.*_like|\d.*"),
    ("py:obj", r"(numpy|np|casadi|ca|matplotlib|os|pathlib)\..*"),
]

# intersphinx without the network: the standard library's inventory of Debian's python3-doc
# (.ci/run installs it), used only where the file exists; numpy's, casadi's and python-control's
# would need the network, so their names stay text (nitpick_ignore_regex above).
import glob  # noqa: E402

_PYTHON_INVENTORY = sorted(glob.glob("/usr/share/doc/python3.*/html/objects.inv"))  # the versioned folder
# the inventory's own version names the online pages it links to (python3.11 -> docs.python.org/3.11)
intersphinx_mapping = ({"python": ("https://docs.python.org/" + _PYTHON_INVENTORY[-1].split("/")[4][len("python"):],
                                   _PYTHON_INVENTORY[-1])} if _PYTHON_INVENTORY else {})

# numpydoc: the docstrings are numpydoc; class member tables are listed explicitly in api.rst
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
autodoc_typehints = "none"  # the types are in the numpydoc Parameters sections
autodoc_member_order = "bysource"
autodoc_default_options = {"undoc-members": False}

exclude_patterns = ["_build"]
html_theme = "furo"
html_title = f"vrs-symbolic {release}"
html_static_path = ["_static"]
html_css_files = ["wrap.css"]  # long code lines wrap instead of scrolling sideways

# "--path" stays two hyphens in the CLI reference and the prose (no en dashes)
smartquotes = False
