"""FATROP as a backend: the stage-wise NLP, its multipliers in lqempc's convention, its place in the chain."""

import numpy as np
import pytest

import lqempc as lq
from lqempc.lq.euler_lagrange import euler_lagrange_residuals, max_residual

from test_ocp_newton import _h_model

MODELS = {"cstr": lq.models.cstr, "h": _h_model, "bound_active": lq.models.bound_active,
          "van_de_vusse": lq.models.van_de_vusse}


@pytest.mark.parametrize("name", list(MODELS))
@pytest.mark.parametrize("scheme", ["i", "ii", "iii"])
def test_fatrop_solves_the_ocp_with_lqempcs_multipliers(name, scheme):
    prob = MODELS[name]()
    ss = lq.solve_steady_state(prob)
    sc = lq.linearize(prob, ss).scaling
    x0 = np.clip(ss.x + 0.01 * sc.x * np.where(np.arange(prob.nx) % 2, -1, 1), prob.x_lb, prob.x_ub)
    if scheme == "i" and name == "cstr":
        x0 = ss.x + 0.01 * np.array([1.0, -1.0])  # x̄ is reachable only from the line x_A + x_B = 1
    a = lq.solve_ocp(prob, x0, 6, scheme, steady_state=ss, method="fatrop")
    b = lq.solve_ocp(prob, x0, 6, scheme, steady_state=ss, method="ipopt")
    assert b.success
    assert a.success and a.solver == "fatrop", a.message
    res = euler_lagrange_residuals(prob, a, scheme, x0, x_bar=ss.x, lam_bar=ss.lam, u_terminal=a.u_terminal)
    assert max_residual(res) < 1e-6 * max(1.0, np.abs(a.lam).max(), np.abs(a.mu).max())
    np.testing.assert_allclose((a.u - b.u) / sc.u, 0, atol=1e-5)  # two interior-point methods, √tol apart
    assert a.cost == pytest.approx(b.cost, rel=1e-7, abs=1e-8)


def test_fatrop_only_when_asked_for(cstr, cstr_ss):
    """FATROP can loop for ever inside one iteration (lqempc.ocp.fatrop): not in the default chain."""
    names = [b.name for b in lq.OCPSolver(cstr, 5, "ii", steady_state=cstr_ss).backends]
    assert names == ["newton-riccati", "sqpmethod/qrqp", "ipopt"]
    assert [b.name for b in lq.OCPSolver(cstr, 5, "ii", steady_state=cstr_ss, method="fatrop").backends] == \
        ["fatrop", "ipopt"]


def test_fatrop_declines_a_start_where_the_model_is_not_finite():
    """sqrt(x − 0.5) is NaN below 0.5: a warm start there would stall FATROP's inertia correction for ever
    (its regularisation loop has no bound); the backend declines, and the solve returns a status (Ipopt stops
    at once too: Invalid_Number_Detected).  From a start in the model's domain FATROP solves."""
    import casadi as ca

    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: (u[0] - 0.3) ** 2 - ca.sqrt(x[0] - 0.5 + 1e-9),
                          1, 1, x_bounds=([0.0], [2.0]), u_bounds=([0.0], [1.0]))
    ss = lq.solve_steady_state(prob)
    solver = lq.OCPSolver(prob, 4, "iii", steady_state=ss, method="fatrop")
    w_bad = solver.layout.pack(np.full((5, 1), 0.2), np.full((4, 1), 0.1), None)
    sol = solver.solve([1.0], warm_start=w_bad)
    fat = [a for a in sol.attempts if a.solver == "fatrop"]
    assert fat and fat[0].status is lq.Status.DECLINED and "not finite" in fat[0].reason
    assert not sol.success and sol.status is not lq.Status.SOLVED and sol.message
    good = solver.solve([1.0])
    ref = lq.solve_ocp(prob, [1.0], 4, "iii", steady_state=ss, method="ipopt")
    assert good.success and good.solver == "fatrop" and ref.success
    np.testing.assert_allclose(good.u, ref.u, atol=1e-6)


def test_fatrop_start_is_pushed_strictly_inside_the_bounds():
    from lqempc.ocp.fatrop import _pushed_inside

    lb, ub = np.array([0.0, 0.0, -np.inf, 5.0]), np.array([1.0, 1e-3, np.inf, 5.0])
    w = _pushed_inside(np.array([-1.0, 1.0, 7.0, 5.0]), lb, ub)
    assert w[0] == pytest.approx(0.01) and 0 < w[1] < 1e-3 and w[2] == 7.0 and w[3] == 5.0  # fixed: kept
