"""The evaluation layer: composed and expanded stage derivatives agree; compiled code is cached and rebuilt."""

import os
import subprocess
import sys
import textwrap

import casadi as ca
import numpy as np
import pytest

import lqempc as lq
from lqempc.core import compiled as cc
from lqempc.model.evaluation import COMPOSE_METHODS, ComposedStages, ExpandedStages


def _composable():
    out = []
    for name, factory in lq.models.ZOO.items():
        prob = factory()
        if prob.continuous is not None and prob.continuous.get("method") in COMPOSE_METHODS:
            out.append(name)
    return out


COMPOSABLE = _composable()


def test_the_zoo_has_composable_models():
    assert {"van_de_vusse", "jacketed_cstr"} <= set(COMPOSABLE)


@pytest.mark.parametrize("name", COMPOSABLE)
def test_composed_equals_expanded_on_the_zoo(name):
    """f, ℓ, [f_x f_u], ∇ℓ, h, h_z and the Hessian of σℓ + λᵀf + μᵀh, composed from the substeps and
    written out in SX, at random points of the box: equal to round-off."""
    prob = lq.models.ZOO[name]()
    comp = prob.replace(evaluation="compose")
    lo, hi = prob.sampling_box()
    rng = np.random.default_rng(3)
    B = 5
    Z = lo + (0.1 + 0.8 * rng.random((B, lo.size))) * (hi - lo)
    X, U = Z[:, :prob.nx], Z[:, prob.nx:]
    LAM, MU = rng.normal(size=(B, prob.nx)), rng.random((B, prob.nh))
    a = ExpandedStages(prob).second(X, U, LAM, MU, 0.7)
    b = ComposedStages(comp).second(X, U, LAM, MU, 0.7)
    for k in ("F", "J", "ell", "G", "h", "hz", "H"):
        A, Bv = getattr(a, k), getattr(b, k)
        scale = max(1.0, float(np.abs(A).max(initial=0.0)))
        np.testing.assert_allclose(Bv, A, atol=1e-10 * scale, err_msg=f"{name}: {k}")


def test_compose_needs_an_explicit_scheme_of_from_ode():
    with pytest.raises(lq.ModelError, match="explicit scheme"):
        lq.models.cstr().replace(evaluation="compose")
    with pytest.raises(lq.ModelError, match="explicit scheme"):
        lq.models.bailey().replace(evaluation="compose")  # collocation
    with pytest.raises(lq.ModelError, match="evaluation must be"):
        lq.EconomicOCP.from_ode(lambda x, u: -x + u, lambda x, u: x[0] ** 2, 1, 1, 0.1, evaluation="fast")


def test_auto_composes_large_maps_only():
    assert lq.models.van_de_vusse().evaluation == "expand"
    assert lq.models.distillation_column().evaluation == "compose"
    assert lq.models.distillation_column(evaluation="expand").evaluation == "expand"


def test_a_composed_model_survives_pickling():
    import pickle

    prob = lq.models.distillation_column(steps=3, evaluation="compose")
    again = pickle.loads(pickle.dumps(prob))
    assert again.evaluation == "compose" and again.continuous["method"] == "rk4" and "ode" not in again.continuous
    x = np.concatenate([np.linspace(0.02, 0.98, 41), np.full(41, 0.5)])
    np.testing.assert_array_equal(np.array(again.f(x, [2.7, 3.2])), np.array(prob.f(x, [2.7, 3.2])))


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("LQEMPC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("LQEMPC_COMPILE", raising=False)
    return tmp_path / "cache"


def _fn(name, k=1.0):
    x = ca.SX.sym("x", 3)
    return ca.Function(name, [x], [ca.sin(x) * x[0] * k, ca.jacobian(ca.sin(x) * x[0] * k, x)])


@pytest.mark.skipif(cc.compiler() is None, reason="no C compiler on this machine")
def test_compiled_is_cached_and_a_change_rebuilds(cache_dir):
    before = dict(cc.COMPILES)
    f = _fn("lqempc_test_cache")
    g = cc.compiled(f)
    assert g.class_name() == "External" and cc.COMPILES.get("lqempc_test_cache", 0) == before.get(
        "lqempc_test_cache", 0) + 1
    x = [0.3, -1.2, 2.0]
    for a, b in zip(g(x), f(x)):
        np.testing.assert_allclose(np.array(a), np.array(b), atol=1e-15)
    n = cc.COMPILES["lqempc_test_cache"]
    cc.compiled(_fn("lqempc_test_cache"))  # the same graph: loaded from the cache
    assert cc.COMPILES["lqempc_test_cache"] == n
    h = cc.compiled(_fn("lqempc_test_cache", k=2.0))  # another graph: compiled anew, never the stale one
    assert cc.COMPILES["lqempc_test_cache"] == n + 1
    np.testing.assert_allclose(np.array(h(x)[0]), 2 * np.array(f(x)[0]), atol=1e-15)
    assert list(cache_dir.rglob("*.so"))


def test_no_compiler_falls_back_with_one_line(cache_dir, monkeypatch):
    monkeypatch.setattr(cc, "compiler", lambda: None)
    f = _fn("lqempc_test_nocc")
    with pytest.warns(RuntimeWarning, match="no C compiler found"):
        g = cc.compiled(f, enabled=True)
    assert g is f


def test_the_switch_turns_compiling_off(cache_dir, monkeypatch):
    monkeypatch.setenv("LQEMPC_COMPILE", "0")
    f = _fn("lqempc_test_off")
    assert not cc.compile_enabled() and cc.compiled(f) is f


def test_compiled_and_uncompiled_give_the_same_solutions(tmp_path):
    """The column's steady state and a cold scheme (iii) OCP at N = 3 (3 RK4 substeps), in two processes: with
    the right-hand side compiled and without (LQEMPC_COMPILE=0)."""
    script = textwrap.dedent("""
        import sys, numpy as np, lqempc as lq
        from lqempc.models.distillation import nominal_guess
        prob = lq.models.distillation_column(steps=15, evaluation="compose")
        ss = lq.solve_steady_state(prob, initial_guesses=[nominal_guess(prob)])
        x0 = ss.x.copy(); x0[41:] *= 1.02
        sol = lq.solve_ocp(prob, x0, 3, "iii", steady_state=ss)
        np.save(sys.argv[1], np.concatenate([[ss.cost, sol.cost], ss.u, sol.u.ravel()]))
    """)
    path = tmp_path / "run.py"
    path.write_text(script)
    out = {}
    for flag in ("1", "0"):
        env = {**os.environ, "LQEMPC_COMPILE": flag, "LQEMPC_CACHE_DIR": str(tmp_path / "cache")}
        r = subprocess.run([sys.executable, str(path), str(tmp_path / f"r{flag}.npy")], env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        out[flag] = np.load(tmp_path / f"r{flag}.npy")
    np.testing.assert_allclose(out["1"], out["0"], rtol=1e-9, atol=1e-9)
