import numpy as np
import pytest

import lqempc as lq
from lqempc import ModelError, Scheme
from lqempc.model.layout import OCPLayout as _Layout
from lqempc.lq.euler_lagrange import euler_lagrange_residuals, max_residual

KKT_TOL = 1e-7  # Ipopt runs with tol 1e-10; residuals are checked at 1e-7 ...


def relative_residual(res, sol):
    """... relative to the multipliers' size: in scheme (i) the reactor's LICQ fails
    (uncontrollable mode along [1, 1]) and Ipopt's multipliers grow without bound
    along it, so the unscaled residual carries that magnitude (Ipopt scales its
    own dual residual the same way)."""
    scale = 1.0 + max(np.abs(sol.lam).max(), np.abs(sol.mu).max())
    return max_residual(res) / scale


def test_layout_roundtrip():
    L = _Layout(nx=2, nu=1, nh=1, N=3, terminal_equality=True)
    X = np.arange(8.0).reshape(4, 2)
    U = np.arange(3.0).reshape(3, 1) + 100
    w = L.pack(X, U, np.array([7.0]))
    X2, U2, uN = L.unpack(w)
    np.testing.assert_array_equal(X2, X)
    np.testing.assert_array_equal(U2, U)
    np.testing.assert_array_equal(uN, [7.0])
    assert L.ng == 2 + 3 * 2 + 4 * 1 + 2
    lam_g = np.arange(L.ng, dtype=float)
    lam, mu, nu_t = L.multipliers(lam_g, np.zeros(L.nw))
    np.testing.assert_array_equal(lam.ravel(), lam_g[:8])
    np.testing.assert_array_equal(mu[:, -1], lam_g[8:12])
    np.testing.assert_array_equal(nu_t, lam_g[12:])


@pytest.mark.parametrize("scheme, x0", [("i", [0.3, 0.7]), ("ii", [0.2, 0.8]), ("iii", [0.2, 0.8]),
                                        ("ii", [0.9, 0.05]), ("iii", [0.05, 0.05])])
@pytest.mark.parametrize("N", [5, 12])
@pytest.mark.parametrize("method", ["sqp", "ipopt"])
def test_euler_lagrange_residuals(cstr, cstr_ss, scheme, x0, N, method):
    """Both methods; for "sqp" this also checks the rotated-multiplier map λ = λ̃ - PΔx."""
    sol = lq.solve_ocp(cstr, x0, N, scheme, steady_state=cstr_ss, method=method)
    assert sol.success, sol.message
    assert sol.x.shape == (N + 1, 2) and sol.u.shape == (N, 1) and sol.lam.shape == (N + 1, 2)
    assert sol.mu.shape == (N + 1, cstr.ng) and sol.solve_time > 0
    if method == "ipopt":
        assert sol.solver == "ipopt"
    res = euler_lagrange_residuals(cstr, sol, scheme, x0, x_bar=cstr_ss.x, lam_bar=cstr_ss.lam)
    assert relative_residual(res, sol) < KKT_TOL, {k: float(np.abs(v).max()) for k, v in res.items()}


def test_residuals_detect_wrong_sign(cstr, cstr_ss):
    """The residual check can fail: flipping λ breaks the adjoint equation."""
    import dataclasses

    sol = lq.solve_ocp(cstr, [0.2, 0.8], 6, "iii", steady_state=cstr_ss)
    bad = dataclasses.replace(sol, lam=-sol.lam)
    res = euler_lagrange_residuals(cstr, bad, "iii", [0.2, 0.8], lam_bar=cstr_ss.lam)
    assert max_residual(res) > 1.0


@pytest.mark.parametrize("scheme", ["i", "ii", "iii"])
def test_active_bound_multipliers(scheme):
    """bound_active: from x̄ in scheme (iii) the input stays on its bound with μ = μ̄ = 3."""
    prob = lq.models.bound_active(0.5)
    ss = lq.solve_steady_state(prob)
    x0 = [3.0]
    sol = lq.solve_ocp(prob, x0, 6, scheme, steady_state=ss)
    assert sol.success
    res = euler_lagrange_residuals(prob, sol, scheme, x0, x_bar=ss.x, lam_bar=ss.lam)
    assert relative_residual(res, sol) < KKT_TOL
    k = prob.g_names().index("u[0] <= ub")
    assert np.any(sol.mu[:-1, k] > 1e-3) and np.all(sol.u <= 0.5 + 1e-8)
    if scheme == "iii":
        sol = lq.solve_ocp(prob, ss.x, 6, scheme, steady_state=ss)
        np.testing.assert_allclose(sol.u, 0.5, atol=1e-6)
        np.testing.assert_allclose(sol.mu[:-1, k], 3.0, atol=1e-5)
        np.testing.assert_allclose(sol.lam, -4.0, atol=1e-5)


def test_scheme_iii_at_steady_state_is_invariant(cstr, cstr_ss):
    sol = lq.solve_ocp(cstr, cstr_ss.x, 10, Scheme.LINEAR_PENALTY, steady_state=cstr_ss)
    assert sol.success
    np.testing.assert_allclose(sol.u, 12.0, atol=1e-6)
    np.testing.assert_allclose(sol.lam, np.tile([-100.0, -200.0], (11, 1)), atol=1e-5)


def test_scheme_ii_at_steady_state_leaves_it(cstr, cstr_ss):
    sol = lq.solve_ocp(cstr, cstr_ss.x, 10, "ii", steady_state=cstr_ss)
    assert sol.success
    np.testing.assert_allclose(sol.lam[-1], 0.0, atol=1e-8)
    assert abs(sol.u[0, 0] - 12.0) > 1e-2


def test_scheme_i_at_steady_state_keeps_u(cstr, cstr_ss):
    """u stays at ū; λ is unique only up to the unobservable direction [1, 1]."""
    sol = lq.solve_ocp(cstr, cstr_ss.x, 10, "i", steady_state=cstr_ss)
    assert sol.success
    np.testing.assert_allclose(sol.u, 12.0, atol=1e-6)
    d = sol.lam - cstr_ss.lam
    np.testing.assert_allclose(d[:, 0], d[:, 1], atol=1e-5)  # λ - λ̄ ∥ [1, 1]


def test_infeasible_terminal_equality(cstr, cstr_ss):
    """x_A + x_B - 1 contracts by (1 - 0.01 u) >= 0.8 per step and never reaches 0."""
    sol = lq.solve_ocp(cstr, [0.2, 0.2], 8, "i", steady_state=cstr_ss)
    assert not sol.success and sol.status and "failed" in sol.message
    with pytest.raises(lq.SolverError, match="scheme i") as err:
        lq.solve_ocp(cstr, [0.2, 0.2], 8, "i", steady_state=cstr_ss, raise_on_failure=True)
    assert err.value.status == sol.status


@pytest.mark.parametrize("scheme, x0", [("ii", [0.2, 0.8]), ("iii", [0.05, 0.05]), ("iii", [1.0, 1.0]),
                                        ("i", [0.3, 0.7])])
def test_sqp_and_ipopt_give_the_same_solution(cstr, cstr_ss, scheme, x0):
    a = lq.solve_ocp(cstr, x0, 20, scheme, steady_state=cstr_ss, method="sqp")
    b = lq.solve_ocp(cstr, x0, 20, scheme, steady_state=cstr_ss, method="ipopt")
    assert a.success and b.success
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)
    if scheme != "i":  # (i): λ unique only modulo [1, 1] for the reactor
        np.testing.assert_allclose(a.lam, b.lam, atol=1e-5)
    assert a.cost == pytest.approx(b.cost, abs=1e-8)


def test_shifted_warm_start_with_duals(cstr, cstr_ss):
    s = lq.OCPSolver(cstr, 20, "iii", steady_state=cstr_ss, options=lq.OCPOptions(recall=0))  # the shift itself
    a = s.solve([0.2, 0.8])
    x1 = a.x[1]
    cold = s.solve(x1)
    warm = s.solve(x1, warm_start=lq.shift_solution(a))
    assert warm.success and warm.iterations <= cold.iterations
    np.testing.assert_allclose(warm.u, cold.u, atol=1e-7)
    np.testing.assert_allclose(warm.lam, cold.lam, atol=1e-6)


def test_unknown_method(cstr, cstr_ss):
    with pytest.raises(ModelError, match="unknown method 'newton'"):
        lq.OCPSolver(cstr, 5, "ii", steady_state=cstr_ss, method="newton")


def test_solver_reuse_and_warm_start(cstr, cstr_ss):
    s = lq.OCPSolver(cstr, 15, "iii", steady_state=cstr_ss)
    a = s.solve([0.3, 0.4])
    b = s.solve([0.3, 0.4], warm_start=a)
    assert a.success and b.success
    np.testing.assert_allclose(a.u, b.u, atol=1e-7)
    c = s.solve([0.6, 0.3])  # the same built NLP, another x̂
    assert c.success and np.allclose(c.x[0], [0.6, 0.3])


def test_general_model_with_constraints_and_terminal_u():
    """A model with h(x, u) <= 0 gets an auxiliary u_N at k = N; KKT residuals still vanish."""
    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: -x[0] + u[0] ** 2, 1, 1,
                          x_bounds=([-5], [5]), u_bounds=([-5], [5]),
                          constraints=lambda x, u: x[0] ** 2 + 0.1 * u[0] - 1)
    ss = lq.solve_steady_state(prob)
    for scheme in ("ii", "iii"):
        sol = lq.solve_ocp(prob, [0.0], 8, scheme, steady_state=ss)
        assert sol.success and sol.u_terminal is not None
        res = euler_lagrange_residuals(prob, sol, scheme, [0.0], lam_bar=ss.lam)
        assert max_residual(res) < KKT_TOL
        assert sol.mu[:, -1].max() > 1e-3  # h active somewhere


@pytest.mark.parametrize("x0, match", [
    ([0.5], r"x0 must have shape \(2,\)"),
    ([0.5, np.nan], "x0 must be finite"),
    ([0.5, 1.5], "outside the state bounds"),
    ("ab", "x0 must be numeric"),
])
def test_bad_x0(cstr, cstr_ss, x0, match):
    with pytest.raises(ModelError, match=match):
        lq.solve_ocp(cstr, x0, 5, "ii", steady_state=cstr_ss)


@pytest.mark.parametrize("N", [0, -3, 2.5, "10", True])
def test_bad_horizon(cstr, cstr_ss, N):
    with pytest.raises(ModelError, match="N must be a positive integer"):
        lq.solve_ocp(cstr, [0.5, 0.5], N, "ii", steady_state=cstr_ss)


def test_bad_scheme(cstr, cstr_ss):
    with pytest.raises(ModelError, match="unknown scheme"):
        lq.solve_ocp(cstr, [0.5, 0.5], 5, "iv", steady_state=cstr_ss)


def _h_model():
    """Two states, two inputs, a nonlinear path constraint h (so the auxiliary u_N exists)."""
    import casadi as ca

    return lq.EconomicOCP(lambda x, u: ca.vertcat(0.8 * x[0] + 0.1 * x[1] * u[0], 0.9 * x[1] + u[1] ** 2),
                          lambda x, u: -x[0] * x[1] + u[0] ** 2 + 0.5 * u[1] ** 2 - u[0] * x[0],
                          2, 2, x_bounds=([-5, -5], [5, 5]), u_bounds=([-5, -5], [5, 5]),
                          constraints=lambda x, u: ca.vertcat(x[0] ** 2 + u[1] - 4, x[1] * u[0] - 3))


@pytest.mark.parametrize("dense", [False, True], ids=["sx", "matrix-products"])
@pytest.mark.parametrize("model", ["chain", "h"])
@pytest.mark.parametrize("scheme", ["i", "ii", "iii"])
def test_stagewise_derivatives_equal_casadis(model, scheme, dense, monkeypatch):
    """The SQP's hand-assembled Lagrangian Hessian and Jacobians equal CasADi's AD of the same NLP,
    in both forms of the rotation's Hessian (SX, and matrix products used from DENSE_MX_NX states)."""
    import casadi as ca

    import lqempc.ocp.nlp_derivatives

    monkeypatch.setattr(lqempc.ocp.nlp_derivatives, "DENSE_MX_NX", 1 if dense else 10 ** 6)
    prob = lq.models.cstr_chain(2) if model == "chain" else _h_model()
    ss = lq.solve_steady_state(prob)
    S = lq.OCPSolver(prob, 5, scheme, steady_state=ss, method="ipopt")
    rng = np.random.default_rng(3)
    P = rng.standard_normal((prob.nx, prob.nx))
    P = P + P.T  # any symmetric storage: the identity of the derivatives does not need P ⪰ 0
    nlp = S.nlp.nlp(P)
    w, p = nlp["x"], nlp["p"]
    sig, lg = ca.MX.sym("s"), ca.MX.sym("lg", nlp["g"].shape[0])
    ref_h = ca.Function("h", [w, p, sig, lg], [ca.hessian(sig * nlp["f"] + ca.dot(lg, nlp["g"]), w)[0]])
    ref_j = ca.Function("j", [w, p], [nlp["f"], ca.gradient(nlp["f"], w), nlp["g"], ca.jacobian(nlp["g"], w)])
    der = lqempc.ocp.nlp_derivatives.RotatedDerivatives(S.nlp)
    H, J = der.hess_lag(P), der.jac_fg(nlp, P)
    for _ in range(3):
        a = [rng.standard_normal(w.shape[0]), rng.standard_normal(prob.nx)]
        b = [rng.standard_normal(), rng.standard_normal(nlp["g"].shape[0])]
        assert float(ca.norm_inf(H(*a, *b) - ref_h(*a, *b))) < 1e-10
        for mine, ref in zip(J(*a), ref_j(*a)):
            assert float(ca.norm_inf(mine - ref)) < 1e-10


def test_newton_retries_from_the_steady_state_when_the_warm_start_declines():
    """van de Vusse, its input bound active: a shifted guess whose last stage leaves that bound out of the
    working set (the plain shift of every multiplier, as before shift_solution kept the repeated input's)
    meets a singular last pivot, so Newton–Riccati declines from it; from the steady state it converges, to
    Ipopt's solution.  With shift_solution's guess the warm start itself converges."""
    import dataclasses

    prob = lq.models.van_de_vusse()
    ss = lq.solve_steady_state(prob, n_starts=2)
    sc = lq.linearize(prob, ss).scaling
    x = np.clip(ss.x + 0.05 * sc.x * np.where(np.arange(prob.nx) % 2, -1.0, 1.0), prob.x_lb, prob.x_ub)
    solver = lq.OCPSolver(prob, 20, "iii", steady_state=ss, options=lq.OCPOptions(recall=0))  # x solved twice
    sol = solver.solve(x)
    retried = 0
    for _ in range(3):
        x = np.asarray(prob.f(x, sol.u[0]), float).ravel()
        prev = sol
        plain = dataclasses.replace(lq.shift_solution(prev), mu=np.vstack([prev.mu[1:], prev.mu[-1:]]))
        sol = solver.solve(x, warm_start=plain)
        ref = lq.solve_ocp(prob, x, 20, "iii", steady_state=ss, method="ipopt")
        assert sol.success and ref.success
        np.testing.assert_allclose((sol.u - ref.u) / sc.u, 0, atol=1e-5)
        assert sol.cost == pytest.approx(ref.cost, rel=1e-8)
        if sol.solver == "newton-riccati" and sol.attempts and sol.attempts[0].status is lq.Status.DECLINED:
            retried += 1
        warm = solver.solve(x, warm_start=lq.shift_solution(prev))
        assert warm.solver == "newton-riccati" and not warm.attempts
        np.testing.assert_allclose((warm.u - ref.u) / sc.u, 0, atol=1e-5)
    assert retried >= 1


def _haldane_chemostat(D_max: float, integrated_cost: bool, dt: float = 0.5, pumping: float = 0.5,
                       S_max: float = 5.0):
    """Henson & Seborg's bioreactor (μ_m = 0.53 1/h, K_m = 0.12, K_1 = 0.4545, Y = 0.4, S_f = 4 g/l) with the
    dilution rate D ∈ [0, D_max], sampled at ``dt`` hours (RK4, 2 steps); cost: ``pumping·D² - D X`` per hour,
    integrated over each interval or taken at its start (times ``dt``), or, with ``pumping = 0``, ``-D X`` per
    sample."""
    import casadi as ca

    def ode(x, u):
        mu = 0.53 * x[1] / (0.12 + x[1] + 0.4545 * x[1] ** 2)
        return ca.vertcat((mu - u[0]) * x[0], u[0] * (4.0 - x[1]) - mu * x[0] / 0.4)

    def cost(x, u):
        return -u[0] * x[0] + pumping * u[0] ** 2

    box = dict(x_bounds=([0.0, 0.0], [5.0, S_max]), u_bounds=([0.0], [D_max]), name="haldane-chemostat")
    if integrated_cost:
        return lq.EconomicOCP.from_ode(ode, cost, 2, 1, dt, steps=2, **box)

    def f(x, u):  # RK4, two steps of dt/2, written out
        h = dt / 2
        for _ in range(2):
            k1 = ode(x, u); k2 = ode(x + h / 2 * k1, u); k3 = ode(x + h / 2 * k2, u); k4 = ode(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    per_sample = dt if pumping else 1.0
    return lq.EconomicOCP(f, lambda x, u: per_sample * cost(x, u), 2, 1, **box)


def _own_ocp_cost(prob, x0, N: int) -> float:
    """Scheme (ii) written independently (MX, states then inputs, Ipopt's defaults but its tolerance)."""
    import casadi as ca

    X, U = ca.MX.sym("X", prob.nx, N + 1), ca.MX.sym("U", prob.nu, N)
    J = sum(prob.ell(X[:, k], U[:, k]) for k in range(N))
    g = ca.vertcat(X[:, 0] - x0, *[prob.f(X[:, k], U[:, k]) - X[:, k + 1] for k in range(N)])
    S = ca.nlpsol("own", "ipopt", {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": J, "g": g},
                  {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-12})
    lbx = np.r_[np.tile(prob.x_lb, N + 1), np.tile(prob.u_lb, N)]
    ubx = np.r_[np.tile(prob.x_ub, N + 1), np.tile(prob.u_ub, N)]
    w0 = np.r_[np.tile([1.5, 0.35], N + 1), np.full(N, 0.5 * prob.u_ub[0])]
    r = S(x0=w0, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    assert S.stats()["success"]
    return float(r["f"])


@pytest.mark.parametrize("model, scheme, x0, first, start", [
    (dict(integrated_cost=False), "ii", [3.0, 0.05], "Infeasible_Problem_Detected", "the same start"),
    (dict(integrated_cost=True), "ii", [4.0, 0.05], "Maximum_Iterations_Exceeded", "the same start"),
    (dict(integrated_cost=False, dt=1.0, pumping=0.0, S_max=10.0), "iii", [3.6846728800598085, 0.03518984996597174],
     "Maximum_Iterations_Exceeded", "the simulated start")])
def test_an_ipopt_failure_is_decided_by_a_second_run(model, scheme, x0, first, start):
    """The chemostat's OCPs are feasible from these states (D = 0 keeps every state in its box), yet Ipopt with
    adaptive μ reported "infeasible" or ran out of iterations.  Monotone μ solves them, from the same start or
    (the third: it reported infeasible from there) from the model simulated with the steady input; each a KKT
    point, the first as good as an independently written NLP's."""
    prob = _haldane_chemostat(0.36, **model)
    ss = lq.solve_steady_state(prob)
    x0 = np.array(x0)
    sol = lq.OCPSolver(prob, 10, scheme, steady_state=ss).solve(x0)
    assert sol.success, sol.message
    assert all(a.solver != "ipopt" for a in sol.attempts)  # Ipopt gave the result, not a recorded failure
    assert f"mu_strategy monotone from {start}; the first run: {first}" in sol.message
    res = euler_lagrange_residuals(prob, sol, scheme, x0, lam_bar=ss.lam)
    assert relative_residual(res, sol) < KKT_TOL, {k: float(np.abs(v).max()) for k, v in res.items()}
    np.testing.assert_allclose(sol.x[0], x0)
    assert np.all(sol.u >= -1e-9) and np.all(sol.u <= 0.36 + 1e-9) and np.all(sol.x >= -1e-9)
    if model == dict(integrated_cost=False):
        own = _own_ocp_cost(prob, x0, 10)  # its bounds relaxed by 1e-8 (Ipopt's default): it may gain ~1e-8
        assert sol.cost <= own + 1e-6 * abs(own)


def test_newton_backoff_counts_and_resets():
    """1, 2, 4, 8 solves skipped after costly declines; a success or a cold solve resets; a cheap decline
    (cheaper than the solver that then solved) skips nothing."""
    from lqempc.ocp import NewtonBackoff

    b = NewtonBackoff()
    skipped = []
    for _ in range(4):
        b.record(False, 1.0, 0.1, True)
        n = 0
        while b.skip():
            n += 1
        skipped.append(n)
    assert skipped == [1, 2, 4, 8]
    b.record(True, 0.0, 0.0, True)
    assert not b.skip()
    b.record(False, 0.05, 0.1, True)  # cheap decline
    assert not b.skip()
    b.record(False, 1.0, 0.1, False)  # a cold solve's decline
    assert not b.skip()


def test_a_costly_declining_newton_is_skipped_and_the_results_stay(monkeypatch):
    """Newton–Riccati made to decline slowly: the warm solves after it skip it (said in their attempts) and
    give the same closed loop as Ipopt alone."""
    import time as _time

    from lqempc.ocp.backends import NewtonBackend
    from lqempc.model.solution import Attempt
    from lqempc.status import Status

    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)

    def slow_decline(self, x0, guess):
        _time.sleep(0.05)
        return None, Attempt(self.name, Status.DECLINED, "made to decline", 0.05)

    monkeypatch.setattr(NewtonBackend, "solve", slow_decline)
    solver = lq.OCPSolver(prob, 8, "iii", steady_state=ss, options=lq.OCPOptions(recall=0))
    ref = lq.OCPSolver(prob, 8, "iii", steady_state=ss, method="ipopt")
    x, guess, gr, skipped = np.array([0.3, 0.6]), None, None, 0
    for _ in range(6):
        a, b = solver.solve(x, warm_start=guess), ref.solve(x, warm_start=gr)
        assert a.success and b.success
        np.testing.assert_allclose(a.u, b.u, atol=1e-6)
        skipped += any("not tried" in t.reason for t in a.attempts)
        guess, gr = lq.shift_solution(a), lq.shift_solution(b)
        x = np.asarray(prob.f(x, a.u[0]), float).ravel()
    assert skipped >= 2
