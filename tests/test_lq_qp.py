import numpy as np
import pytest

import lqempc as lq
from lqempc.lq.qp.solver import LQOCPSolver
from lqempc.lq.euler_lagrange import euler_lagrange_residuals, max_residual
from lqempc.core.systems import unobservable_subspace

# solver tolerances: lqempc sets OSQP eps_abs = eps_rel = 1e-10 with polishing and
# Clarabel tol_gap/tol_feas = 1e-10; comparisons below use these bounds
TOL = {"osqp": 1e-7, "clarabel": 1e-7}
SOLVERS = ["osqp", "clarabel"]


@pytest.fixture(scope="module")
def cstr_lq(cstr, cstr_ss):
    return lq.linearize(cstr, cstr_ss)


def direct_kkt(lqa, x0, N, scheme):
    """Equality-constrained LQ-OCP solved by one dense KKT system (numpy only).

    Variables y = [Δx_0..Δx_N, Δu_0..Δu_{N-1}], Lagrangian
    J + λ_0ᵀ(Δx̂ - Δx_0) + Σ λ_{k+1}ᵀ(AΔx_k + BΔu_k - Δx_{k+1}) (+ νᵀΔx_N)."""
    nx, nu = lqa.nx, lqa.nu
    nX, nU = (N + 1) * nx, N * nu
    n = nX + nU
    H = np.zeros((n, n)); c = np.zeros(n)
    for k in range(N):
        idx = np.r_[k * nx:(k + 1) * nx, nX + k * nu:nX + (k + 1) * nu]
        H[np.ix_(idx, idx)] = lqa.W
        c[idx] = lqa.w
    if scheme == "iii":
        c[N * nx:(N + 1) * nx] += lqa.lam_bar
    rows, b = [], []
    E = np.zeros((nx, n)); E[:, :nx] = -np.eye(nx); rows.append(E); b.append(-(x0 - lqa.x_bar))
    for k in range(N):
        E = np.zeros((nx, n))
        E[:, k * nx:(k + 1) * nx] = lqa.A
        E[:, nX + k * nu:nX + (k + 1) * nu] = lqa.B
        E[:, (k + 1) * nx:(k + 2) * nx] = -np.eye(nx)
        rows.append(E); b.append(np.zeros(nx))
    if scheme == "i":
        E = np.zeros((nx, n)); E[:, N * nx:(N + 1) * nx] = np.eye(nx); rows.append(E); b.append(np.zeros(nx))
    E = np.vstack(rows); b = np.concatenate(b)
    K = np.block([[H, E.T], [E, np.zeros((E.shape[0], E.shape[0]))]])
    sol = np.linalg.lstsq(K, np.concatenate([-c, b]), rcond=None)[0]
    y, nu_ = sol[:n], sol[n:]
    X = y[:nX].reshape(N + 1, nx) + lqa.x_bar
    U = y[nX:].reshape(N, nu) + lqa.u_bar
    lam = nu_[:(N + 1) * nx].reshape(N + 1, nx)
    return X, U, lam


@pytest.mark.parametrize("scheme", ["ii", "iii"])
@pytest.mark.parametrize("N", [3, 15])
def test_osqp_clarabel_and_direct_kkt_agree(cstr_lq, scheme, N):
    x0 = np.array([0.46, 0.57])
    X, U, lam = direct_kkt(cstr_lq, x0, N, scheme)
    sols = {s: lq.solve_lq_ocp(cstr_lq, x0, N, scheme, method=s) for s in SOLVERS}
    for s, sol in sols.items():
        assert sol.success and sol.solver == s
        assert np.all(sol.mu < 1e-8)  # no inequality active at this x0
        np.testing.assert_allclose(sol.x, X, atol=TOL[s])
        np.testing.assert_allclose(sol.u, U, atol=TOL[s] * 10)
        np.testing.assert_allclose(sol.lam, lam, atol=TOL[s] * 1e3, rtol=1e-7)
    np.testing.assert_allclose(sols["osqp"].u, sols["clarabel"].u, atol=1e-6)


def test_terminal_equality_primal_agrees_with_kkt(cstr_lq):
    """In (i) the reactor's KKT matrix is singular (uncontrollable mode): the primal
    part is still unique; x̂ on the line x_A + x_B = 1 makes the problem feasible."""
    x0 = np.array([0.45, 0.55])
    X, U, _ = direct_kkt(cstr_lq, x0, 12, "i")
    for s in SOLVERS:
        sol = lq.solve_lq_ocp(cstr_lq, x0, 12, "i", method=s)
        assert sol.success
        np.testing.assert_allclose(sol.x, X, atol=1e-6)
        np.testing.assert_allclose(sol.x[-1], cstr_lq.x_bar, atol=1e-7)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("scheme", ["i", "ii", "iii"])
def test_dual_map_by_unrotated_kkt_residuals(cstr, cstr_ss, cstr_lq, solver, scheme):
    """The multipliers returned satisfy the Euler–Lagrange equations of the original LQ-OCP,
    including points with active input bounds."""
    model = lq.lq_model(cstr_lq)
    points = ([0.45, 0.55], [0.0, 1.0], [0.9, 0.1]) if scheme == "i" else ([0.45, 0.55], [0.0, 0.0], [0.95, 0.05])
    for x0 in points:  # (i) needs x_A + x_B = 1 to be feasible
        sol = lq.solve_lq_ocp(cstr_lq, x0, 10, scheme, method=solver)
        assert sol.success, sol.message
        res = euler_lagrange_residuals(model, sol, scheme, x0, x_bar=cstr_ss.x, lam_bar=cstr_ss.lam)
        assert max_residual(res) < 1e-6 * (1 + np.abs(sol.lam).max()), \
            {k: float(np.abs(v).max()) for k, v in res.items()}


def test_active_bounds_in_lq(cstr_lq):
    """From x̂ = [0, 0] a state bound is active in the LQ-OCP (μ > 0); both solvers agree."""
    a = lq.solve_lq_ocp(cstr_lq, [0.0, 0.0], 10, "ii", method="osqp")
    b = lq.solve_lq_ocp(cstr_lq, [0.0, 0.0], 10, "ii", method="clarabel")
    assert a.mu.max() > 1.0 and b.mu.max() > 1.0
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    np.testing.assert_allclose(a.mu, b.mu, atol=1e-4)


@pytest.mark.parametrize("scheme", ["i", "ii", "iii"])
@pytest.mark.parametrize("solver", SOLVERS)
def test_lq_model_gives_identical_solutions(lqex, lqex_ss, scheme, solver):
    """For a model that is already LQ (indefinite H, strictly dissipative) the LQ-OCP
    solved as a rotated QP and the nonlinear OCP solved by Ipopt coincide."""
    lqa = lq.linearize(lqex, lqex_ss)
    assert np.linalg.eigvalsh(lqa.W).min() < 0
    x0 = np.array([3.0, -2.0])
    a = lq.solve_lq_ocp(lqa, x0, 8, scheme, method=solver)
    b = lq.solve_ocp(lqex, x0, 8, scheme, steady_state=lqex_ss)
    assert a.success and b.success
    np.testing.assert_allclose(a.x, b.x, atol=1e-6)
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    np.testing.assert_allclose(a.lam, b.lam, atol=1e-5)
    if scheme == "i":
        np.testing.assert_allclose(a.terminal_multiplier, b.terminal_multiplier, atol=1e-5)


def test_resolve_updates_vectors_only(cstr_lq):
    s = LQOCPSolver(cstr_lq, 10, "iii", method="osqp")
    A_before = s._A.copy()
    a = s.solve([0.4, 0.6])
    b = s.solve([0.6, 0.3])
    c = LQOCPSolver(cstr_lq, 10, "iii", method="osqp").solve([0.6, 0.3])
    assert (s._A != A_before).nnz == 0
    np.testing.assert_allclose(b.u, c.u, atol=1e-8)
    assert not np.allclose(a.u, b.u)


def test_not_convex_raises_with_evidence():
    """x+ = x + u, ℓ = x² - 3u²: the SOP optimum 0 is interior, but no symmetric P
    makes W̃(P) = [[2, -P], [-P, -6 - P]] positive definite (P² + 2P + 12 > 0), and
    the input weight -3 makes every LQ-OCP of scheme (ii) non-convex."""
    prob = lq.EconomicOCP(lambda x, u: x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
                          x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    with pytest.raises(lq.SolverError, match=r"scheme \(ii\) with N = 5 is not convex "
                                             r"\(reduced Hessian eigenvalue -[0-9.]+\)"):
        lq.solve_lq_ocp(lqa, [0.1], 5, "ii")
    with pytest.raises(lq.SolverError) as err:
        lq.solve_lq_ocp(lqa, [0.1], 5, "ii")
    assert "dissipativ" not in str(err.value)


def test_bad_solver_name(cstr_lq):
    with pytest.raises(lq.ModelError, match="unknown method 'gurobi'"):
        lq.solve_lq_ocp(cstr_lq, [0.5, 0.5], 5, "ii", method="gurobi")


def test_infeasible_lq_is_status(cstr_lq):
    """Scheme (i) off the line x_A + x_B = 1: the LQ-OCP is infeasible."""
    for s in SOLVERS:
        sol = lq.solve_lq_ocp(cstr_lq, [0.3, 0.3], 10, "i", method=s)
        assert not sol.success and "failed" in sol.message
        with pytest.raises(lq.SolverError):
            lq.solve_lq_ocp(cstr_lq, [0.3, 0.3], 10, "i", method=s, raise_on_failure=True)


@pytest.mark.parametrize("scheme", ["i", "ii", "iii"])
@pytest.mark.parametrize("N", [2, 12])
def test_riccati_feedback_equals_dense_kkt(lqex, lqex_ss, scheme, N):
    """u_0 is affine in x̂: the Riccati gain K and offset k reproduce dense KKT solves."""
    from lqempc.lq.qp.solver import lq_feedback

    lqa = lq.linearize(lqex, lqex_ss)
    fb = lq_feedback(lqa, N, scheme)
    assert fb.convex and fb.feasible
    _, U0, _ = direct_kkt(lqa, lqa.x_bar, N, scheme)
    np.testing.assert_allclose(U0[0] - lqa.u_bar, fb.k, atol=1e-9)
    for i in range(lqa.nx):
        d = np.eye(lqa.nx)[i]
        _, U, _ = direct_kkt(lqa, lqa.x_bar + d, N, scheme)
        np.testing.assert_allclose(U[0] - U0[0], fb.K @ d, atol=1e-9)


@pytest.mark.parametrize("scheme", ["ii", "iii"])
@pytest.mark.parametrize("N", [3, 15, 60])
def test_riccati_fast_path_equals_qp_solvers(cstr_lq, scheme, N):
    x0 = np.array([0.46, 0.57])
    fast = lq.solve_lq_ocp(cstr_lq, x0, N, scheme, method="riccati")
    assert fast.success and fast.solver == "riccati"
    for s in SOLVERS:
        ref = lq.solve_lq_ocp(cstr_lq, x0, N, scheme, method=s)
        assert ref.success and np.all(ref.mu < 1e-8)
        np.testing.assert_allclose(fast.x, ref.x, atol=TOL[s])
        np.testing.assert_allclose(fast.u, ref.u, atol=TOL[s] * 10)
        np.testing.assert_allclose(fast.lam, ref.lam, atol=TOL[s] * 1e3, rtol=1e-7)
    res = euler_lagrange_residuals(lq.lq_model(cstr_lq), fast, scheme, x0, lam_bar=cstr_lq.lam_bar)
    assert max_residual(res) < 1e-9


def test_riccati_fast_path_certifies_inactivity(cstr_lq):
    """From x̂ = (0, 0) the LQ solution hits a bound: the fast path says so."""
    sol = lq.solve_lq_ocp(cstr_lq, [0.0, 0.0], 10, "iii", method="riccati")
    qp = lq.solve_lq_ocp(cstr_lq, [0.0, 0.0], 10, "iii", method="clarabel")
    assert qp.success and qp.mu.max() > 1e-6  # a bound is active in the true solution
    assert not sol.success and sol.status is lq.Status.DECLINED and "inequality is active" in sol.message
    with pytest.raises(lq.SolverError, match="inequality is active"):
        lq.solve_lq_ocp(cstr_lq, [0.0, 0.0], 10, "iii", method="riccati", raise_on_failure=True)


@pytest.mark.parametrize("N", [3, 15, 60])
def test_riccati_fast_path_of_scheme_i(cstr_lq, N):
    """Scheme (i) on the reactor's reachable line (x_A + x_B = 1): the primal solution equals the QP
    solvers', the adjoints equal theirs modulo the unobservable subspace, and they solve the KKT
    conditions; off the line x_N = x̄ is unreachable and the fast path says so."""
    x0 = np.array([0.45, 0.55])
    fast = lq.solve_lq_ocp(cstr_lq, x0, N, "i", method="riccati")
    assert fast.success and fast.solver == "riccati", fast.message
    V = unobservable_subspace(cstr_lq.A, cstr_lq.B)
    proj = np.eye(2) - V @ V.T
    for s in SOLVERS:
        ref = lq.solve_lq_ocp(cstr_lq, x0, N, "i", method=s)
        assert ref.success
        np.testing.assert_allclose(fast.x, ref.x, atol=TOL[s])
        np.testing.assert_allclose(fast.u, ref.u, atol=TOL[s] * 10)
        np.testing.assert_allclose((fast.lam - ref.lam) @ proj.T, 0, atol=TOL[s] * 1e3)
    res = euler_lagrange_residuals(lq.lq_model(cstr_lq), fast, "i", x0, x_bar=cstr_lq.x_bar)
    assert max_residual(res) < 1e-9
    off = lq.solve_lq_ocp(cstr_lq, [0.45, 0.5], N, "i", method="riccati")
    assert not off.success and off.status is lq.Status.INFEASIBLE and "x_N = x̄ not reachable" in off.message


@pytest.mark.parametrize("scheme", ["ii", "iii"])
@pytest.mark.parametrize("N", [1, 7, 25])
def test_affine_law_equals_dense_kkt_at_random_states(lqex, lqex_ss, scheme, N):
    """The precomputed affine law (riccati_solution's re-solve) against a dense KKT solve per state."""
    lqa = lq.linearize(lqex, lqex_ss)
    rng = np.random.default_rng(N)
    for _ in range(4):
        x0 = lqa.x_bar + 0.05 * rng.standard_normal(lqa.nx)
        fast = lq.solve_lq_ocp(lqa, x0, N, scheme, method="riccati")
        X, U, lam = direct_kkt(lqa, x0, N, scheme)
        np.testing.assert_allclose(fast.x, X, atol=1e-9)
        np.testing.assert_allclose(fast.u, U, atol=1e-9)
        np.testing.assert_allclose(fast.lam, lam, atol=1e-7)
        dZ = np.hstack([X[:-1] - lqa.x_bar, U - lqa.u_bar])
        cost = sum(0.5 * z @ lqa.W @ z + lqa.w @ z for z in dZ)
        if scheme == "iii":
            cost += lqa.lam_bar @ (X[-1] - lqa.x_bar)
        assert fast.cost == pytest.approx(cost, abs=1e-9)


def test_lq_solver_auto_takes_the_recursions_then_clarabel(cstr_lq):
    """method="auto" on LQOCPSolver: the affine law where no row is active, the active-set recursion or
    Clarabel where one is; the QP is set up only when needed; every answer equals OSQP's."""
    s = LQOCPSolver(cstr_lq, 10, "iii", method="auto")
    assert s.convexification is None
    inner = s.solve([0.46, 0.57])
    assert inner.success and inner.solver == "riccati"
    ref = LQOCPSolver(cstr_lq, 10, "iii", method="osqp")
    np.testing.assert_allclose(inner.u, ref.solve([0.46, 0.57]).u, atol=1e-6)
    edge = s.solve([0.0, 0.0])  # a state bound is active
    qp = ref.solve([0.0, 0.0])
    assert edge.success and edge.solver != "riccati" and qp.mu.max() > 1.0
    np.testing.assert_allclose(edge.u, qp.u, atol=1e-6)
    np.testing.assert_allclose(edge.mu, qp.mu, atol=1e-4)
    only = LQOCPSolver(cstr_lq, 10, "iii", method="riccati")
    declined = only.solve([0.0, 0.0])
    assert not declined.success and declined.status is lq.Status.DECLINED and only.convexification is None
