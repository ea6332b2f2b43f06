"""The fused iteration with bounds in the working set (lqempc.ocp.newton.fused_rows) against the stepwise path
(its SVD reduction and multipliers' sweep), the Euler–Lagrange residuals and Ipopt."""

import numpy as np
import pytest

import lqempc as lq
from lqempc.lq.euler_lagrange import euler_lagrange_residuals, max_residual
from lqempc.ocp.newton.method import RiccatiNewton
from lqempc.model.problem import Scheme


def _pair(prob, N, scheme, ss):
    fused, plain = RiccatiNewton(prob, N, scheme, ss), RiccatiNewton(prob, N, scheme, ss)
    plain.fused_rows = lambda W: None  # the stepwise path only
    return fused, plain


def _close(a, b, loose=False):
    """Same outcome; the same point to rounding (``loose``: after a hand-over from a stalled fused
    iteration the two paths' last iterates differ at the stepwise path's own accuracy)."""
    assert (a.success, a.status) == (b.success, b.status)
    if not loose:
        assert a.iterations == b.iterations
    if not a.success:  # a refusal's iterate is where each path stopped: only the outcome is compared
        return
    rt = 1e-7 if loose else 1e-9
    for x, y in ((a.X, b.X), (a.U, b.U), (a.lam, b.lam), (a.mu, b.mu)):
        np.testing.assert_allclose(x, y, rtol=rt, atol=rt * max(1.0, np.abs(y).max()))
    if a.success:
        np.testing.assert_array_equal(a.active, b.active)
        assert a.cost == pytest.approx(b.cost, rel=1e-10)


@pytest.mark.parametrize("model, loose", [("evaporator", False), ("van_de_vusse", False), ("bound_active", False)])
@pytest.mark.parametrize("scheme", [Scheme.FREE, Scheme.LINEAR_PENALTY])
def test_fused_rows_equal_the_stepwise_path(model, loose, scheme, start_spy):
    """A state bound at every stage (evaporator), an input bound (van de Vusse, bound_active): from the
    steady state and from a nearby solution, the fused path gives the stepwise path's point and
    multipliers, and the KKT residuals vanish."""
    prob = getattr(lq.models, model)()
    ss = lq.solve_steady_state(prob)
    N = 8
    fused, plain = _pair(prob, N, scheme, ss)
    kinds = start_spy("rows_start")
    lqa = lq.linearize(prob, ss)
    rng = np.random.default_rng(5)
    for trial in range(3):
        d = rng.standard_normal(prob.nx)
        x0 = np.clip(ss.x + 2e-3 * lqa.scaling.x * d / np.linalg.norm(d), prob.x_lb, prob.x_ub)
        X, U, lam, mu = np.tile(ss.x, (N + 1, 1)), np.tile(ss.u, (N, 1)), None, None
        if trial == 2:  # warm: the solution from a nearby state (any method of the chain)
            ref = lq.OCPSolver(prob, N, scheme.value, steady_state=ss).solve(
                np.clip(x0 + 1e-4 * lqa.scaling.x, prob.x_lb, prob.x_ub))
            assert ref.success, ref.message
            X, U, lam, mu = ref.x, ref.u, ref.lam, ref.mu
        a, b = fused.solve(x0, X, U, lam, mu=mu), plain.solve(x0, X, U, lam, mu=mu)
        _close(a, b, loose)
        if not a.success:  # declined by both (the evaporator's scheme (ii) from its steady state: not PD)
            continue
        assert a.active.any(), a.status
        sol = lq.OCPSolution(x=a.X, u=a.U, lam=a.lam, mu=a.mu, cost=a.cost, success=True,
                             status=lq.Status.SOLVED, message="", solver="newton-riccati", solve_time=0.0,
                             scheme=scheme)
        res = euler_lagrange_residuals(prob, sol, scheme.value, x0, x_bar=ss.x, lam_bar=ss.lam)
        assert max_residual(res) < 1e-7 * max(1.0, np.abs(a.lam).max(), np.abs(a.mu).max())
    assert len(kinds) >= 3  # the fused path was entered every time (a result, or the hand-over)


def test_fused_rows_leave_large_saddle_systems_to_the_stepwise_path():
    """Williams–Otto holds two state bounds on its two inputs (a 4×4 saddle system per stage): not fused."""
    prob = lq.models.williams_otto()
    ss = lq.solve_steady_state(prob)
    nw = RiccatiNewton(prob, 6, Scheme.LINEAR_PENALTY, ss)
    W = nw.initial_working_set(None)
    assert W[1:].sum(axis=1).min() == 2 and nw.fused_rows(W) is None
    sol = lq.OCPSolver(prob, 6, "iii", steady_state=ss).solve(ss.x)
    assert sol.success


def test_fused_rows_refuse_an_indefinite_face_as_the_stepwise_path_does(start_spy):
    """active_indefinite's ℓ is concave in u_2: with only u_1's bound held the reduced Hessian on that face
    is indefinite (the saddle matrices' inertia is wrong), and both paths refuse."""
    prob = lq.models.active_indefinite()
    ss = lq.solve_steady_state(prob)
    N = 5
    fused, plain = _pair(prob, N, Scheme.LINEAR_PENALTY, ss)
    kinds = start_spy("rows_start")
    W = np.zeros((N + 1, prob.ng), bool)
    W[:N, prob.g_names().index("u[0] >= lb")] = True
    args = (ss.x + 0.1, np.tile(ss.x, (N + 1, 1)), np.tile(ss.u, (N, 1)), None)
    a, b = fused.solve(*args, active=W), plain.solve(*args, active=W)
    assert not a.success and (a.status, a.iterations) == (b.status, b.iterations)
    assert a.status == "reduced Hessian not positive definite" and kinds == ["none"]


def test_the_evaporator_closed_loop_through_fused_rows_is_the_stepwise_one(start_spy):
    """30 warm-started steps of scheme (iii), N = 20, with and without the fused rows: the same inputs, and
    the warm steps accepted by the fused path itself."""
    kinds = start_spy("rows_start")
    prob = lq.models.evaporator()
    ss = lq.solve_steady_state(prob, n_starts=2)
    sc = lq.linearize(prob, ss).scaling
    x0 = np.clip(ss.x + 0.05 * sc.x * np.array([1.0, -1.0]), prob.x_lb, prob.x_ub)
    runs = []
    for enabled in (True, False):
        S = lq.OCPSolver(prob, 20, "iii", steady_state=ss)
        if not enabled:
            S.backends[0].newton.fused_rows = lambda W: None
        x, g, us = x0.copy(), None, []
        for _ in range(30):
            sol = S.solve(x, warm_start=g)
            assert sol.success and sol.solver == "newton-riccati"
            us.append(sol.u[0])
            g = lq.shift_solution(sol)
            x = np.asarray(prob.f(x, sol.u[0]), float).ravel()
        runs.append(np.array(us))
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-9, atol=1e-9 * np.abs(runs[1]).max())
    assert kinds.count("result") >= 25, kinds
