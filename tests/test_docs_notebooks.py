"""The teaching material runs: tutorial notebooks execute, every public name has an example.

The doctests themselves are collected by pytest (``--doctest-modules`` on
``lqempc``, see pyproject.toml); the Sphinx build with ``-W`` runs in
``.ci/run``.
"""

import inspect
import pathlib

import nbformat
import pytest
from nbclient import NotebookClient

import lqempc as lq

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"
NOTEBOOKS = sorted((DOCS / "tutorials").glob("*.ipynb"))


def public_objects():
    for name in lq.__all__:
        obj = getattr(lq, name)
        if not inspect.ismodule(obj):
            yield name, obj
    for mod in (lq.models, lq.plotting):
        for name in mod.__all__:
            yield f"{mod.__name__.split('.')[-1]}.{name}", getattr(mod, name)


@pytest.mark.parametrize("name,obj", list(public_objects()), ids=lambda v: v if isinstance(v, str) else "")
def test_public_name_has_an_example(name, obj):
    doc = inspect.getdoc(obj) or ""
    assert "\nExamples\n--------\n" in doc and ">>> " in doc, f"{name} has no Examples section"


def test_the_tutorials_are_there():
    names = {p.stem for p in NOTEBOOKS}
    assert {"adjoint_invariance", "verify_assumptions", "stabilizing_horizons", "solutions"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_stored_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    stale = [i for i, c in enumerate(nb.cells)
             if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count"))]
    assert not stale, f"{path.name}: cells {stale} carry outputs; store notebooks cleared"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    code_cells = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.execution_count for c in code_cells)
    # every tutorial shows computed results, not just code
    assert sum(bool(c.outputs) for c in code_cells) >= len(code_cells) // 2


def test_every_public_name_is_in_the_api_reference():
    import re

    listed = set(re.findall(r"^\s{3}([A-Za-z_.]+)\s*$", (DOCS / "api.rst").read_text(), re.M))
    missing = [n for n in lq.__all__ if n not in listed]
    assert not missing, f"not in docs/api.rst: {missing}"
