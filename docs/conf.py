"""Sphinx configuration of the lqempc documentation site.

Build with ``python -m sphinx -W -b html docs docs/_build/html``; every
notebook under ``tutorials/`` is executed during the build (myst-nb).
"""

import os
from importlib.metadata import version as _version

project = "lqempc"
author = "the lqempc authors"
copyright = "2026, the lqempc authors"
release = _version("lqempc")
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
]

# API reference: one autosummary page per public name of lqempc.__all__.
autosummary_generate = True
autosummary_imported_members = False
autodoc_typehints = "none"          # the numpydoc Parameters section carries the types
numpydoc_show_class_members = False  # dataclass fields are documented in Attributes
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# Notebooks: executed at every build, a failing cell fails the build.
nb_execution_mode = "force"
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath"]

# MathJax 3 from Sphinx's default CDN; LQEMPC_MATHJAX points a build at a
# local copy (e.g. .../mathjax/es5/tex-chtml.js) for reading offline.
if os.environ.get("LQEMPC_MATHJAX"):
    mathjax_path = os.environ["LQEMPC_MATHJAX"]

source_suffix = {".rst": "restructuredtext", ".ipynb": "myst-nb", ".md": "myst-nb"}
exclude_patterns = ["_build", "**.ipynb_checkpoints", "jupyter_execute"]
templates_path = ["_templates"]

html_theme = "pydata_sphinx_theme"
html_title = f"lqempc {release}"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
html_static_path = ["_static"]
html_css_files = ["lqempc.css"]
html_sidebars = {"**": []}          # no empty left column: wider code cells
