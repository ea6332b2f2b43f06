"""The fused interior Newton iteration (lqempc.ocp.newton.fused) against the iteration-by-iteration path and Ipopt."""

import warnings

import numpy as np
import pytest

import lqempc as lq
from lqempc.ocp.newton.method import RiccatiNewton
from lqempc.ocp.newton.fused import FusedIteration
from lqempc.model.problem import Scheme

from test_ocp_newton import _h_model, tank3  # the same models as the stepwise path's tests

MODELS = {"cstr": lq.models.cstr, "chain8": lambda: lq.models.cstr_chain(4), "h": _h_model, "tank3": tank3}


def _pair(prob, N, scheme, ss):
    fused = RiccatiNewton(prob, N, scheme, ss)
    plain = RiccatiNewton(prob, N, scheme, ss)
    plain._fused = False  # the iteration-by-iteration path only
    assert fused.fused is not None and plain.fused is None
    return fused, plain


def _same(a, b):
    assert (a.success, a.status, a.iterations) == (b.success, b.status, b.iterations)
    for x, y in ((a.X, b.X), (a.U, b.U), (a.lam, b.lam)):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-11 * max(1.0, np.abs(y).max()))
    if a.success:
        assert a.cost == pytest.approx(b.cost, rel=1e-12, abs=1e-12)
        np.testing.assert_array_equal(a.active, b.active)


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("scheme", [Scheme.FREE, Scheme.LINEAR_PENALTY])
def test_fused_iteration_equals_the_stepwise_path(model, scheme, start_spy):
    """From cold starts (the steady state) and from perturbed solutions (warm starts of one step), the
    fused first iteration gives the stepwise path's result: same status, iterations and point."""
    prob = MODELS[model]()
    ss = lq.solve_steady_state(prob)
    N = 12
    fused, plain = _pair(prob, N, scheme, ss)
    kinds = start_spy("interior_start")
    rng = np.random.default_rng(3)
    span = np.maximum(np.abs(ss.x), 0.1)
    for trial in range(4):
        x0 = ss.x + 0.05 * span * rng.standard_normal(prob.nx)
        X, U = np.tile(ss.x, (N + 1, 1)), np.tile(ss.u, (N, 1))
        lam = None
        if trial % 2:  # a warm start: the solution from a nearby state, its first state moved
            ref = plain.solve(x0 + 1e-5 * span, X, U, None)
            assert ref.success, ref.status
            X, U, lam = ref.X, ref.U, ref.lam
        a, b = fused.solve(x0, X, U, lam), plain.solve(x0, X, U, lam)
        _same(a, b)
        assert a.success, a.status
    assert kinds.count("result") + kinds.count("continue") == 4  # the fused path was taken every time
    assert "result" in kinds


@pytest.mark.parametrize("model", ["cstr", "chain8"])
def test_fused_solutions_are_ipopts(model):
    """The closed loop of scheme (iii) (warm-started, every step through the fused iteration) against
    cold Ipopt solves of the same OCPs."""
    prob = MODELS[model]()
    ss = lq.solve_steady_state(prob)
    fast = lq.OCPSolver(prob, 15, "iii", steady_state=ss)
    ref = lq.OCPSolver(prob, 15, "iii", steady_state=ss, method="ipopt")
    x, guess = np.clip(ss.x + 0.2 * np.where(np.arange(prob.nx) % 2, -1, 1), prob.x_lb, prob.x_ub), None
    for _ in range(6):
        a, b = fast.solve(x, warm_start=guess), ref.solve(x)
        assert a.success and a.solver == "newton-riccati" and b.success
        np.testing.assert_allclose(a.u, b.u, atol=1e-7)
        np.testing.assert_allclose(a.lam, b.lam, atol=1e-6 * max(1.0, np.abs(b.lam).max()))
        assert a.cost == pytest.approx(b.cost, rel=1e-9)
        guess = lq.shift_solution(a)
        x = np.asarray(prob.f(x, a.u[0]), float).ravel()


def test_fused_start_hands_over_where_a_bound_becomes_active(start_spy):
    """An input bound near the steady state: the step's point violates it, so the fused iteration hands
    its iterate to the stepwise path, which takes the bound into the working set (as without fusion)."""
    base = lq.models.cstr()
    ss0 = lq.solve_steady_state(base)
    prob = lq.EconomicOCP(base.f, base.ell, base.nx, base.nu, x_bounds=(base.x_lb, base.x_ub),
                          u_bounds=(base.u_lb, np.array([ss0.u[0] + 0.5])))
    ss = lq.solve_steady_state(prob)
    N = 10
    fused, plain = _pair(prob, N, Scheme.LINEAR_PENALTY, ss)
    kinds = start_spy("interior_start")
    x0 = np.array([0.05, 0.95])
    X, U = np.tile(ss.x, (N + 1, 1)), np.tile(ss.u, (N, 1))
    a, b = fused.solve(x0, X, U, None), plain.solve(x0, X, U, None)
    _same(a, b)
    assert a.success and a.active.any()
    assert kinds == ["continue"]
    ipopt = lq.OCPSolver(prob, N, "iii", steady_state=ss, method="ipopt").solve(x0)
    np.testing.assert_allclose(a.U, ipopt.u, atol=1e-7)


def test_fused_start_declines_as_the_stepwise_path_does(start_spy):
    """An indefinite reduced Hessian and an iteration budget of 0: the same refusals with fusion."""
    prob = lq.models.indefinite_storage()
    ss = lq.solve_steady_state(prob)
    fused, plain = _pair(prob, 4, Scheme.FREE, ss)
    kinds = start_spy("interior_start")
    args = (ss.x + 0.1, np.tile(ss.x, (5, 1)), np.tile(ss.u, (4, 1)), None)
    _same(fused.solve(*args), plain.solve(*args))
    assert fused.solve(*args).status == "reduced Hessian not positive definite" and "none" in kinds
    cstr = lq.models.cstr()
    ss = lq.solve_steady_state(cstr)
    nw = RiccatiNewton(cstr, 10, Scheme.LINEAR_PENALTY, ss, max_iter=0)
    r = nw.solve(np.array([0.3, 0.6]), np.tile(ss.x, (11, 1)), np.tile(ss.u, (10, 1)), None)
    assert not r.success and "no convergence in 0" in r.status


def test_fused_start_declines_where_the_evaluation_fails():
    """The fused function raising (as a model outside its domain does) hands the start to the stepwise
    path, which gives its own result; nothing is raised."""
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    nw = RiccatiNewton(prob, 5, Scheme.LINEAR_PENALTY, ss)
    calls = []

    def failing():
        calls.append(1)
        raise RuntimeError("Error in Function::call for 'fused_newton'")

    nw.fused._F._trigger = failing
    X, U = np.tile(ss.x, (6, 1)), np.tile(ss.u, (5, 1))
    plain = RiccatiNewton(prob, 5, Scheme.LINEAR_PENALTY, ss)
    plain._fused = False
    a, b = nw.solve(ss.x + 0.05, X, U, None), plain.solve(ss.x + 0.05, X, U, None)
    _same(a, b)
    assert a.success and calls == [1]


def test_fusion_applies_to_small_interior_stages_only():
    ss = lq.solve_steady_state(lq.models.cstr())
    assert FusedIteration.applies(RiccatiNewton(lq.models.cstr(), 5, Scheme.LINEAR_PENALTY, ss))
    assert not FusedIteration.applies(RiccatiNewton(lq.models.cstr(), 5, Scheme.TERMINAL_EQUALITY, ss))
    big = lq.models.cstr_chain(16)
    assert not FusedIteration.applies(RiccatiNewton(big, 5, Scheme.LINEAR_PENALTY, lq.solve_steady_state(big)))
    with warnings.catch_warnings():  # the model's own warning about its embedded call (emitted once)
        warnings.simplefilter("ignore")
        cvodes = lq.models.cstr_cvodes()  # an integrator in f: the stage-by-stage path
    assert cvodes.embedded and not FusedIteration.applies(RiccatiNewton(cvodes, 5, Scheme.LINEAR_PENALTY, ss))
