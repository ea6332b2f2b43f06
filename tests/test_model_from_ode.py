"""Continuous-time models: discretisation orders, CasADi integrators, caching, built-in ODE models."""

import warnings

import casadi as ca
import numpy as np
import pytest

import lqempc as lq
from lqempc.core import cache


def _ode(x, u):
    return ca.vertcat(-x[0] ** 2, x[0] * u[0])


def _exact(x0, u, t):
    """ẋ1 = -x1², ẋ2 = x1 u: x1 = x1(0)/(1 + x1(0) t), x2 = x2(0) + u ln(1 + x1(0) t)."""
    return np.array([x0[0] / (1 + x0[0] * t), x0[1] + u * np.log1p(x0[0] * t)])


def _error(method, steps, **kw):
    prob = lq.EconomicOCP.from_ode(_ode, lambda x, u: x[0], 2, 1, 1.0, method=method, steps=steps, **kw)
    x0, u = np.array([1.0, 0.5]), 0.7
    return np.abs(np.asarray(prob.f(x0, u)).ravel() - _exact(x0, u, 1.0)).max()


@pytest.mark.parametrize("method,kw,ratio", [("euler", {}, 2.0), ("rk4", {}, 16.0),
                                             ("collocation", {"degree": 2}, 8.0),
                                             ("collocation", {"degree": 3}, 32.0)])
def test_order_by_step_halving(method, kw, ratio):
    n = {"euler": 64, "rk4": 8, "collocation": 4}[method]
    e1, e2 = _error(method, n, **kw), _error(method, 2 * n, **kw)
    assert e2 < e1
    assert ratio * 0.8 < e1 / e2 < ratio * 1.25, (e1, e2, e1 / e2)


def test_rk4_equals_hand_written_map():
    h = 0.3
    prob = lq.EconomicOCP.from_ode(_ode, lambda x, u: x[0] ** 2 + u[0] ** 2, 2, 1, h, method="rk4")

    def f(x, u):
        return np.array([-x[0] ** 2, x[0] * u])

    def rk4(x, u):
        k1 = f(x, u); k2 = f(x + h / 2 * k1, u); k3 = f(x + h / 2 * k2, u); k4 = f(x + h * k3, u)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    rng = np.random.default_rng(0)
    for _ in range(5):
        x, u = rng.uniform(0.1, 1.0, 2), rng.uniform(-1, 1)
        np.testing.assert_allclose(np.asarray(prob.f(x, u)).ravel(), rk4(x, u), atol=1e-12, rtol=0)
    # no call nodes: the map is one flat SX graph
    F = prob.f
    assert F.is_a("SXFunction")
    assert not any(F.instruction_id(k) == ca.OP_CALL for k in range(F.n_instructions()))
    assert prob.continuous["method"] == "rk4" and prob.continuous["h"] == h


def test_cost_options():
    """ℓ_c = x1 along x1 = 1/(1+t): ∫_0^1 = ln 2; 'sample' gives h·x1(0) = 1."""
    kw = dict(method="rk4", steps=50)
    pi = lq.EconomicOCP.from_ode(_ode, lambda x, u: x[0], 2, 1, 1.0, cost="integrate", **kw)
    ps = lq.EconomicOCP.from_ode(_ode, lambda x, u: x[0], 2, 1, 1.0, cost="sample", **kw)
    assert float(pi.ell([1.0, 0.0], 0.0)) == pytest.approx(np.log(2.0), abs=1e-8)
    assert float(ps.ell([1.0, 0.0], 0.0)) == pytest.approx(1.0, abs=1e-14)
    with pytest.raises(lq.ModelError, match="unknown method 'heun'"):
        lq.EconomicOCP.from_ode(_ode, lambda x, u: x[0], 2, 1, 1.0, method="heun")
    with pytest.raises(lq.ModelError, match="h must be a positive number"):
        lq.EconomicOCP.from_ode(_ode, lambda x, u: x[0], 2, 1, -1.0)


def _tank_ode(x, u):
    return ca.vertcat(-0.5 * x[0] + u[0] - 0.1 * x[0] * x[1], 0.2 * x[0] - 0.3 * x[1])


def _tank_cost(x, u):
    return (x[0] - 1.0) ** 2 - 2.0 * x[1] + 0.5 * (u[0] - 0.4) ** 2


def test_integrator_object_equals_from_ode():
    h, steps = 0.5, 3
    bounds = dict(x_bounds=([0, 0], [5, 5]), u_bounds=([0], [3]))
    a = lq.EconomicOCP.from_ode(_tank_ode, _tank_cost, 2, 1, h, method="rk4", steps=steps, cost="sample", **bounds)
    x, u = ca.MX.sym("x", 2), ca.MX.sym("u", 1)
    F = ca.integrator("F", "rk", {"x": x, "p": u, "ode": _tank_ode(x, u)}, 0, h,
                      {"number_of_finite_elements": steps, "simplify": True})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # expandable: no warning about call nodes
        b = lq.EconomicOCP(F, lambda x, u: h * _tank_cost(x, u), 2, 1, **bounds)
    sa, sb = lq.solve_steady_state(a), lq.solve_steady_state(b)
    for k in ("x", "u", "lam"):
        np.testing.assert_allclose(getattr(sa, k), getattr(sb, k), atol=1e-8)
    la, lb = lq.linearize(a, sa), lq.linearize(b, sb)
    for k in ("A", "B", "Q", "S", "R", "q", "r"):
        np.testing.assert_allclose(getattr(la, k), getattr(lb, k), atol=1e-8)
    x0 = np.array([2.0, 1.0])
    oa = lq.solve_ocp(a, x0, 8, "iii", steady_state=sa)
    ob = lq.solve_ocp(b, x0, 8, "iii", steady_state=sb)
    assert oa.success and ob.success
    np.testing.assert_allclose(oa.u, ob.u, atol=1e-8)
    np.testing.assert_allclose(oa.lam, ob.lam, atol=1e-8)


@pytest.mark.parametrize("plugin,advice", [("cvodes", r"CVODES integrator.*from_ode"),
                                           ("rk", r"'rk' plugin: created with the option simplify=True")])
def test_unexpandable_function_warns_once(plugin, advice):
    x, u = ca.MX.sym("x", 1), ca.MX.sym("u", 1)
    F = ca.integrator(f"F{plugin}", plugin, {"x": x, "p": u, "ode": -x + u}, 0, 0.1, {})
    with pytest.warns(UserWarning, match=r"embedded call node.*ms per evaluation.*" + advice):
        prob = lq.EconomicOCP(F, lambda x, u: x[0] ** 2 + u[0] ** 2, 1, 1)
    ss = lq.solve_steady_state(prob)  # slow, but it works
    np.testing.assert_allclose(ss.x, [0.0], atol=1e-7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lq.EconomicOCP(F, lambda x, u: x[0] ** 2 + u[0] ** 2, 1, 1)  # once per function


def test_positional_function_dynamics():
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    f = ca.Function("f", [x, u], [0.5 * x + u])
    prob = lq.EconomicOCP(f, lambda x, u: (x[0] - 2) ** 2 + u[0] ** 2, 1, 1)
    ss = lq.solve_steady_state(prob)
    np.testing.assert_allclose(ss.x, [1.6], atol=1e-7)  # x = 2u, min (2u-2)² + u²: u = 0.8
    bad = ca.Function("g", [x], [x])
    with pytest.raises(lq.ModelError, match="must take \\(x, u\\)"):
        lq.EconomicOCP(bad, lambda x, u: x[0] ** 2, 1, 1)


def test_repeated_plain_calls_do_not_rebuild(cstr, cstr_ss):
    x0 = [0.4, 0.55]
    lq.solve_ocp(cstr, x0, 7, "iii", steady_state=cstr_ss)
    lqa = lq.linearize(cstr, cstr_ss)
    lq.solve_lq_ocp(lqa, x0, 7, "iii")
    lq.simulate_closed_loop(cstr, x0, 7, "ii", 3, steady_state=cstr_ss)
    before = dict(cache.BUILDS)
    a = lq.solve_ocp(cstr, x0, 7, "iii", steady_state=cstr_ss)
    b = lq.solve_lq_ocp(lq.linearize(cstr, cstr_ss), x0, 7, "iii")
    c = lq.simulate_closed_loop(cstr, x0, 7, "ii", 3, steady_state=cstr_ss)
    assert dict(cache.BUILDS) == before
    assert a.success and b.success and c.success
    assert lq.linearize(cstr, cstr_ss) is lqa  # the storage SDP hangs off this object
    lq.solve_ocp(cstr, x0, 8, "iii", steady_state=cstr_ss)  # a new horizon builds
    assert cache.BUILDS["OCPSolver"] == before["OCPSolver"] + 1


def test_failed_starts_are_listed_and_sample_box_used():
    """ℓ = (x-1)² + u² - 0.001x⁴ is unbounded below: starts far out diverge."""
    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: (x[0] - 1) ** 2 + u[0] ** 2 - 1e-3 * x[0] ** 4,
                          1, 1, sample_box=([-60.0, -30.0], [60.0, 30.0]))
    ss = lq.solve_steady_state(prob)
    assert ss.success and "failed: start" in ss.message
    lo, hi = prob.sampling_box()
    np.testing.assert_allclose(lo, [-60, -30]) and np.testing.assert_allclose(hi, [60, 30])
    starts = [s["guess"] for s in ss.starts]
    assert max(abs(g[0]) for g in starts) > 10  # the box was used, not [-1, 1]


def test_sample_box_makes_sampled_dissipativity_conclusive():
    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: (x[0] - 2) ** 2 + u[0] ** 2, 1, 1,
                          sample_box=([-5.0, -5.0], [5.0, 5.0]))
    r = lq.check_assumptions(prob, N=5, compare=False)
    assert r["sampled_strict_dissipativity"].holds is True
    prob2 = prob.replace(sample_box=None)
    assert lq.check_assumptions(prob2, N=5, compare=False)["sampled_strict_dissipativity"].holds is None
    r2 = lq.check_assumptions(prob2, N=5, compare=False, sample_box=([-5.0, -5.0], [5.0, 5.0]))
    assert r2["sampled_strict_dissipativity"].holds is True


def test_bailey_steady_state_closed_form():
    """At steady state x3 = u, x2 = a x1², a x1² + (1 + b) x1 = 1: a scalar problem in u."""
    from scipy.optimize import minimize_scalar

    def x2(u):
        a, b = 1e4 * np.exp(-1 / u), 400 * np.exp(-0.55 / u)
        x1 = (-(1 + b) + np.sqrt((1 + b) ** 2 + 4 * a)) / (2 * a)
        return a * x1 ** 2

    best = minimize_scalar(lambda u: -x2(u), bounds=(0.049, 0.449), method="bounded",
                           options={"xatol": 1e-12})
    prob = lq.models.bailey()
    ss = lq.solve_steady_state(prob)
    np.testing.assert_allclose(ss.u, [best.x], atol=1e-6)
    np.testing.assert_allclose(ss.x[1], x2(best.x), atol=1e-8)
    assert prob.x_names == ("x_1", "x_2", "x_3")


def test_van_de_vusse_steady_state_against_plain_ipopt():
    """The published equations written again here, solved by plain CasADi/Ipopt."""
    k10, k20, k30 = 1.287e12, 1.287e12, 9.043e9
    x = ca.SX.sym("x", 4); u = ca.SX.sym("u", 2)
    cA, cB, th, thK = x[0], x[1], x[2], x[3]
    T = th + 273.15
    k1, k2, k3 = k10 * ca.exp(-9758.3 / T), k20 * ca.exp(-9758.3 / T), k30 * ca.exp(-8560.0 / T)
    F, Q = u[0], u[1]
    rhs = ca.vertcat(F * (5.1 - cA) - k1 * cA - k3 * cA ** 2, -F * cB + k1 * cA - k2 * cB,
                     F * (104.9 - th) + 4032 * 0.215 / (0.9342 * 3.01 * 10) * (thK - th)
                     - (4.2 * k1 * cA - 11.0 * k2 * cB - 41.85 * k3 * cA ** 2) / (0.9342 * 3.01),
                     (Q + 4032 * 0.215 * (th - thK)) / (5.0 * 2.0))
    cost = -F * cB + 0.15 * F * 5.1 - 1e-4 * Q
    z = ca.vertcat(x, u)
    S = ca.nlpsol("s", "ipopt", {"x": z, "f": cost, "g": rhs},
                  {"ipopt": {"print_level": 0, "tol": 1e-12, "sb": "yes"}, "print_time": False})
    r = S(x0=[2.1, 1.1, 114, 113, 14, -1000], lbx=[0, 0, 90, 90, 3, -9000], ubx=[6, 6, 150, 150, 35, 0],
          lbg=0, ubg=0)
    assert S.stats()["success"]
    zr = np.asarray(r["x"]).ravel()
    prob = lq.models.van_de_vusse()
    ss = lq.solve_steady_state(prob)
    np.testing.assert_allclose(ss.x, zr[:4], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ss.u[0], zr[4], rtol=1e-6)
    assert ss.u[1] == pytest.approx(0.0, abs=1e-3)  # cooling is not worth its price: bound active
    assert prob.x_names == ("c_A", "c_B", "ϑ", "ϑ_K")


def test_call_nodes_are_named_and_advised_for_what_they_are():
    """An interpolant inside from_ode is named as one, with advice that applies to it (it was told to write
    the model with from_ode, which it was); the advice for a linear interpolant is checked: casadi.pw_lin
    gives the same values and expands to SX."""
    grid = np.linspace(0.0, 1.0, 11)
    for plugin, said in (("bspline", "B-spline interpolant: CasADi has no SX form"),
                         ("linear", "linear interpolant: casadi.pw_lin")):
        F = ca.interpolant(f"table_{plugin}", plugin, [grid], grid ** 2)
        with pytest.warns(UserWarning) as rec:
            lq.EconomicOCP.from_ode(lambda x, u: ca.vertcat(-F(x[0]) + u[0]), lambda x, u: (x[0] - 0.5) ** 2 + u[0] ** 2,
                                    1, 1, 0.1, x_bounds=([0], [1]), u_bounds=([0], [2]), name=f"table-{plugin}")
        text = " ".join(str(w.message) for w in rec)
        assert said in text and "write the model with lqempc.EconomicOCP.from_ode" not in text
    F = ca.interpolant("table_check", "linear", [grid], grid ** 2)
    x = ca.SX.sym("x")
    pw = ca.Function("pw", [x], [ca.pw_lin(x, ca.DM(grid), ca.DM(grid ** 2))])
    assert not any(pw.instruction_id(k) == ca.OP_CALL for k in range(pw.n_instructions()))
    pts = np.linspace(0.0, 1.0, 37)
    np.testing.assert_allclose([float(pw(p)) for p in pts], [float(F(p)) for p in pts], atol=1e-12)


def test_an_embedded_model_remembers_its_stage_points():
    """Each stage of a model that calls CVODES is evaluated apart and remembered: a shifted start meets
    N - 1 of the points again, and the remembered data equal the mapped evaluation's."""
    from lqempc.ocp.newton.stages import StageModel

    prob = lq.models.cstr_cvodes()
    ss = lq.solve_steady_state(prob)
    N = 5
    sm = StageModel(prob, N)
    rng = np.random.default_rng(0)
    X = ss.x + 0.05 * rng.normal(size=(N + 1, 2))
    U = ss.u + rng.normal(size=(N, 1))
    L, M = np.tile(ss.lam, (N + 1, 1)), np.zeros((N + 1, prob.ng))
    args = (X[:N], U, L[1:], M[:N, prob.ng - prob.nh:])
    mem = [a.copy() for a in sm._memo(*args)]
    ref = [a.copy() for a in sm._buffered(*args)]
    for a, b in zip(mem, ref):
        np.testing.assert_array_equal(a, b)
    hits = sm._memo.hits
    shifted = (np.vstack([X[1:N], X[N:]]), np.vstack([U[1:], U[-1:]]), L[1:], M[:N, prob.ng - prob.nh:])
    sm._memo(*shifted)
    assert sm._memo.hits - hits == N - 1
