import numpy as np
import pytest

import lqempc as lq
from lqempc.analysis.compare import fit_order


def test_fit_order_on_known_power():
    r = np.geomspace(1e-1, 1e-3, 6)
    assert fit_order(r, 3 * r ** 2) == pytest.approx(2.0, abs=1e-12)
    assert np.isnan(fit_order(r, np.zeros(6)))


def test_scheme_iii_second_order(cstr, cstr_ss):
    """Assumption 3(iii) for the reactor with V_f = λ̄ᵀx: errors are O(|x̂ - x̄|²)."""
    c = lq.compare_lq_nl(cstr, 10, "iii", steady_state=cstr_ss)
    for k in ("x", "u", "lam"):
        assert c.order[k] == pytest.approx(2.0, abs=0.15), (k, c.order)
        assert np.all(np.diff(c.errors[k]) < 0)
    assert not c.failures


def test_scheme_ii_error_does_not_vanish(cstr, cstr_ss):
    """With λ_N = 0 both solutions leave x̄ even from x̂ = x̄, so the LQ error tends
    to a nonzero constant (order near 0), not to zero."""
    c = lq.compare_lq_nl(cstr, 10, "ii", steady_state=cstr_ss, radii=np.geomspace(1e-2, 1e-3, 3))
    assert c.order["u"] < 0.5 and c.errors["u"][-1] > 1e-2


def test_scheme_i_sampled_where_defined(cstr, cstr_ss):
    """Only the line x_A + x_B = 1 reaches x̄: default directions are projected onto
    (1, -1)/√2, and every remaining sample solves."""
    c = lq.compare_lq_nl(cstr, 10, "i", steady_state=cstr_ss, radii=[1e-2, 1e-3])
    assert not c.failures and c.excluded["subspace_dim"] == 1 and c.excluded["count"] == 6
    np.testing.assert_allclose(np.abs(c.directions), 2 ** -0.5, atol=1e-12)
    assert np.all(np.isfinite(c.errors["x"]))
    # the raw λ error is dominated by the non-unique component along [1, 1], which does not decay
    # like r² (the two solutions pick their multipliers independently): modulo V it does
    assert np.all(c.errors["lam_raw"] > 10 * c.errors["lam"])
    assert c.order["lam"] > 1.8 and c.order["lam_raw"] < 1.5


def test_scheme_i_unreachable_direction_projected(cstr, cstr_ss):
    """Explicit directions are kept when they are reachable; the projection drops
    the part off the line, so (1, 0) becomes (1, -1)/√2 and nothing fails."""
    c = lq.compare_lq_nl(cstr, 10, "i", steady_state=cstr_ss, radii=[1e-2],
                         directions=np.array([[1.0, 1.0]]))
    assert c.excluded["count"] == 1 and len(c.directions) == 2  # only ±(1, -1)/√2 remain


def test_lq_model_errors_vanish(lqex, lqex_ss):
    c = lq.compare_lq_nl(lqex, 6, "ii", steady_state=lqex_ss, radii=[1.0, 0.1])
    assert np.nanmax(c.errors["x"]) < 1e-6 and np.nanmax(c.errors["lam"]) < 1e-5


def test_direction_budget_does_not_grow_with_nx():
    from lqempc.analysis.compare import DIRECTION_BUDGET, default_directions

    assert len(default_directions(2)) == 8  # the reactor's directions are unchanged
    for nx in (3, 8, 64):
        D = default_directions(nx)
        assert D.shape == (DIRECTION_BUDGET, nx)
        np.testing.assert_allclose(np.linalg.norm(D, axis=1), 1.0)
        np.testing.assert_array_equal(D, default_directions(nx))  # deterministic


@pytest.fixture(scope="module")
def tanks():
    from data.hostile_models import storage_tanks

    prob = storage_tanks()
    return prob, lq.solve_steady_state(prob)


def _lp_optimum(prob, x0, N, scheme, lam_bar):
    """The OCP of the storage tanks as an LP for SciPy's HiGHS: its optimal value, written independently."""
    import casadi as ca
    from scipy.optimize import linprog

    nx, nu = prob.nx, prob.nu
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    fx = ca.Function("F", [x, u], [ca.jacobian(prob.f(x, u), ca.vertcat(x, u)), prob.f(x, u)])
    gl = ca.Function("g", [x, u], [ca.gradient(prob.ell(x, u), ca.vertcat(x, u)), prob.ell(x, u)])
    J, c0 = (np.array(v, float) for v in fx(np.zeros(nx), np.zeros(nu)))
    gz, l0 = (np.array(v, float).ravel() for v in gl(np.zeros(nx), np.zeros(nu)))
    A, B = J[:, :nx], J[:, nx:]
    nX = (N + 1) * nx
    n = nX + N * nu
    cost = np.zeros(n)
    Aeq, beq = [], []
    for k in range(N):
        cost[k * nx:(k + 1) * nx] += gz[:nx]
        cost[nX + k * nu:nX + (k + 1) * nu] += gz[nx:]
        rows = np.zeros((nx, n))
        rows[:, k * nx:(k + 1) * nx] = A
        rows[:, nX + k * nu:nX + (k + 1) * nu] = B
        rows[:, (k + 1) * nx:(k + 2) * nx] = -np.eye(nx)
        Aeq.append(rows)
        beq.append(-c0.ravel())
    first = np.zeros((nx, n)); first[:, :nx] = np.eye(nx)
    Aeq.append(first); beq.append(x0)
    if scheme == "iii":
        cost[N * nx:nX] += lam_bar
    bounds = [(lo, hi) for _ in range(N + 1) for lo, hi in zip(prob.x_lb, prob.x_ub)]
    bounds += [(lo, hi) for _ in range(N) for lo, hi in zip(prob.u_lb, prob.u_ub)]
    res = linprog(cost, A_eq=np.vstack(Aeq), b_eq=np.concatenate(beq), bounds=bounds, method="highs")
    assert res.status == 0
    return res.fun + N * float(l0[0])


@pytest.mark.parametrize("scheme", ["ii", "iii"])
def test_lp_non_unique_solutions_are_not_approximation_errors(tanks, scheme):
    """Linear dynamics and cost: the LQ-OCP is the model. Its solutions are not unique (two pumps per
    tank), so the two solvers may return different optima of the same LP: that is "exact (… not
    unique)", never "not second order" and never a slope."""
    prob, ss = tanks
    c = lq.compare_lq_nl(prob, 10, scheme, steady_state=ss)
    assert c.outcome == "exact" and not c.unique and "not unique" in c.describe()
    assert c.outcomes["kkt"] == "exact"
    for k, v in c.outcomes.items():
        assert v in ("exact", "not unique"), (k, v)
        assert not np.isfinite(c.order[k]) or v == "exact"
    # the premise, checked independently: some sample's two solutions differ although both are optimal
    x0 = ss.x + np.array([0.4, 0.0])
    a = lq.solve_ocp(prob, x0, 10, scheme, steady_state=ss)
    b = lq.solve_lq_ocp(lq.linearize(prob, ss), x0, 10, scheme)
    assert a.success and b.success
    best = _lp_optimum(prob, x0, 10, scheme, ss.lam)
    cost = lambda s: sum(float(prob.ell(s.x[k], s.u[k])) for k in range(10)) + (
        float(ss.lam @ s.x[-1]) if scheme == "iii" else 0.0)
    assert cost(a) == pytest.approx(best, abs=1e-6) and cost(b) == pytest.approx(best, abs=1e-6)


def test_lp_uniqueness_against_an_explicit_second_optimum(tanks):
    """lq_uniqueness says "not unique" where a second optimal point exists: moving purchase δ from pump
    p2a to pump p2b (same price) at step 0 keeps the trajectory, the cost and the bounds (checked here,
    independently of the test); a strictly convex LQ-OCP (the reactor) is unique."""
    from dataclasses import replace

    from lqempc.lq.uniqueness import lq_uniqueness

    prob, ss = tanks
    lqa = lq.linearize(prob, ss)
    x0 = ss.x + np.array([0.4, 0.0])
    b = lq.solve_lq_ocp(lqa, x0, 10, "ii")
    assert b.success
    u = b.u.copy()
    d = 0.5 * min(u[0, 2], 0.5 - u[0, 3])
    assert d > 0.05
    u[0, 2] -= d; u[0, 3] += d
    other = replace(b, u=u)
    cost = lambda s: sum(float(prob.ell(s.x[k], s.u[k])) for k in range(10))
    assert cost(other) == pytest.approx(cost(b), abs=1e-12)
    assert np.all(u >= prob.u_lb - 1e-12) and np.all(u <= prob.u_ub + 1e-12)
    np.testing.assert_allclose([np.array(prob.f(other.x[k], other.u[k])).ravel() for k in range(10)],
                               other.x[1:], atol=1e-9)
    assert lq_uniqueness(lqa, b, "ii").primal is False
    assert lq_uniqueness(lqa, other, "ii").primal is False
    cstr = lq.models.cstr()
    lqc = lq.linearize(cstr, lq.solve_steady_state(cstr))
    uq = lq_uniqueness(lqc, lq.solve_lq_ocp(lqc, [0.45, 0.55], 10, "iii"), "iii")
    assert uq.primal and uq.dual and uq.primal_directions == 0
