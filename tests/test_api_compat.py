"""Every parameter of the release before issue 19 still works, with a DeprecationWarning where it moved.

The old signatures are read from ``tests/data/signatures_2cfbe85.json`` (written from that release by
``tests/data/public_signatures.py``); each removed keyword and each argument that was positional is passed
the old way, to the real function with real arguments, and must run (no ``TypeError``) and warn.
"""

import inspect
import json
import pathlib
import warnings

import numpy as np
import pytest

import lqempc as lq

OLD = json.loads((pathlib.Path(__file__).parent / "data" / "signatures_2cfbe85.json").read_text())


@pytest.fixture(scope="module")
def values():
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    return {"prob": prob, "steady_state": ss, "lqa": lqa, "N": 3, "scheme": "iii", "x0": np.array([0.45, 0.55]),
            "steps": 2, "initial_states": [[0.45, 0.55]], "N_values": [1], "horizons": (4, 8), "N_max": 3,
            "executor": None, "store": None, "solver": "clarabel", "ipopt_options": {"tol": 1e-10},
            "sqp_options": {"max_iter": 40}, "storage": None, "newton": True, "method": "clarabel"}


def _target(name: str):
    """The current callable of a recorded name, and whether it is a constructor."""
    if "." in name:
        cls, meth = name.split(".")
        obj = getattr(lq, cls)
        return (obj, True) if meth == "__init__" else (getattr(obj, meth), False)
    return getattr(lq, name), False


def _cases():
    for name, params in sorted(OLD.items()):
        if name.split(".")[0] not in lq.__all__:
            continue
        fn, _ = _target(name)
        new = inspect.signature(fn.__init__ if inspect.isclass(fn) else fn).parameters
        wrapped = getattr(fn.__init__ if inspect.isclass(fn) else fn, "__wrapped__", None)
        inner = inspect.signature(wrapped).parameters if wrapped is not None else new
        for p in params:
            if p["name"] in ("self", "cls") or p["name"].startswith("_") or p["kind"].startswith("VAR_"):
                continue
            gone = p["name"] not in inner
            moved = (p["kind"] == "POSITIONAL_OR_KEYWORD" and not gone
                     and inner[p["name"]].kind is inspect.Parameter.KEYWORD_ONLY)
            if gone or moved:
                yield name, p["name"], "keyword" if gone else "position", [
                    q["name"] for q in params if q["kind"] in ("POSITIONAL_OR_KEYWORD", "POSITIONAL_ONLY")
                    and q["name"] not in ("self", "cls")]


CASES = list(_cases())


def test_every_old_callable_is_still_public():
    for name in OLD:
        top = name.split(".")[0]
        if top in lq.__all__:
            fn, _ = _target(name)
            assert callable(fn), name


def test_the_cases_were_found():
    """The walk finds what changed since that release (so the test below is not empty)."""
    kinds = {(n, p) for n, p, *_ in CASES}
    assert ("LQOCPSolver.__init__", "solver") in kinds and ("solve_ocp", "steady_state") in kinds
    assert len(CASES) >= 15


@pytest.mark.parametrize("name,param,how,positional", CASES, ids=[f"{c[0]}:{c[1]}" for c in CASES])
def test_old_spelling_works_with_a_warning(values, name, param, how, positional):
    fn, _ = _target(name)
    if name.endswith(".__init__") or "." not in name:
        call = fn
    else:
        pytest.skip("methods need an instance; none of the old ones changed")  # pragma: no cover
    if how == "keyword":
        args = [values[q] for q in positional if q != param]
        kwargs = {param: values[param]}
        if param == "solver" and name == "solve_lq_ocp":
            args = args[:4]
    else:
        upto = positional.index(param) + 1
        args, kwargs = [values[q] for q in positional[:upto]], {}
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        call(*args, **kwargs)
    dep = [x for x in w if issubclass(x.category, DeprecationWarning)]
    assert dep, f"{name}: passing {param} the old way gave no DeprecationWarning"
    said = param if how == "keyword" else "by position"
    assert any(said in str(x.message) for x in dep), [str(x.message) for x in dep]


API = json.loads((pathlib.Path(__file__).parent / "data" / "api_c23a4ef.json").read_text())


def test_every_name_of_the_last_release_is_still_public():
    """``lqempc.__all__`` of the last release (recorded in ``tests/data/api_c23a4ef.json`` from its
    ``__init__.py`` by git) is still importable as ``lqempc.X``, and still listed."""
    missing = [n for n in API["__all__"] if not hasattr(lq, n)]
    assert not missing
    assert set(API["__all__"]) <= set(lq.__all__)


def test_every_module_path_of_the_last_release_still_imports():
    """Every module path of the last release imports in a fresh interpreter: a moved one with a
    DeprecationWarning that names its new path, as the very module object of that path (whose own name and
    spec are untouched), and as an attribute of ``lqempc`` too; a path that did not move without a warning."""
    import subprocess
    import sys

    code = """
import importlib, json, sys, warnings
out = {}
for old in json.loads(sys.argv[1]):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        m = importlib.import_module(old)
    dep = [str(x.message) for x in w if issubclass(x.category, DeprecationWarning) and old in str(x.message)]
    out[old] = {"name": m.__name__, "spec": m.__spec__.name, "warned": dep,
                "same": sys.modules[m.__name__] is m}
print(json.dumps(out))
"""
    r = subprocess.run([sys.executable, "-c", code, json.dumps(API["modules"])], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout)
    from lqempc._legacy import new_path

    moved = 0
    for old in API["modules"]:
        g, new = got[old], new_path(old)
        if new is None:
            assert g["name"] == old and not g["warned"], old
            continue
        moved += 1
        assert g["name"] == new and g["spec"] == new and g["same"], (old, g)
        assert len(g["warned"]) == 1 and f"import {new}" in g["warned"][0], (old, g)
    assert moved >= 55  # the flat modules of the last release, and the riccati package's six
    with pytest.warns(DeprecationWarning, match="lqempc.core.cache"):
        import importlib

        import lqempc

        sys.modules.pop("lqempc.cache", None)
        lqempc.__dict__.pop("cache", None)
        assert lqempc.cache is importlib.import_module("lqempc.core.cache")
