"""Exact convexity of the LQ-OCP, the three convexifications, and their dual maps."""

import numpy as np
import pytest
from scipy.linalg import null_space

import lqempc as lq
from lqempc.lq.convexity import lq_ocp_convexity
from lqempc.lq import LQApproximation, lq_model
from lqempc.lq.qp.solver import LQOCPSolver
from lqempc.lq.euler_lagrange import euler_lagrange_residuals, max_residual

SOLVERS = ["osqp", "clarabel"]


def brute_force_reduced_hessian(lqa, N, scheme):
    """Condense in U (x_0 = 0) by forward simulation, then restrict to ker of the
    terminal map in (i): numpy only, no shared code with lqempc."""
    nx, nu = lqa.nx, lqa.nu
    n = N * nu
    cols_x, cols_u = [], []
    for j in range(n):  # the linear map U -> (X, U), one unit input at a time
        U = np.zeros(n); U[j] = 1.0
        U = U.reshape(N, nu)
        X = np.zeros((N + 1, nx))
        for k in range(N):
            X[k + 1] = lqa.A @ X[k] + lqa.B @ U[k]
        cols_x.append(X.reshape(-1)); cols_u.append(U.reshape(-1))
    Mx, Mu = np.array(cols_x).T, np.array(cols_u).T
    H = np.zeros((n, n))
    for k in range(N):
        Zk = np.vstack([Mx[k * nx:(k + 1) * nx], Mu[k * nu:(k + 1) * nu]])
        H += Zk.T @ lqa.W @ Zk
    M = np.vstack([Mx, Mu])  # columns: the feasible directions in (X, U)
    if scheme == "i":
        Zt = null_space(Mx[N * nx:], rcond=1e-10)
        M, H = M @ Zt, Zt.T @ H @ Zt
    if H.size == 0:
        return H
    # orthonormalise the basis so that eigenvalues are those of ZᵀHZ with Z orthonormal
    Q, R = np.linalg.qr(M)
    Ri = np.linalg.inv(R)
    red = Ri.T @ H @ Ri
    return 0.5 * (red + red.T)


def random_lqa(rng, nx, nu, shift, uncontrollable=False):
    A = rng.normal(size=(nx, nx)) * 0.6
    B = rng.normal(size=(nx, nu))
    if uncontrollable and nx > 1:
        B[0] = 0.0; A[0, 1:] = 0.0
    G = rng.normal(size=(nx + nu, nx + nu))
    W = G @ G.T / (nx + nu) - shift * np.eye(nx + nu)
    z = np.zeros
    return LQApproximation(A=A, B=B, C=z((0, nx)), D=z((0, nu)), Q=W[:nx, :nx], S=W[:nx, nx:],
                           R=W[nx:, nx:], q=rng.normal(size=nx), r=rng.normal(size=nu), g_bar=z(0),
                           x_bar=z(nx), u_bar=z(nu), lam_bar=rng.normal(size=nx), mu_bar=z(0))


def test_verdict_matches_dense_reduced_hessian():
    rng = np.random.default_rng(1)
    checked = {True: 0, False: 0}
    for trial in range(120):
        nx, nu = int(rng.integers(1, 4)), int(rng.integers(1, 3))
        lqa = random_lqa(rng, nx, nu, rng.uniform(-0.2, 0.6), uncontrollable=trial % 3 == 0)
        for s in ("i", "ii", "iii"):
            for N in (1, 2, 4):
                red = brute_force_reduced_hessian(lqa, N, s)
                e = np.linalg.eigvalsh(red) if red.size else np.zeros(0)
                if e.size and np.min(np.abs(e)) < 1e-6:
                    continue  # too close to singular for a sign verdict
                c = lq_ocp_convexity(lqa, N, s)
                assert c.inertia == "Riccati pivots"  # the recursion itself agreed with the dense test
                assert c.strictly_convex == bool(np.all(e > 0)), (trial, s, N, e)
                assert c.n_negative == int((e < 0).sum())
                if e.size:
                    assert c.min_eigenvalue == pytest.approx(e.min(), rel=1e-6, abs=1e-9)
                checked[c.strictly_convex] += 1
    assert checked[True] > 50 and checked[False] > 50


@pytest.fixture(scope="module")
def indef():
    prob = lq.models.indefinite_storage()
    ss = lq.solve_steady_state(prob)
    return prob, ss, lq.linearize(prob, ss)


def test_indefinite_storage_model_is_dissipative_with_its_storage(indef):
    prob, ss, lqa = indef
    d = lq.models.examples.INDEFINITE_STORAGE_DATA
    from lqempc.lq.dissipativity import rotation_hessian

    np.testing.assert_allclose(rotation_hessian(lqa, d["P"]), d["M"], atol=1e-10)
    assert lq.quadratic_storage(lqa, psd=False).margin > 0.1
    assert lq.quadratic_storage(lqa, psd=True).margin < 0  # no P ⪰ 0 convexifies it


@pytest.mark.parametrize("solver", SOLVERS)
def test_indefinite_storage_scheme_i_equals_ipopt(indef, solver):
    prob, ss, lqa = indef
    x0 = ss.x + np.array([0.8, -0.5])
    N = 8
    nl = lq.solve_ocp(prob, x0, N, "i", steady_state=ss, method="ipopt")
    qp = lq.solve_lq_ocp(lqa, x0, N, "i", method=solver)
    assert nl.success and qp.success
    np.testing.assert_allclose(qp.x, nl.x, atol=1e-6)
    np.testing.assert_allclose(qp.u, nl.u, atol=1e-6)
    np.testing.assert_allclose(qp.lam, nl.lam, atol=1e-6)
    res = euler_lagrange_residuals(lq_model(lqa), qp, "i", x0, x_bar=ss.x)
    assert max_residual(res) < 1e-6


@pytest.mark.parametrize("scheme", ["ii", "iii"])
def test_indefinite_storage_free_end_refused(indef, scheme):
    prob, ss, lqa = indef
    c = lq_ocp_convexity(lqa, 6, scheme)
    assert not c.convex and c.min_eigenvalue < 0
    with pytest.raises(lq.SolverError, match=rf"scheme \({scheme}\) with N = 6 is not convex "
                                             rf"\(reduced Hessian eigenvalue {c.min_eigenvalue:.3g}\)"):
        lq.solve_lq_ocp(lqa, ss.x, 6, scheme)


@pytest.mark.parametrize("solver", SOLVERS)
def test_augmented_lagrangian_when_no_storage_exists(solver):
    """x+ = x + u, ℓ = x² - 0.3u²: not dissipative (a < 4b), yet scheme (i) with N = 2
    has the reduced Hessian a/2 - b = 0.2 > 0 along u_0 = -u_1."""
    prob = lq.EconomicOCP(lambda x, u: x + u, lambda x, u: x[0] ** 2 - 0.3 * u[0] ** 2, 1, 1,
                          x_bounds=([-5], [5]), u_bounds=([-5], [5]))
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    assert lq.quadratic_storage(lqa, psd=False).margin < 0
    s = LQOCPSolver(lqa, 2, "i", method=solver)
    assert s.convexification.kind == "augmented-lagrangian"
    # unit feasible direction (x_1, u_0, u_1) = (1, 1, -1)/√3: Hessian value (2 - 0.6 - 0.6)/3
    assert s.convexification.convexity.strictly_convex
    assert lq_ocp_convexity(lqa, 2, "i").min_eigenvalue == pytest.approx(0.8 / 3, rel=1e-8)
    x0 = np.array([0.7])
    sol = s.solve(x0)
    assert sol.success
    # closed form: u_1 = -x_0 - u_0, minimise (x_0+u_0)² - 0.3 u_0² - 0.3 (x_0+u_0)²
    u0 = -0.7 * x0[0] / (0.7 - 0.3)
    np.testing.assert_allclose(sol.u[:, 0], [u0, -x0[0] - u0], atol=1e-6)
    res = euler_lagrange_residuals(lq_model(lqa), sol, "i", x0, x_bar=ss.x)
    assert max_residual(res) < 1e-6
    with pytest.raises(lq.SolverError, match=r"scheme \(ii\) with N = 1 is not convex"):
        LQOCPSolver(lqa, 1, "ii", method=solver)


@pytest.fixture(scope="module")
def active():
    prob = lq.models.active_indefinite()
    ss = lq.solve_steady_state(prob)
    return prob, ss, lq.linearize(prob, ss)


def test_active_indefinite_closed_form(active):
    prob, ss, lqa = active
    np.testing.assert_allclose(ss.x, [1.6], atol=1e-8)
    np.testing.assert_allclose(ss.u, [0.8, 1.0], atol=1e-8)
    np.testing.assert_allclose(ss.lam, [-1.6], atol=1e-8)
    assert ss.mu[prob.g_names().index("u[1] <= ub")] == pytest.approx(2.0, abs=1e-7)
    np.testing.assert_allclose(np.linalg.eigvalsh(lqa.W), [-1, 2, 2], atol=1e-9)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("scheme", ["ii", "iii"])
def test_critical_cone_convexification_is_exact(active, solver, scheme):
    prob, ss, lqa = active
    x0 = np.array([1.2])
    s = LQOCPSolver(lqa, 6, scheme, method=solver)
    assert s.convexification.kind == "critical-cone"
    assert s.convexification.active_rows == (prob.g_names().index("u[1] <= ub"),)
    qp = s.solve(x0)
    nl = lq.solve_ocp(prob, x0, 6, scheme, steady_state=ss, method="ipopt")
    assert qp.success and nl.success
    np.testing.assert_allclose(qp.u, nl.u, atol=1e-6)
    np.testing.assert_allclose(qp.x, nl.x, atol=1e-6)
    np.testing.assert_allclose(qp.lam, nl.lam, atol=1e-5)
    np.testing.assert_allclose(qp.mu, nl.mu, atol=1e-5)
    res = euler_lagrange_residuals(lq_model(lqa), qp, scheme, x0, x_bar=ss.x, lam_bar=ss.lam)
    assert max_residual(res) < 1e-6


def test_convexity_for_every_horizon_from_one_recursion():
    """check_lq_convex reads every horizon off one recursion; it equals one decision per horizon."""
    import casadi as ca

    from lqempc.analysis.assumptions import check_lq_convex

    def ode(x, u):
        return ca.vertcat(u[0] * (1 - x[0]) - x[0], -u[0] * x[1] + x[0] - 0.5 * x[1])

    # a running cost made concave in the input: convex for short horizons only
    prob = lq.EconomicOCP.from_ode(ode, lambda x, u: -2 * u[0] * x[1] + 0.5 * u[0] - 0.02 * (u[0] - 1.1445) ** 2,
                                   nx=2, nu=1, h=0.25, x_bounds=([0, 0], [1, 1]), u_bounds=([0], [4]))
    lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    chk = check_lq_convex(lqa, 12)
    for s in lq.Scheme:
        direct = [n for n in range(1, 13) if lq.lq_ocp_convexity(lqa, n, s).strictly_convex]
        assert chk.data["per_scheme"][s.value]["strictly_convex"] == direct
        assert 0 < len(direct) < 12  # the verdict does change with N here


def _dense_inertia(red):
    """(negative, zero) eigenvalue counts of a dense symmetric matrix, zero to 1e-8 of its norm."""
    e = np.linalg.eigvalsh(red) if red.size else np.zeros(0)
    t = 1e-8 * max(1.0, float(np.abs(e).max()) if e.size else 1.0)
    return int((e < -t).sum()), int((np.abs(e) <= t).sum()), e


@pytest.mark.parametrize("c", [0.2, 0.0])
def test_singular_fishery_inertia_is_exact(c):
    """R = 0: a zero pivot coupled to the state (S B ≠ 0, c ≠ 0) is a hyperbolic pair, not "convex"; with
    S B = 0 (c = 0) it is a zero eigenvalue. Against the eigenvalues of the brute-force reduced Hessian."""
    from data.hostile_models import fishery

    prob = fishery(c)
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    assert lqa.R[0, 0] == pytest.approx(0.0, abs=1e-12)
    SB = float(lqa.S[0, 0] * lqa.B[0, 0])
    assert (abs(SB) > 0.1) == (c > 0)
    for s in ("i", "ii", "iii"):
        for N in range(1, 11):
            neg, zero, e = _dense_inertia(brute_force_reduced_hessian(lqa, N, s))
            cv = lq_ocp_convexity(lqa, N, s)
            assert (cv.n_negative, cv.n_zero) == (neg, zero), (s, N, e)
            assert cv.convex == (neg == 0) and cv.strictly_convex == (neg == 0 and zero == 0)
            if cv.min_eigenvalue is not None and e.size:
                assert cv.min_eigenvalue == pytest.approx(e.min(), abs=1e-9)
    if c > 0:  # the case: N = 2, reduced Hessian [[Q B², S B], [S B, 0]]
        cv = lq_ocp_convexity(lqa, 2, "ii")
        assert not cv.convex and cv.n_negative == 1 and cv.n_coupled == 1
        Q, B = lqa.Q[0, 0], lqa.B[0, 0]
        closed = np.linalg.eigvalsh(np.array([[Q * B * B, SB], [SB, 0.0]]) / (1 + B * B))
        assert cv.min_eigenvalue < 0 and closed.min() < 0


def random_singular_lqa(rng, nx, nu, coupled):
    """R = 0 (inputs linear in f and ℓ); S = 0 and A, B general when not ``coupled``."""
    lqa = random_lqa(rng, nx, nu, rng.uniform(-0.2, 0.4))
    G = rng.normal(size=(nx, nx))
    Q = G @ G.T / nx
    S = rng.normal(size=(nu, nx)) if coupled else np.zeros((nu, nx))
    return LQApproximation(A=lqa.A, B=lqa.B, C=lqa.C, D=lqa.D, Q=Q, S=S.T, R=np.zeros((nu, nu)), q=lqa.q,
                           r=lqa.r, g_bar=lqa.g_bar, x_bar=lqa.x_bar, u_bar=lqa.u_bar, lam_bar=lqa.lam_bar,
                           mu_bar=lqa.mu_bar)


@pytest.mark.parametrize("coupled", [True, False])
def test_singular_random_inertia_matches_dense(coupled):
    rng = np.random.default_rng(7 if coupled else 8)
    checked = 0
    for trial in range(30):
        nx, nu = int(rng.integers(1, 4)), int(rng.integers(1, 3))
        lqa = random_singular_lqa(rng, nx, nu, coupled)
        for s in ("i", "ii", "iii"):
            for N in range(1, 11):
                neg, zero, e = _dense_inertia(brute_force_reduced_hessian(lqa, N, s))
                nonzero = np.abs(e[np.abs(e) > 1e-8 * max(1.0, np.abs(e).max())]) if e.size else e
                if nonzero.size and nonzero.min() < 1e-5 * max(1.0, np.abs(e).max()):
                    continue  # an eigenvalue too close to the tolerance for a count
                cv = lq_ocp_convexity(lqa, N, s)
                assert (cv.n_negative, cv.n_zero) == (neg, zero), (trial, s, N, e)
                assert cv.inertia == "Riccati pivots"
                checked += 1
    assert checked > 400


def test_noisy_uncontrollable_mode_is_no_rank():
    """An exactly uncontrollable mode seen through Jacobians accurate to 1e-6 (an adaptive integrator): B's
    entry on that mode is 1e-9 instead of 0.  With ``derivative_rtol`` the recursion's rank decisions ignore
    it and agree with the dense test on the exact model (without, a 1e-9 singular value is a rank: the
    recursion's gains ~1/1e-9 lose digits, which the dense cross-check catches on small problems)."""
    from dataclasses import replace

    rng = np.random.default_rng(3)
    for trial in range(10):
        exact = random_lqa(rng, 3, 1, rng.uniform(-0.1, 0.3), uncontrollable=True)
        B = exact.B.copy()
        B[0] = 1e-9
        noisy = replace(exact, B=B, derivative_rtol=1e-6)
        for N in (2, 3, 5):
            neg, zero, e = _dense_inertia(brute_force_reduced_hessian(exact, N, "i"))
            if e.size and np.abs(e).min() < 1e-5:
                continue
            cv = lq_ocp_convexity(noisy, N, "i")
            assert (cv.n_negative, cv.n_zero, cv.dim) == (neg, zero, e.size), (trial, N, e)
            assert cv.inertia == "Riccati pivots"
