"""Steffensen's acceleration of closed loops (lqempc.core.fixed_point): linear iterations with a known limit, and
closed loops against their plain runs and a cold Ipopt step."""

import numpy as np
import pytest

import lqempc as lq
from lqempc.core.fixed_point import Steffensen


def _iterate(M, x_star, x0, accelerate, tol=1e-12, steps=2000):
    """The loop of simulate_closed_loop on x ← x* + M (x - x*): stop where a step moves by <= tol."""
    acc = Steffensen(np.full(x0.size, -1e3), np.full(x0.size, 1e3), tol)
    x = np.array(x0, float)
    acc.restart(x)
    for i in range(steps):
        x_next = x_star + M @ (x - x_star)
        if np.max(np.abs(x_next - x)) <= tol:
            return x_next, i + 1, acc.jumps
        jump = acc.propose(x_next) if accelerate else None
        x = x_next if jump is None else jump
    return x, steps, acc.jumps


@pytest.mark.parametrize("M", [
    np.diag([0.95]),
    np.array([[0.9, 0.3], [0.0, 0.5]]),
    np.array([[0.95, 0.1, 0.0], [0.0, 0.8, 0.2], [0.0, 0.0, -0.6]]),
    0.97 * np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]]),  # a complex pair
], ids=["one mode", "two modes", "three modes", "complex pair"])
def test_linear_iterations_reach_their_limit_in_fewer_steps(M):
    rng = np.random.default_rng(0)
    n = M.shape[0]
    x_star, x0 = rng.standard_normal(n), rng.standard_normal(n)
    plain, n_plain, _ = _iterate(M, x_star, x0, False)
    fast, n_fast, jumps = _iterate(M, x_star, x0, True)
    np.testing.assert_allclose(plain, x_star, atol=1e-10)
    np.testing.assert_allclose(fast, x_star, atol=1e-10)
    assert jumps >= 1 and n_fast < n_plain / 4


@pytest.mark.parametrize("M, why", [
    (np.array([[-1.0]]), "a period-2 cycle: its midpoint is no limit"),
    (np.array([[1.02]]), "a growing mode"),
    (np.array([[0.9995]]), "a mode too close to 1"),
    (np.array([[0.9, 0.0], [0.0, -1.0]]), "a contracting mode beside a cycle"),
])
def test_no_extrapolation_where_the_loop_does_not_contract(M, why):
    n = M.shape[0]
    x_star, x0 = np.zeros(n), np.ones(n)
    acc = Steffensen(np.full(n, -1e3), np.full(n, 1e3), 1e-12)
    x = x0.copy()
    acc.restart(x)
    for _ in range(60):
        x = x_star + M @ (x - x_star)
        assert acc.propose(x) is None, why
    assert acc.jumps == 0


@pytest.mark.parametrize("model, scheme, N, x0", [
    ("cstr", "ii", 10, [0.1, 0.2]), ("cstr", "ii", 3, [0.9, 0.05]), ("cstr", "iii", 5, [0.3, 0.6]),
    ("van_de_vusse", "ii", 8, None),
])
def test_accelerated_closed_loops_end_at_the_plain_loops_fixed_point(model, scheme, N, x0):
    """The same end state as the plain loop (within its own accuracy, about tol/(1 - r)), in fewer steps,
    and a fixed point of the closed-loop map by an independent cold Ipopt step."""
    prob = getattr(lq.models, model)()
    ss = lq.solve_steady_state(prob)
    lo, hi = prob.finite_box()
    x0 = np.array(x0) if x0 is not None else np.clip(ss.x + 0.3 * (hi - lo)[:prob.nx], prob.x_lb, prob.x_ub)
    a = lq.simulate_closed_loop(prob, x0, N, scheme, 400, steady_state=ss, fixed_point_tol=1e-10)
    b = lq.simulate_closed_loop(prob, x0, N, scheme, 400, steady_state=ss, fixed_point_tol=1e-10, accelerate=True)
    assert a.success and b.success and a.stopped_early and b.stopped_early
    assert b.jumps and b.steps < 0.5 * a.steps
    # the fixed-point test is 1e-10 of each state's range per step: both end states agree to that over 1 - r
    scale = lq.linearize(prob, ss).scaling.x
    np.testing.assert_allclose(b.x[-1] / scale, a.x[-1] / scale, atol=1e-8)
    assert b.deviation == pytest.approx(a.deviation, rel=1e-7, abs=1e-8 * float(np.linalg.norm(scale)))
    # every non-jump state follows from the one before by the plant (the jumps are marked)
    for j in range(1, len(b.x)):
        if j not in b.jumps:
            np.testing.assert_allclose(b.x[j], np.clip(np.asarray(prob.f(b.x[j - 1], b.u[j - 1]), float).ravel(),
                                                       prob.x_lb, prob.x_ub), rtol=0, atol=0)
    ref = lq.OCPSolver(prob, N, scheme, steady_state=ss, method="ipopt").solve(b.x[-1])
    assert ref.success
    step = np.asarray(prob.f(b.x[-1], ref.u[0]), float).ravel()
    assert np.max(np.abs(step - b.x[-1]) / scale) < 1e-7


def _rosenzweig_macarthur(dt=0.5):
    """Rosenzweig–MacArthur predator–prey (r = 1, K = 4, a = h = 1, e = 0.5, m = 0.25) with a harvest
    effort E on the predator, RK4; the economic cost is the harvest's value less the effort's."""
    import casadi as ca

    def ode(x, u):
        g = x[0] / (1 + x[0])
        return ca.vertcat(x[0] * (1 - x[0] / 4.0) - g * x[1], 0.5 * g * x[1] - 0.25 * x[1] - u[0] * x[1])

    def f(x, u):
        k1 = ode(x, u)
        k2 = ode(x + dt / 2 * k1, u)
        k3 = ode(x + dt / 2 * k2, u)
        k4 = ode(x + dt * k3, u)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    return lq.EconomicOCP(f, lambda x, u: dt * (-u[0] * x[1] + 0.5 * u[0] ** 2), 2, 1,
                          x_bounds=([0, 0], [10, 10]), u_bounds=([0.0], [2.0]))


def test_a_loop_on_a_limit_cycle_is_not_stopped_at_a_fixed_point():
    """Scheme (ii) at N = 8 from (3.5, 0.5) circles a limit cycle; from (2, 1) it converges (slowly) to the
    fixed point near (2.19, 1.44). The accelerated loop must not claim that fixed point from (3.5, 0.5)."""
    prob = _rosenzweig_macarthur()
    ss = lq.solve_steady_state(prob)
    cyc = lq.simulate_closed_loop(prob, [3.5, 0.5], 8, "ii", 400, steady_state=ss, fixed_point_tol=1e-10)
    assert not cyc.stopped_early and np.abs(np.diff(cyc.x[-60:], axis=0)).max() > 0.1  # still circling
    # no window of the cycle's states proposes a jump (fitted on one window only, 77 of these 390 did)
    for start in range(390):
        acc = Steffensen(prob.x_lb, prob.x_ub, 1e-10)
        acc.restart(cyc.x[start])
        assert all(acc.propose(x) is None for x in cyc.x[start + 1:start + 6]), start
    fast = lq.simulate_closed_loop(prob, [3.5, 0.5], 8, "ii", 400, steady_state=ss, fixed_point_tol=1e-10,
                                   accelerate=True)
    assert not fast.stopped_early
    conv = lq.simulate_closed_loop(prob, [2.0, 1.0], 8, "ii", 400, steady_state=ss, fixed_point_tol=1e-10,
                                   accelerate=True)
    assert conv.stopped_early and conv.jumps
