"""The Newton–Riccati fast path of OCPSolver: its step, its verdicts and its solutions."""

import pathlib

import casadi as ca
import numpy as np
import pytest

import lqempc as lq
from lqempc.ocp.newton.method import RiccatiNewton
from lqempc.cli import load_factory
from lqempc.model.problem import Scheme
from lqempc.lq.euler_lagrange import euler_lagrange_residuals, max_residual

tank3 = load_factory(str(pathlib.Path(__file__).parent / "data" / "hostile_models.py") + ":tank3")


def _h_model():
    """Two states, two inputs, a nonlinear path constraint h (so the auxiliary u_N exists)."""
    return lq.EconomicOCP(lambda x, u: ca.vertcat(0.8 * x[0] + 0.1 * x[1] * u[0], 0.9 * x[1] + 0.3 * u[1] ** 2 + 0.1 * u[1]),
                          lambda x, u: (x[0] - 1) ** 2 + x[1] ** 2 + u[0] ** 2 + 0.5 * u[1] ** 2 - u[0] * x[0] - x[1],
                          2, 2, x_bounds=([-5, -5], [5, 5]), u_bounds=([-5, -5], [5, 5]),
                          constraints=lambda x, u: ca.vertcat(x[0] ** 2 + u[1] - 4, x[1] * u[0] - 3))


def _dense_newton_step(prob, N, scheme, ss, x0, X, U, lam, nu_t=None):
    """The same Newton step from the full KKT matrix of the equality-constrained NLP, written out
    here in SX and solved densely (no Riccati, no lqempc graph)."""
    nx, nu = prob.nx, prob.nu
    Xs = [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)]
    Us = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
    w = ca.vertcat(*Xs, *Us)
    J = sum(prob.ell(Xs[k], Us[k]) for k in range(N))
    if scheme is Scheme.LINEAR_PENALTY:
        J += ca.dot(ss.lam, Xs[N])
    g = ca.vertcat(x0 - Xs[0], *[prob.f(Xs[k], Us[k]) - Xs[k + 1] for k in range(N)])
    if scheme is Scheme.TERMINAL_EQUALITY:
        g = ca.vertcat(g, Xs[N] - ss.x)
        lam = np.vstack([lam, nu_t])
    lg = ca.SX.sym("lg", g.shape[0])
    Lag = J + ca.dot(lg, g)
    F = ca.Function("kkt", [w, lg], [ca.hessian(Lag, w)[0], ca.gradient(J, w), g, ca.jacobian(g, w)])
    wv = np.concatenate([X.ravel(), U.ravel()])
    H, gJ, gv, Jg = (np.asarray(v.full()) for v in F(wv, lam.ravel()))
    n, m = wv.size, gv.size
    K = np.block([[H, Jg.T], [Jg, np.zeros((m, m))]])
    rhs = -np.concatenate([gJ.ravel(), gv.ravel()])
    sol = np.linalg.lstsq(K, rhs, rcond=None)[0]  # singular where x_N = x̄ is rank-deficient
    dw, lam_new = sol[:n], sol[n:]
    out = [dw[:(N + 1) * nx].reshape(N + 1, nx), dw[(N + 1) * nx:].reshape(N, nu), lam_new[:(N + 1) * nx].reshape(N + 1, nx)]
    if scheme is Scheme.TERMINAL_EQUALITY:
        out.append(lam_new[(N + 1) * nx:])
    return out, K, rhs


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("model", ["cstr", "chain", "h", "tank3"])
@pytest.mark.parametrize("scheme, form", [(Scheme.TERMINAL_EQUALITY, "nu"), (Scheme.TERMINAL_EQUALITY, "rows"),
                                          (Scheme.FREE, "nu"), (Scheme.LINEAR_PENALTY, "nu")])
def test_riccati_step_equals_dense_kkt_solve(model, scheme, form, compiled, monkeypatch):
    """The Riccati step against the dense KKT matrix of the same Newton step.  In scheme (i) the
    reactor and the chain have uncontrollable modes: the KKT matrix is singular, the primal step is
    still unique, and the Riccati multipliers must solve the KKT system (any valid multiplier).
    Both forms of the backward recursion: compiled (small stages) and numpy (large ones); in scheme (i) both
    forms of x_N = x̄: its multiplier ν in x̂, and rows carried back from the last stage."""
    import lqempc.lq.riccati.homogeneous

    monkeypatch.setattr(lqempc.lq.riccati.homogeneous, "COMPILED_MAX", 10 ** 6 if compiled else 0)
    prob = {"cstr": lq.models.cstr, "chain": lambda: lq.models.cstr_chain(2), "h": _h_model, "tank3": tank3}[model]()
    ss = lq.solve_steady_state(prob)
    N = 6
    rng = np.random.default_rng(7)
    X = ss.x + 0.05 * rng.standard_normal((N + 1, prob.nx)) * np.maximum(np.abs(ss.x), 0.1)
    U = ss.u + 0.05 * rng.standard_normal((N, prob.nu)) * np.maximum(np.abs(ss.u), 0.1)
    lam = ss.lam + 0.1 * rng.standard_normal((N + 1, prob.nx)) * np.maximum(np.abs(ss.lam), 1.0)
    nu = ss.lam + 0.1 * rng.standard_normal(prob.nx)
    x0 = X[0] + 0.02
    te = scheme is Scheme.TERMINAL_EQUALITY
    if te and model in ("cstr", "chain"):
        # the linearised x_N = x̄ is reachable only from the reachable set: put the iterate's
        # gaps there (a feasible trajectory of the model through x̂ = x0, ending at x̄)
        ref = lq.solve_ocp(prob, x0 := ss.x + 0.05 * np.array([1, -1] * (prob.nx // 2)), N, "i", steady_state=ss)
        assert ref.success
        X, U = ref.x + 1e-3 * rng.standard_normal(ref.x.shape), ref.u
        X[-1] = ss.x
    nw = RiccatiNewton(prob, N, scheme, ss)
    none = np.zeros((N + 1, prob.ng), bool)  # no row in the working set: the step of the equality NLP
    st = nw._evaluate(X, U, lam, np.zeros((N + 1, prob.ng)), None)
    step = (nw.step if form == "nu" else nw.rows_step)(x0, X, st, none)  # ν in x̂, or x_N = x̄ as rows
    assert not isinstance(step, str), step
    step = step[:3] + step[4:]  # (dX, dU, λ, ν): the working set's μ is empty here
    ref, K, rhs = _dense_newton_step(prob, N, scheme, ss, x0, X, U, lam, nu)
    # with uncontrollable modes the KKT matrix of (i) is singular in exact arithmetic and has a
    # condition number of about 1e10 here: both solutions solve it to 1e-13, the primal parts agree
    # to about 1e-7 only
    loose = te and model in ("cstr", "chain")
    for mine, theirs in zip(step[:2], ref[:2]):
        np.testing.assert_allclose(mine, theirs, rtol=1e-8, atol=(1e-6 if loose else 1e-9) * max(1.0, np.abs(theirs).max()))
    mult = np.concatenate([step[2].ravel()] + ([step[3]] if te else []))
    sol = np.concatenate([step[0].ravel(), step[1].ravel(), mult])
    # round-off of K @ sol grows with |sol|: the multipliers of a singular (i) can be large (the rows form's
    # differ from the least-squares ones: both solve the system)
    assert np.abs(K @ sol - rhs).max() < 1e-9 * max(1.0, np.abs(rhs).max(), np.abs(sol).max())
    if not te or model in ("h", "tank3"):  # unique multipliers
        np.testing.assert_allclose(mult, np.concatenate([ref[2].ravel()] + ([ref[3]] if te else [])),
                                   rtol=1e-8, atol=1e-9 * max(1.0, np.abs(mult).max()))


@pytest.mark.parametrize("model, x0s", [
    ("cstr", [[0.3, 0.6], [0.6, 0.3], [0.45, 0.55]]),
    ("chain", None),
    ("h", [[0.5, 0.2], [1.2, -0.3]]),
    ("tank3", [[0.5, 0.8, 1.0], [1.5, 1.0, 2.0]]),
])
@pytest.mark.parametrize("scheme", ["ii", "iii"])
def test_newton_solutions_equal_ipopt(model, x0s, scheme):
    prob = {"cstr": lq.models.cstr, "chain": lambda: lq.models.cstr_chain(3), "h": _h_model, "tank3": tank3}[model]()
    ss = lq.solve_steady_state(prob)
    x0s = x0s or [0.9 * ss.x + 0.05, 1.1 * ss.x - 0.05]
    fast = lq.OCPSolver(prob, 12, scheme, steady_state=ss)
    ref = lq.OCPSolver(prob, 12, scheme, steady_state=ss, method="ipopt")
    for x0 in x0s:
        a, b = fast.solve(x0), ref.solve(x0)
        assert a.solver == "newton-riccati" and a.success, a.message
        assert b.success and np.all(b.mu < 1e-6)  # nothing active: the fast path applies
        np.testing.assert_allclose(a.x, b.x, atol=1e-7)
        np.testing.assert_allclose(a.u, b.u, atol=1e-7)
        np.testing.assert_allclose(a.lam, b.lam, atol=1e-6 * max(1.0, np.abs(b.lam).max()))
        assert a.cost == pytest.approx(b.cost, rel=1e-9, abs=1e-9)
        res = euler_lagrange_residuals(prob, a, scheme, x0, x_bar=ss.x, lam_bar=ss.lam, u_terminal=a.u_terminal)
        assert max_residual(res) < 1e-7 * max(1.0, np.abs(a.lam).max())


def test_active_bound_in_the_working_set():
    """With the optimum on the input bound the fast path keeps the bound in its working set; its
    solution, multipliers included, is Ipopt's."""
    prob = lq.models.bound_active()
    ss = lq.solve_steady_state(prob)
    nw = RiccatiNewton(prob, 8, Scheme.LINEAR_PENALTY, ss)
    r = nw.solve(np.array([0.5]), np.full((9, 1), 0.5), np.full((8, 1), 0.5), None)
    k = prob.g_names().index("u[0] <= ub")
    assert r.success and r.active[:8, k].all()
    a = lq.OCPSolver(prob, 8, "iii", steady_state=ss).solve([0.5])
    b = lq.OCPSolver(prob, 8, "iii", steady_state=ss, method="ipopt").solve([0.5])
    assert a.success and a.solver == "newton-riccati", a.message
    np.testing.assert_allclose(a.u, b.u, atol=1e-7)
    np.testing.assert_allclose(a.mu, b.mu, atol=1e-6)
    np.testing.assert_allclose(a.lam, b.lam, atol=1e-6)


def _zoo(name):
    return {"evaporator": lq.models.evaporator, "jacketed": lq.models.jacketed_cstr,
            "van_de_vusse": lq.models.van_de_vusse, "williams_otto": lq.models.williams_otto,
            "h": _h_model}[name]()


@pytest.mark.parametrize("name", ["jacketed", "van_de_vusse", "williams_otto", "h"])
@pytest.mark.parametrize("scheme", ["ii", "iii"])
def test_working_set_solutions_equal_ipopt(name, scheme):
    """Optima on state bounds (Williams–Otto), on a mixed path constraint and a state bound (jacketed
    CSTR), on an input bound (van de Vusse): the fast path's KKT point equals Ipopt's, its
    multipliers are non-negative and the Euler–Lagrange residuals vanish."""
    prob = _zoo(name)
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    rng = np.random.default_rng(1)
    d = rng.standard_normal(prob.nx)
    x0 = np.clip(ss.x + 2e-3 * lqa.scaling.x * d / np.linalg.norm(d), prob.x_lb, prob.x_ub)
    N = 6
    fast = lq.OCPSolver(prob, N, scheme, steady_state=ss)
    ref = lq.OCPSolver(prob, N, scheme, steady_state=ss, options=lq.OCPOptions(
        method="ipopt", ipopt={"tol": 1e-12, "mu_strategy": "monotone", "mu_target": 0.0}))
    b = ref.solve(x0)
    if not b.success:
        pytest.skip(f"{name}: infeasible from this initial state ({b.message})")
    a = fast.solve(x0)
    assert a.success and a.solver == "newton-riccati", a.message
    sx, su = lqa.scaling.x, lqa.scaling.u
    # Ipopt stops about √tol inside weakly active rows: compare at that accuracy, scaled by the ranges
    np.testing.assert_allclose((a.x - b.x) / sx, 0, atol=1e-5)
    np.testing.assert_allclose((a.u - b.u) / su, 0, atol=1e-5)
    assert np.all(a.mu >= 0)
    res = euler_lagrange_residuals(prob, a, scheme, x0, x_bar=ss.x, lam_bar=ss.lam, u_terminal=a.u_terminal)
    assert max_residual(res) < 1e-7 * max(1.0, np.abs(a.lam).max(), np.abs(a.mu).max())
    assert a.cost <= b.cost + 1e-9 * max(1.0, abs(b.cost))


def test_evaporator_has_no_local_solution_near_its_steady_state():
    """The evaporator's optimum lies on X2 >= 25 %, where its Lagrangian Hessian is indefinite: held
    at every stage, the bound's multiplier at the last stage is zero (from x̄) or negative, and
    without it the last stage is not convex.  So the horizon-6 OCP of scheme (iii) has no local
    minimiser near x̄: the fast path declines, and Ipopt's solution from x̄ itself leaves x̄ for a
    cheaper trajectory."""
    prob = lq.models.evaporator()
    ss = lq.solve_steady_state(prob)
    nw = RiccatiNewton(prob, 6, Scheme.LINEAR_PENALTY, ss)
    r = nw.solve(ss.x, np.tile(ss.x, (7, 1)), np.tile(ss.u, (6, 1)), None)  # x̄ is a KKT point, a saddle
    assert not r.success and "no local minimiser" in r.status
    r = nw.solve(ss.x + [0.0, 0.1], np.tile(ss.x, (7, 1)), np.tile(ss.u, (6, 1)), None)
    assert not r.success
    sol = lq.solve_ocp(prob, ss.x, 6, "iii", steady_state=ss)
    stay = 6 * ss.cost + ss.lam @ ss.x  # the cost of staying at x̄
    assert sol.success and sol.cost < stay - 1.0 and np.abs(sol.x - ss.x).max() > 1.0


def test_indefinite_reduced_hessian_is_refused():
    """indefinite_storage: the LQ-OCP of scheme (ii) is not convex, so no Newton step is taken."""
    prob = lq.models.indefinite_storage()
    ss = lq.solve_steady_state(prob)
    nw = RiccatiNewton(prob, 4, Scheme.FREE, ss)
    r = nw.solve(ss.x + 0.1, np.tile(ss.x, (5, 1)), np.tile(ss.u, (4, 1)), None)
    assert not r.success and r.status == "reduced Hessian not positive definite"


def test_no_convergence_is_a_failure_not_a_result():
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    nw = RiccatiNewton(prob, 10, Scheme.LINEAR_PENALTY, ss, max_iter=0)
    r = nw.solve(np.array([0.3, 0.6]), np.tile(ss.x, (11, 1)), np.tile(ss.u, (10, 1)), None)
    assert not r.success and "no convergence" in r.status and np.isnan(r.cost)


def test_working_set_update_equals_the_stage_by_stage_rule():
    """update_working_set (vectorised) against the rule written stage by stage: drop the most negative
    multiplier, else add the most violated row, one change per stage."""
    from lqempc.ocp.newton.stage_rows import update_working_set

    def by_stage(W, mu, g, tm, tg):
        changed = False
        for k in range(W.shape[0]):
            neg = np.where(W[k], mu[k], np.inf)
            j = int(np.argmin(neg))
            if neg[j] < -tm:
                W[k, j], changed = False, True
                continue
            viol = np.where(W[k], -np.inf, g[k])
            j = int(np.argmax(viol))
            if viol[j] > tg:
                W[k, j], changed = True, True
        return changed

    rng = np.random.default_rng(0)
    for _ in range(500):
        n, m = rng.integers(1, 8), rng.integers(1, 9)
        W = rng.random((n, m)) < 0.4
        mu = rng.standard_normal((n, m)) * (rng.random((n, m)) < 0.5)
        g = rng.standard_normal((n, m))
        g[rng.random((n, m)) < 0.2] = -np.inf
        W1, W2 = W.copy(), W.copy()
        assert by_stage(W1, mu, g, 0.1, 0.1) == update_working_set(W2, mu, g, 0.1, 0.1)
        assert (W1 == W2).all()


@pytest.mark.parametrize("model, carried", [("jacketed_cstr", True), ("evaporator", False), ("van_de_vusse", False)])
def test_rows_held_equal_the_dense_kkt_step(model, carried):
    """A Newton step with the working set of Ipopt's solution, against the dense KKT system of the same step
    with the working set's rows as equalities at their own stages (written here in SX, solved densely): its
    primal step, adjoints and the rows' multipliers.  The jacketed CSTR holds three rows at one stage (the feed
    at its bound, the jacket's h, and T <= T_max at the next stage) on two inputs: the step carries the
    remainder to the earlier stages.  The evaporator (X₂ >= 25) and van de Vusse (Q̇_K <= 0) hold one row a
    stage, every stage at once (:mod:`lqempc.ocp.newton.batch`)."""
    from lqempc.ocp.newton.batch import reduced_batched
    from lqempc.ocp.newton.step import homogeneous, reduced

    prob = getattr(lq.models, model)()
    ss = lq.solve_steady_state(prob, n_starts=2)
    sc = lq.linearize(prob, ss).scaling
    x0 = np.clip(ss.x + 0.05 * sc.x * np.where(np.arange(prob.nx) % 2, -1.0, 1.0), prob.x_lb, prob.x_ub)
    N = 20
    ref = lq.solve_ocp(prob, x0, N, "iii", steady_state=ss, method="ipopt")
    assert ref.success
    nw = RiccatiNewton(prob, N, Scheme.LINEAR_PENALTY, ss)
    W = nw.initial_working_set(ref.mu)
    assert W.any()
    rng = np.random.default_rng(3)
    X = ref.x + 1e-4 * rng.standard_normal(ref.x.shape) * sc.x
    X[0] = x0
    U = ref.u + 1e-4 * rng.standard_normal(ref.u.shape) * sc.u
    lam, mu = ref.lam, np.where(W, ref.mu, 0.0)
    st = nw._evaluate(X, U, lam, mu, None)
    rows = reduced(nw.step, st, X, W.copy())[6]
    assert any(r is not None and r.n_carried for r in rows) == carried  # rows are carried back, or not
    Jt, Ht, _, c = homogeneous(nw.step, X, st)
    assert (reduced_batched(nw.step, st, W, Jt, Ht, c) is None) == carried  # every stage at once where none carries
    step = nw.step(x0, X, st, W.copy())
    assert not isinstance(step, str), step
    dX, dU, lam_new, mu_new, _ = step
    # the dense KKT system: dynamics and the working set's rows as equalities
    nx, nu = prob.nx, prob.nu
    Xs = [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)]
    Us = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
    w = ca.vertcat(*Xs, *Us)
    J = sum(prob.ell(Xs[k], Us[k]) for k in range(N)) + ca.dot(ss.lam, Xs[N])
    eqs = [x0 - Xs[0]] + [prob.f(Xs[k], Us[k]) - Xs[k + 1] for k in range(N)]
    act = [(k, j) for k in range(N + 1) for j in np.nonzero(W[k])[0]]
    rows_g = [prob.g(Xs[k], Us[k] if k < N else ss.u)[int(j)] for k, j in act]
    g = ca.vertcat(*eqs, *rows_g)
    ld = ca.SX.sym("ld", g.shape[0])
    F = ca.Function("kkt", [w, ld], [ca.hessian(J + ca.dot(ld, g), w)[0], ca.gradient(J, w), g, ca.jacobian(g, w)])
    wv = np.concatenate([X.ravel(), U.ravel()])
    duals = np.concatenate([lam.ravel(), [mu[k, j] for k, j in act]])
    H, gJ, gv, Jg = (np.asarray(v.full()) for v in F(wv, duals))
    n, m = wv.size, gv.size
    K = np.block([[H, Jg.T], [Jg, np.zeros((m, m))]])
    sol = np.linalg.solve(K, -np.concatenate([gJ.ravel(), gv.ravel()]))
    dw, dual = sol[:n], sol[n:]
    dXd = dw[:(N + 1) * nx].reshape(N + 1, nx)
    np.testing.assert_allclose(dX / sc.x, dXd / sc.x, atol=1e-8 * np.abs(dXd / sc.x).max() + 1e-12, rtol=1e-6)
    np.testing.assert_allclose(dU / sc.u, dw[(N + 1) * nx:].reshape(N, nu) / sc.u, atol=1e-8)
    lam_d = dual[:(N + 1) * nx].reshape(N + 1, nx)
    np.testing.assert_allclose(lam_new, lam_d, rtol=1e-6, atol=1e-9 * np.abs(lam_d).max())
    mu_d = dual[(N + 1) * nx:]
    np.testing.assert_allclose([mu_new[k, j] for k, j in act], mu_d, rtol=1e-6, atol=1e-9 * np.abs(mu_d).max())


def test_the_jacketed_cstr_solution_is_polished_through_carried_rows():
    """Ipopt's solution of the jacketed CSTR (its degenerate stage included) is polished to a certified KKT point
    by Newton–Riccati steps on its active set; the polished point equals Ipopt's and solves the Euler–Lagrange
    equations."""
    from lqempc.lq.euler_lagrange import euler_lagrange_residuals, max_residual

    prob = lq.models.jacketed_cstr()
    ss = lq.solve_steady_state(prob, n_starts=2)
    sc = lq.linearize(prob, ss).scaling
    x0 = np.clip(ss.x + 0.05 * sc.x * np.array([1.0, -1.0]), prob.x_lb, prob.x_ub)
    sol = lq.solve_ocp(prob, x0, 20, "iii", steady_state=ss)
    ref = lq.solve_ocp(prob, x0, 20, "iii", steady_state=ss, method="ipopt")
    assert sol.success and "polished by newton-riccati" in sol.message
    np.testing.assert_allclose((sol.u - ref.u) / sc.u, 0, atol=1e-5)
    assert sol.cost == pytest.approx(ref.cost, rel=1e-8)
    res = euler_lagrange_residuals(prob, sol, "iii", x0, x_bar=ss.x, lam_bar=ss.lam)
    assert max_residual(res) < 1e-8


def test_the_initial_working_set_does_not_depend_on_the_inputs_units():
    """van de Vusse with its heat input in MJ/h instead of kJ/h: the same rows start in the working set, and
    Newton–Riccati solves the closed-loop OCP of scheme (ii) (both inputs at their bounds) in both units."""
    ref = lq.models.van_de_vusse()
    k = 1000.0
    scaled = lq.EconomicOCP(lambda x, u: ref.f(x, ca.vertcat(u[0], k * u[1])),
                            lambda x, u: ref.ell(x, ca.vertcat(u[0], k * u[1])), ref.nx, ref.nu,
                            x_bounds=ref.x_bounds, u_bounds=(ref.u_lb / [1.0, k], ref.u_ub / [1.0, k]),
                            name="van de Vusse, MJ/h")
    x0 = lq.sobol_states(ref, 2, seed=0)[0]
    patterns = []
    for prob in (ref, scaled):
        ss = lq.solve_steady_state(prob, n_starts=2)
        sol = lq.solve_ocp(prob, x0, 8, "ii", steady_state=ss, method="ipopt")
        nw = RiccatiNewton(prob, 8, Scheme.FREE, ss)
        patterns.append(nw.initial_working_set(sol.mu))
        solver = lq.OCPSolver(prob, 8, "ii", steady_state=ss)
        first = solver.solve(x0)
        x1 = np.asarray(prob.f(x0, first.u[0]), float).ravel()
        nxt = solver.solve(x1, warm_start=lq.shift_solution(first))
        assert nxt.success and nxt.solver == "newton-riccati", nxt.message
    np.testing.assert_array_equal(patterns[0], patterns[1])
    assert patterns[0][1:8, 8:10].all()  # both inputs' upper bounds


def test_scheme_i_pivots_on_the_terminal_constraint_set():
    """van de Vusse from a hard state of its scheme (i) sample: the free-end pivots (ν in x̂) are indefinite at
    Ipopt's solution, the reduced Hessian on {x_N = x̄} is not; with x_N = x̄ carried back as rows, Newton–Riccati
    certifies and polishes the solution, equal to Ipopt's."""
    prob = lq.models.van_de_vusse()
    ss = lq.solve_steady_state(prob)
    sc = lq.linearize(prob, ss).scaling
    x0 = np.array([5.43882032, 2.07510701, 94.94331853, 113.84146599])
    ref = lq.solve_ocp(prob, x0, 20, "i", steady_state=ss, method="ipopt")
    nw = RiccatiNewton(prob, 20, Scheme.TERMINAL_EQUALITY, ss)
    W = nw.initial_working_set(ref.mu)
    st = nw._evaluate(ref.x, ref.u, ref.lam, np.where(W, ref.mu, 0.0), None)
    assert not nw.step.pivots_positive(st, ref.x, W) and nw.rows_step.pivots_positive(st, ref.x, W)
    sol = lq.solve_ocp(prob, x0, 20, "i", steady_state=ss)
    assert sol.success and "polished by newton-riccati" in sol.message
    np.testing.assert_allclose((sol.u - ref.u) / sc.u, 0, atol=1e-5)
    np.testing.assert_allclose(sol.x[-1], ss.x, atol=1e-9 * np.abs(ss.x).max())
    res = euler_lagrange_residuals(prob, sol, "i", x0, x_bar=ss.x, lam_bar=ss.lam)
    assert max_residual(res) < 1e-8
