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

# MathJax 4 from the jsDelivr CDN, whatever Sphinx's own default (Sphinx 9's is
# this address; earlier ones load MathJax 3).  For reading offline,
# LQEMPC_MATHJAX points a build at a local copy from `npm install mathjax@4`,
# e.g. $PWD/node_modules/mathjax/tex-mml-chtml.js; MathJax 4 then loads its
# fonts from the @mathjax folder beside it instead of the CDN.
mathjax_path = "https://cdn.jsdelivr.net/npm/mathjax@4/tex-mml-chtml.js"
# a display formula wider than the page breaks into lines instead of scrolling
mathjax4_config = {"output": {"displayOverflow": "linebreak"}}
if os.environ.get("LQEMPC_MATHJAX"):
    mathjax_path = os.environ["LQEMPC_MATHJAX"]
    if "://" not in mathjax_path:
        _fonts = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(mathjax_path))), "@mathjax")
        mathjax4_config["loader"] = {"paths": {"fonts": _fonts}}

source_suffix = {".rst": "restructuredtext", ".ipynb": "myst-nb", ".md": "myst-nb"}
# performance/ and validation/ hold the generated parts of two pages (included there, not pages of their own)
exclude_patterns = ["_build", "**.ipynb_checkpoints", "jupyter_execute", "performance/*", "validation/*"]
templates_path = ["_templates"]

html_theme = "pydata_sphinx_theme"
html_title = f"lqempc {release}"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
html_static_path = ["_static"]
html_css_files = ["lqempc.css"]
html_sidebars = {"**": []}          # no empty left column: wider code cells


# Combining marks (λ̄, μ̄, x̄, W̃) in code and outputs: a monospace font often
# draws the mark beside the letter instead of over it.  Each letter with its
# marks inside <pre> and <code> gets a span whose font composes them (lqempc.css).
import re as _re

_COMB = _re.compile(r"([^\s<>&;])([\u0300-\u036f]+)")
_REGION = _re.compile(r"(<(pre|code)\b[^>]*>)(.*?)(</\2>)", _re.S)


def _wrap_marks(html: str) -> str:
    def region(m):
        parts = _re.split(r"(<[^>]+>)", m.group(3))
        text = "".join(p if p.startswith("<") else _COMB.sub(r'<span class="lqempc-comb">\1\2</span>', p)
                       for p in parts)
        return m.group(1) + text + m.group(4)

    return _REGION.sub(region, html)


def _page_marks(app, pagename, templatename, context, doctree):
    if "body" in context:
        context["body"] = _wrap_marks(context["body"])


def setup(app):
    app.connect("html-page-context", _page_marks)
