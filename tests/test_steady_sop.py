import numpy as np
import pytest

import lqempc as lq
from conftest import lq_example_closed_form


def test_reactor_sop(cstr_ss):
    """Paper, Section 4: x̄ = [0.5, 0.5], ū = 12, λ̄ = [-100, -200]."""
    ss = cstr_ss
    assert ss.success
    np.testing.assert_allclose(ss.x, [0.5, 0.5], atol=1e-6)
    np.testing.assert_allclose(ss.u, [12.0], atol=1e-6)
    np.testing.assert_allclose(ss.lam, [-100.0, -200.0], atol=1e-6)
    np.testing.assert_allclose(ss.mu, 0.0, atol=1e-6)
    assert ss.cost == pytest.approx(-2 * 12 * 0.5 + 0.5 * 12, abs=1e-8)
    assert "same point" in ss.message


def test_reactor_sop_kkt_by_hand(cstr_ss):
    """λ̄ = f_xᵀλ̄ + ℓ_x and 0 = f_uᵀλ̄ + ℓ_u with derivatives written out by hand."""
    xa, xb = cstr_ss.x
    u = cstr_ss.u[0]
    fx = np.array([[1 - 0.01 * u - 0.12, 0.0], [0.12, 1 - 0.01 * u]])
    fu = np.array([0.01 * (1 - xa), -0.01 * xb])
    lx = np.array([0.0, -2 * u])
    lu = -2 * xb + 0.5 + 0.2 * (u - 12)
    lam = cstr_ss.lam
    np.testing.assert_allclose(lam, fx.T @ lam + lx, atol=1e-7)
    assert fu @ lam + lu == pytest.approx(0.0, abs=1e-8)


def test_lq_example_closed_form(lqex_ss):
    x, u, lam = lq_example_closed_form()
    np.testing.assert_allclose(lqex_ss.x, x, atol=1e-7)
    np.testing.assert_allclose(lqex_ss.u, u, atol=1e-7)
    np.testing.assert_allclose(lqex_ss.lam, lam, atol=1e-6)


def test_bound_active_steady_state():
    ss = lq.solve_steady_state(lq.models.bound_active(0.5))
    np.testing.assert_allclose(ss.u, [0.5], atol=1e-6)
    np.testing.assert_allclose(ss.x, [1.0], atol=1e-6)
    np.testing.assert_allclose(ss.lam, [4 * (1.0 - 2)], atol=1e-5)
    names = lq.models.bound_active().g_names()
    assert ss.mu[names.index("u[0] <= ub")] == pytest.approx(-2 * 0.5 + 4.0, abs=1e-5)


def test_disagreeing_starts_are_reported():
    """ℓ = (x² - 1)² with x = f(x,u) = u has two global minima x = ±1 and a
    local maximum at 0; starts from both sides must be seen to disagree."""
    prob = lq.EconomicOCP(lambda x, u: u, lambda x, u: (x[0] ** 2 - 1) ** 2 + 0.01 * x[0], 1, 1,
                          x_bounds=([-2], [2]), u_bounds=([-2], [2]))
    ss = lq.solve_steady_state(prob, initial_guesses=[[-1.5, -1.5], [1.5, 1.5]])
    assert ss.success and "different point" in ss.message
    assert ss.x[0] < 0  # the tilt 0.01 x makes x = -1 the better one


def test_failure_is_status_or_raises():
    # steady state must satisfy x = x + 1: infeasible
    prob = lq.EconomicOCP(lambda x, u: x + 1 + 0 * u, lambda x, u: x[0] ** 2 + u[0] ** 2, 1, 1,
                          x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    ss = lq.solve_steady_state(prob, n_starts=2)
    assert not ss.success and ss.status
    with pytest.raises(lq.SolverError, match="no start converged"):
        lq.solve_steady_state(prob, n_starts=2, raise_on_failure=True)
