"""Feasible sets, viability kernels and closed-loop performance (lqempc.outlook) against independent truths:
closed forms, a linear program per grid point, the minimum-time map, and dense KKT solves written here."""

import numpy as np
import pytest
from scipy.optimize import linprog

import lqempc as lq
from lqempc.outlook.feasible import feasible_set, lq_feasible_sets, lq_viability_kernel, viability_kernel
from lqempc.outlook.performance import closed_loop_performance


def _linear(A, B, lo_x, hi_x, lo_u, hi_u, W=None, w=None):
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    nx, nu = B.shape
    W = np.eye(nx + nu) if W is None else W
    w = np.zeros(nx + nu) if w is None else w

    def cost(x, u):
        import casadi as ca

        z = ca.vertcat(x, u)
        return 0.5 * ca.mtimes([z.T, ca.DM(W), z]) + ca.mtimes(ca.DM(w).T, z)

    return lq.EconomicOCP(lambda x, u: ca_mul(A, x) + ca_mul(B, u), cost, nx, nu,
                          x_bounds=(lo_x, hi_x), u_bounds=(lo_u, hi_u))


def ca_mul(M, v):
    import casadi as ca

    return ca.mtimes(ca.DM(M), v)


# -- closed forms --------------------------------------------------------------------------------------------
def test_integrator_sets_are_the_closed_form():
    """``x⁺ = x + u``, ``|u| ≤ 1``, ``|x| ≤ 10``: scheme (i)'s set at N is ``|x − x̄| ≤ N`` within the box,
    (ii)/(iii)'s and the kernel are the whole box."""
    prob = _linear([[1.0]], [[1.0]], [-10], [10], [-1], [1], w=np.array([0.3, 0.0]))
    ss = lq.solve_steady_state(prob)
    xb = float(ss.x[0])
    assert xb == pytest.approx(-0.3, abs=1e-8)
    sets = lq_feasible_sets(lq.linearize(prob, ss), 12, "i", prob=prob)
    for S in sets:
        lo, hi = max(-10, xb - S.N), min(10, xb + S.N)
        assert S.volume_fraction() == pytest.approx((hi - lo) / 20, abs=1e-9)
        assert S.contains([lo + 1e-7]) and S.contains([hi - 1e-7])
        assert not S.contains([lo - 1e-3]) or lo == -10
        assert not S.contains([hi + 1e-3]) or hi == 10
        np.testing.assert_allclose(np.sort(S.boundary(dims=(0,)).ravel()), [lo, hi], atol=1e-9)
    assert feasible_set(prob, 3, "iii", steady_state=ss).volume_fraction() == pytest.approx(1.0)
    K = viability_kernel(prob, steady_state=ss)
    assert K.converged and K.volume_fraction() == pytest.approx(1.0)


def _lp_feasible(A, B, x0, N, box_x, box_u, terminal_zero: bool) -> bool:
    """Brute force: is there an input sequence keeping the box for N steps (and x_N = 0)?  One LP in
    ``u_0..u_{N-1}``, the states written out as ``x_k = A^k x0 + Σ A^{k-1-j} B u_j``."""
    nx, nu = B.shape
    rows, rhs, eq, eqr = [], [], [], []
    for k in range(1, N + 1):
        M = np.zeros((nx, N * nu))
        for j in range(k):
            M[:, j * nu:(j + 1) * nu] = np.linalg.matrix_power(A, k - 1 - j) @ B
        free = np.linalg.matrix_power(A, k) @ x0
        rows += [M, -M]
        rhs += [box_x[1] - free, free - box_x[0]]
        if k == N and terminal_zero:
            eq.append(M)
            eqr.append(-free)
    r = linprog(np.zeros(N * nu), A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                A_eq=np.vstack(eq) if eq else None, b_eq=np.concatenate(eqr) if eq else None,
                bounds=[(box_u[0], box_u[1])] * (N * nu), method="highs")
    return r.status == 0


def test_double_integrator_sets_against_an_lp_per_grid_point():
    """The double integrator's N-step sets of (i) and (ii) and its kernel, at every point of a grid, against
    a brute-force LP in the inputs (points within 1e-4 of the set's boundary left out)."""
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]])
    prob = _linear(A, B, [-5, -2], [5, 2], [-1], [1])
    ss = lq.solve_steady_state(prob)
    np.testing.assert_allclose(ss.x, 0, atol=1e-8)
    lqa = lq.linearize(prob, ss)
    grid = np.array(np.meshgrid(np.linspace(-5, 5, 15), np.linspace(-2, 2, 11))).reshape(2, -1).T
    box_x, box_u = (np.array([-5, -2.0]), np.array([5, 2.0])), (-1.0, 1.0)
    checked = 0
    for scheme, zero in (("i", True), ("ii", False)):
        for S in lq_feasible_sets(lqa, 6, scheme, prob=prob):
            P = S.polyhedron
            for x in grid:
                margin = np.min(P.h - P.H @ x) if P.H.size else np.inf
                if abs(margin) < 1e-4 * (1 + np.abs(P.H).max()) and not P.E.size:
                    continue
                assert S.contains(x, tol=1e-7) == _lp_feasible(A, B, x, S.N, box_x, box_u, zero), (scheme, S.N, x)
                checked += 1
    K = lq_viability_kernel(lqa, prob=prob)
    assert K.converged
    L = K.iterations + 1
    for x in grid:
        P = K.set.polyhedron
        if abs(np.min(P.h - P.H @ x)) < 1e-4 * (1 + np.abs(P.H).max()):
            continue
        assert K.contains(x, tol=1e-7) == _lp_feasible(A, B, x, L, box_x, box_u, False), x
        assert K.contains(x, tol=1e-7) <= _lp_feasible(A, B, x, L + 10, box_x, box_u, False), x
        checked += 1
    assert checked > 1000
    # (i)'s sets grow with N and lie inside (ii)'s
    S1 = lq_feasible_sets(lqa, 6, "i", prob=prob)
    S2 = lq_feasible_sets(lqa, 6, "ii", prob=prob)
    f1 = [s.volume_fraction() for s in S1]
    assert all(a <= b + 1e-12 for a, b in zip(f1, f1[1:]))
    assert all(a <= b.volume_fraction() + 1e-12 for a, b in zip(f1, S2))


def test_reactor_scheme_i_set_is_the_lq_models_min_time_map(cstr, cstr_ss):
    """The reactor's scheme (i) sets are segments of ``x_A + x_B = 1`` (the uncontrollable mode contracts by
    0.88 a step and never reaches 0), and ``x ∈ X_N`` iff the minimum-time map of the LQ model itself
    (``lq.lq_model``, phase-1 NLPs) gives ``N_min(x) ≤ N``."""
    from lqempc.lq.approximation import lq_model

    lqa = lq.linearize(cstr, cstr_ss)
    sets = lq_feasible_sets(lqa, 8, "i", prob=cstr)
    assert all(S.dimension == 1 for S in sets)
    t = np.linspace(0.02, 0.98, 13)
    on_line = np.column_stack([t, 1 - t])
    off_line = on_line[::3] + np.array([0.02, 0.0])
    res = lq.min_time_map(lq_model(lqa), np.vstack([on_line, off_line]), 8, serial=True)
    Nmin = [r.N for r in res]
    assert all(n is None for n in Nmin[len(on_line):])
    for S in sets:
        for x, n in zip(np.vstack([on_line, off_line]), Nmin):
            ends = S.boundary()
            near_end = np.min(np.abs(ends[:, 0] - x[0])) < 2e-3
            if near_end:
                continue
            assert S.contains(x) == (n is not None and n <= S.N), (S.N, x, n)


def test_feasible_sets_do_not_change_with_units(cstr, cstr_ss):
    """The same reactor with x_B in per mille: the same sets, mapped (volume fractions and membership)."""
    import casadi as ca

    k = 1000.0
    F, L = cstr.dynamics, cstr.stage_cost
    milli = lq.EconomicOCP(lambda x, u: ca.vertcat(F(ca.vertcat(x[0], x[1] / k), u)[0],
                                                   k * F(ca.vertcat(x[0], x[1] / k), u)[1]),
                           lambda x, u: L(ca.vertcat(x[0], x[1] / k), u), 2, 1,
                           x_bounds=([0, 0], [1, k]), u_bounds=([0], [20]))
    for scheme in ("i", "ii"):
        a = feasible_set(cstr, 4, scheme, steady_state=cstr_ss)
        b = feasible_set(milli, 4, scheme)
        assert a.volume_fraction() == pytest.approx(b.volume_fraction(), abs=1e-9)
        for x in ([0.55, 0.45], [0.3, 0.7], [0.9, 0.3], [0.5, 0.5]):
            assert a.contains(x) == b.contains([x[0], k * x[1]])


def test_sampled_scheme_i_set_is_the_min_time_map(cstr, cstr_ss):
    S = feasible_set(cstr, 6, "i", steady_state=cstr_ss, method="sampled", resolution=5)
    res = lq.min_time_map(cstr, S.samples, 6, steady_state=cstr_ss, serial=True)
    assert [bool(v) for v in S.feasible] == [r.N is not None and r.N <= 6 for r in res]
    assert "5 × 5 grid" in S.resolution
    with pytest.raises(ValueError, match="sample points"):
        S.contains([0.123, 0.456])


def test_bad_arguments_are_one_line(cstr, cstr_ss):
    with pytest.raises(lq.ModelError, match="method must be"):
        feasible_set(cstr, 3, "i", steady_state=cstr_ss, method="exact")
    with pytest.raises(lq.ModelError, match="box must be"):
        feasible_set(cstr, 3, "i", steady_state=cstr_ss, box=([0, 0], [1]))
    with pytest.raises(lq.ModelError, match="benchmark must be"):
        closed_loop_performance(cstr, [[0.5, 0.5]], [2], benchmark="i", serial=True)


# -- closed-loop performance ---------------------------------------------------------------------------------
def _dense_ocp(A, B, W, w, x0, N, lam_bar, xb, ub, terminal):
    """min Σ_{k<N} ½zᵀWz + wᵀz (+ λ̄ᵀx_N) s.t. x_{k+1} = A x_k + B u_k, x_0 given (and x_N = x̄ for (i)):
    one dense KKT solve; returns the states and inputs."""
    nx, nu = B.shape
    n = N * (nx + nu) + nx
    Hm, g = np.zeros((n, n)), np.zeros(n)
    for k in range(N):
        i = k * (nx + nu)
        Hm[i:i + nx + nu, i:i + nx + nu] = W
        g[i:i + nx + nu] = w
    if terminal == "iii":
        g[-nx:] += lam_bar
    rows, rhs = [], []
    E = np.zeros((nx, n)); E[:, :nx] = np.eye(nx); rows.append(E); rhs.append(x0)
    for k in range(N):
        i, j = k * (nx + nu), (k + 1) * (nx + nu)
        E = np.zeros((nx, n)); E[:, i:i + nx] = A; E[:, i + nx:i + nx + nu] = B; E[:, j:j + nx] = -np.eye(nx)
        rows.append(E); rhs.append(np.zeros(nx))
    if terminal == "i":
        E = np.zeros((nx, n)); E[:, -nx:] = np.eye(nx); rows.append(E); rhs.append(xb)
    C, d = np.vstack(rows), np.concatenate(rhs)
    K = np.block([[Hm, C.T], [C, np.zeros((C.shape[0], C.shape[0]))]])
    sol = np.linalg.solve(K, np.concatenate([-g, d]))[:n]
    Z = sol[:-nx].reshape(N, nx + nu)
    return np.vstack([Z[:, :nx], sol[-nx:]]), Z[:, nx:]


def test_performance_against_dense_kkt_solves_on_a_convex_lq_model():
    """A convex LQ model without active constraints: every closed loop and the benchmark by dense KKT
    solves written here; lqempc's closed-loop costs, benchmark and regret equal them, and no closed loop
    beats the benchmark."""
    A = np.array([[0.9, 0.2], [0.0, 0.8]])
    B = np.array([[0.0], [0.5]])
    W = np.array([[2.0, 0.3, 0.1], [0.3, 1.0, 0.0], [0.1, 0.0, 0.5]])
    w = np.array([-1.0, 0.5, 0.2])
    prob = _linear(A, B, [-50, -50], [50, 50], [-50], [50], W=W, w=w)
    ss = lq.solve_steady_state(prob)
    nx = 2
    # the SOP in closed form: W z + w + [A − I, B]ᵀ λ = 0, (A − I) x + B u = 0
    M = np.hstack([A - np.eye(nx), B])
    kkt = np.block([[W, M.T], [M, np.zeros((nx, nx))]])
    zl = np.linalg.solve(kkt, np.concatenate([-w, np.zeros(nx)]))
    np.testing.assert_allclose(ss.x, zl[:nx], atol=1e-8)
    np.testing.assert_allclose(ss.lam, zl[3:], atol=1e-7)
    xb, ub, lam = zl[:nx], zl[nx:3], zl[3:]
    ell = lambda x, u: 0.5 * np.concatenate([x, u]) @ W @ np.concatenate([x, u]) + w @ np.concatenate([x, u])
    T, X0, Ns = 60, np.array([[1.5, -1.0], [-2.0, 2.0]]), [1, 3, 8]
    perf = closed_loop_performance(prob, X0, Ns, T=T, serial=True, steady_state=ss)
    by = {(r.scheme, r.N, r.x0): r for r in perf.rows}
    for i, x0 in enumerate(X0):
        Xb, Ub = _dense_ocp(A, B, W, w, x0, T, lam, xb, ub, "iii")
        J_star = sum(ell(Xb[k], Ub[k]) for k in range(T)) - T * ell(xb, ub) + lam @ (Xb[-1] - xb)
        for scheme in ("i", "ii", "iii"):
            for N in Ns:
                r = by[(scheme, N, tuple(map(float, x0)))]
                if scheme == "i" and N * B.shape[1] < nx:  # x_N = x̄ in one step: infeasible from these states
                    assert r.status == "closed loop failed" and np.isnan(r.regret)
                    continue
                x, J = x0.copy(), 0.0
                for _ in range(T):
                    Xn, Un = _dense_ocp(A, B, W, w, x, N, lam, xb, ub, scheme)
                    J += ell(x, Un[0]) - ell(xb, ub)
                    x = A @ x + B @ Un[0]
                assert r.benchmark_cost == pytest.approx(J_star, rel=1e-6, abs=1e-7)
                assert r.closed_loop_cost == pytest.approx(J, rel=1e-5, abs=1e-6), (scheme, N)
                assert r.terminal_term == pytest.approx(lam @ (x - xb), rel=1e-5, abs=1e-6)
                assert r.regret >= -1e-6 and r.status == "ok"
    s = perf.summary()
    assert s[("iii", 8)]["worst"] <= s[("ii", 8)]["worst"] + 1e-9


def test_the_report_has_both_sections_with_their_figures(quick_report):
    """``reproduce``: the "Feasible sets" and "Closed-loop performance" sections, their figures on disk, and
    numbers that agree with the library called here."""
    out, rep = quick_report
    md = (out / "report.md").read_text()
    assert "## Feasible sets" in md and "## Closed-loop performance" in md
    assert (out / "feasible_sets.png").stat().st_size > 1000 and (out / "performance.png").stat().st_size > 1000
    fs = rep["feasible_sets"]
    assert fs["kernel"]["converged"] and all(d == 1 for d in fs["i"]["dimension"])
    # the nonlinear (i) counts are the min-time map's
    Ns = [r["N"] for r in rep["min_time"]]
    assert fs["i_sampled"]["feasible"] == [sum(1 for n in Ns if n is not None and n <= N) for N in fs["N"]]
    summ = {(r["scheme"], r["N"]): r for r in rep["performance"]["summary"]}
    for N in {r["N"] for r in summ.values()}:
        assert summ[("iii", N)]["worst"] < summ[("ii", N)]["worst"]
    assert all(r["regret"] is None or r["regret"] > -1e-6 for r in rep["performance"]["rows"])
