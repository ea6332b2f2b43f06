"""The literature zoo (lqempc.models.literature): data as published, optimal steady states checked
independently.

Every model's optimal steady state is computed a second time by a plain CasADi/Ipopt problem
written here: the published equations typed again (the ODE right-hand side = 0, not lqempc's
discretised map), every bound and path constraint as a row of ``g`` (no ``lbx``/``ubx``), and a
seeded multistart.  lqempc's ``solve_steady_state`` must agree with it in x̄, ū (to 1e-6 of the
bound ranges), in the cost (``h ℓ_c(x̄, ū)``, the integral of the running cost at a steady
state) and in the active set and its multipliers (lqempc's ``μ`` are ``h`` times those of the
continuous problem, since its cost is ``h ℓ_c``).  Where a publication gives the optimum, it is
compared with the tolerance its digits allow.
"""

import warnings

import casadi as ca
import numpy as np
import pytest

import lqempc as lq
from lqempc.models import literature as L

INF = np.inf


# ---------------------------------------------------------------------------------------------
# the independent steady-state solver
# ---------------------------------------------------------------------------------------------

def plain_sop(rhs, cost, nx, nu, lb, ub, box, path=None, n_starts=10, seed=0):
    """min cost s.t. rhs(x, u) = 0, bounds and path constraints as g rows; best of a multistart.

    Returns the optimum ``z``, its cost, and per constraint name (lqempc's naming) the value of
    the row and its multiplier.
    """
    z = ca.SX.sym("z", nx + nu)
    x, u = z[:nx], z[nx:]
    rows, names = [], []
    for i in range(nx + nu):
        kind, j = ("x", i) if i < nx else ("u", i - nx)
        if np.isfinite(ub[i]):
            rows.append(z[i] - ub[i])
            names.append(f"{kind}[{j}] <= ub")
        if np.isfinite(lb[i]):
            rows.append(lb[i] - z[i])
            names.append(f"{kind}[{j}] >= lb")
    if path is not None:
        hv = ca.vertcat(path(x, u))
        for j in range(hv.shape[0]):
            rows.append(hv[j])
            names.append(f"h[{j}] <= 0")
    g = ca.vertcat(rhs(x, u), *rows)
    solver = ca.nlpsol("plain", "ipopt", {"x": z, "f": cost(x, u), "g": g},
                       {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12, "max_iter": 3000,
                                  "bound_relax_factor": 0.0},
                        "print_time": False, "error_on_fail": False})
    lbg = np.concatenate([np.zeros(nx), np.full(len(rows), -INF)])
    ubg = np.zeros(nx + len(rows))
    lo, hi = (np.asarray(b, dtype=float) for b in box)
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(n_starts):
        z0 = lo + rng.uniform(0.1, 0.9, lo.size) * (hi - lo)
        r = solver(x0=z0, lbg=lbg, ubg=ubg)
        if solver.stats()["success"] and (best is None or float(r["f"]) < best["cost"] - 1e-12):
            lam = np.asarray(r["lam_g"]).ravel()[nx:]
            gv = np.asarray(r["g"]).ravel()[nx:]
            best = {"z": np.asarray(r["x"]).ravel(), "cost": float(r["f"]),
                    "mu": dict(zip(names, lam)), "g": dict(zip(names, gv))}
    assert best is not None, "no start of the plain SOP converged"
    return best


def active_names(names, gvals, mu, gtol=1e-6):
    """Rows that hold with equality (|g| ≤ gtol) and carry a positive multiplier."""
    return {n for n, gv, m in zip(names, gvals, mu) if abs(gv) <= gtol and m > 1e-9}


def lqempc_active(prob, ss):
    return active_names(prob.g_names(), np.asarray(prob.g(ss.x, ss.u)).ravel(), ss.mu)


def compare(prob, ss, ref, h, expected_active):
    """lqempc's steady state against the plain one: z, cost, active set, multipliers."""
    assert ss.success, ss.message
    lo, hi = prob.sampling_box()
    span = hi - lo
    z = np.concatenate([ss.x, ss.u])
    err = np.abs(z - ref["z"]) / span
    assert err.max() <= 1e-6, f"{prob.name}: steady states differ by {err.max():.2e} of the ranges"
    assert ss.cost == pytest.approx(h * ref["cost"], rel=1e-7, abs=1e-9 * max(1.0, abs(h * ref["cost"])))
    ref_active = active_names(list(ref["g"]), list(ref["g"].values()), list(ref["mu"].values()))
    assert ref_active == set(expected_active), (prob.name, ref_active)
    assert lqempc_active(prob, ss) == set(expected_active), (prob.name, lqempc_active(prob, ss))
    names = prob.g_names()
    for n in expected_active:
        assert ss.mu[names.index(n)] > 0
        assert ss.mu[names.index(n)] == pytest.approx(h * ref["mu"][n], rel=1e-4)


def box_of(prob):
    return prob.sampling_box()


# ---------------------------------------------------------------------------------------------
# builds, dimensions, names, bounds
# ---------------------------------------------------------------------------------------------

SPECS = {
    # factory kwargs: (nx, nu, nh, x_names, u_names, x_lb, x_ub, u_lb, u_ub)
    "williams_otto": (6, 2, 0, ("X_A", "X_B", "X_C", "X_E", "X_G", "X_P"), ("F_B", "T_R"),
                      [0] * 6, [0.12, 1, 1, 1, 0.08, 1], [4, 70], [7, 100]),
    "evaporator": (2, 2, 0, ("X2", "P2"), ("P100", "F200"), [25, 40], [INF, 80], [0, 0], [400, 400]),
    "jacketed_cstr": (2, 2, 1, ("C_A", "T"), ("C_A0", "Q"), [0, -INF], [INF, 420], [0.5, -5e5], [7.5, 5e5]),
    "ethylene_oxide": (4, 2, 1, None, None, [-INF, 0, 0, -INF], [INF] * 4, [0.0704, 0.2465], [0.7042, 2.4648]),
    "growth": (1, 1, 1, ("x (capital)",), ("u (next capital)",), [0], [INF], [0], [INF]),
    "quadruple_tank": (4, 2, 0, ("h_1", "h_2", "h_3", "h_4"), ("v_1", "v_2"), [0] * 4, [20] * 4, [0, 0], [10, 10]),
    "gruene_linear": (1, 1, 0, ("x",), ("u",), [-2], [2], [-3], [3]),
    "cstr_cvodes": (2, 1, 0, ("x_A", "x_B"), ("u",), [0, 0], [1, 1], [0], [20]),
}


@pytest.mark.parametrize("name", sorted(SPECS))
def test_builds_with_documented_data(name):
    nx, nu, nh, xn, un, xlb, xub, ulb, uub = SPECS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the CVODES model warns about its call nodes
        prob = lq.models.ZOO[name]()
    assert isinstance(prob, lq.EconomicOCP)
    assert (prob.nx, prob.nu, prob.nh) == (nx, nu, nh)
    if xn is not None:
        assert prob.x_names == xn and prob.u_names == un
    assert len(set(prob.x_names)) == nx and len(set(prob.u_names)) == nu
    np.testing.assert_array_equal(prob.x_lb, xlb)
    np.testing.assert_array_equal(prob.x_ub, xub)
    np.testing.assert_array_equal(prob.u_lb, ulb)
    np.testing.assert_array_equal(prob.u_ub, uub)
    assert np.all(np.isfinite(np.concatenate(prob.sampling_box())))
    assert getattr(lq.models, name) is lq.models.ZOO[name]


def test_zoo_registry():
    assert {"cstr", "van_de_vusse", "bailey"} <= set(lq.models.ZOO)
    assert set(SPECS) <= set(lq.models.ZOO)
    for key in ("cstr", "van_de_vusse", "bailey"):
        assert isinstance(lq.models.ZOO.build(key), lq.EconomicOCP)
    with pytest.raises(lq.ModelError, match="unknown model 'nope'"):
        lq.models.ZOO.build("nope")
    with pytest.raises(lq.ModelError, match="unknown Williams-Otto variant"):
        L.williams_otto(variant="x")
    with pytest.raises(lq.ModelError, match="unknown quadruple-tank setting"):
        L.quadruple_tank(setting="x")


# ---------------------------------------------------------------------------------------------
# 1. Williams–Otto
# ---------------------------------------------------------------------------------------------

def wo_plain(variant):
    """Williams & Otto (1960) kinetics in SI units, the balances and the profit written again."""
    prices = {"chanona": (1043.38, 20.92, 79.23, 118.34, 2105.2), "marchetti": (1143.38, 25.92, 76.23, 114.34, 2105.0)}
    pP, pE, pA, pB, W = prices[variant]
    FA = 1.8275

    def rhs(x, u):
        T = u[1] + 273.15
        k1, k2, k3 = 1.6599e6 * ca.exp(-6666.7 / T), 7.2117e8 * ca.exp(-8333.3 / T), 2.6745e12 * ca.exp(-11111.0 / T)
        F = FA + u[0]
        r1, r2, r3 = k1 * x[0] * x[1] * W, k2 * x[1] * x[2] * W, k3 * x[2] * x[5] * W
        return ca.vertcat(FA - F * x[0] - r1, u[0] - F * x[1] - r1 - r2, -F * x[2] + 2 * r1 - 2 * r2 - r3,
                          -F * x[3] + 2 * r2, -F * x[4] + 1.5 * r3, -F * x[5] + r2 - 0.5 * r3)

    def cost(x, u):
        return -((pP * x[5] + pE * x[3]) * (FA + u[0]) - pA * FA - pB * u[0])

    return rhs, cost


@pytest.mark.parametrize("variant,active", [("chanona", {"x[0] <= ub", "x[4] <= ub"}), ("marchetti", set())])
def test_williams_otto_steady_state(variant, active):
    prob = L.williams_otto(variant=variant)
    ss = lq.solve_steady_state(prob)
    rhs, cost = wo_plain(variant)
    lb = np.concatenate([prob.x_lb, prob.u_lb])
    ub = np.concatenate([prob.x_ub, prob.u_ub])
    ref = plain_sop(rhs, cost, 6, 2, lb, ub, box_of(prob))
    h = prob.continuous["h"]
    compare(prob, ss, ref, h, active)
    assert np.sum(ss.x) == pytest.approx(1.0, abs=1e-9)  # mass fractions sum to one
    profit = -ss.cost / h
    if variant == "chanona":
        # Optimum of problem (16) of del Rio Chanona et al. (2021), as printed in a public
        # re-implementation (the paper shows it in a figure): F_B = 4.3894, T_R = 80.495,
        # X = (0.12000, 0.39675, 0.02392, 0.27066, 0.08000, 0.10866), profit 75.82 $/s.
        assert abs(ss.u[0] - 4.3894) <= 5e-5 and abs(ss.u[1] - 80.495) <= 5e-4
        np.testing.assert_allclose(ss.x, [0.12000, 0.39675, 0.02392, 0.27066, 0.08000, 0.10866], atol=5e-6)
        assert abs(profit - 75.82) <= 5e-3
    else:
        # Marchetti, Chachuat & Bonvin (2009): F_B = 4.787 kg/s, T_R = 89.70 °C, 190.98 $/s.
        assert abs(ss.u[0] - 4.787) <= 5e-4 and abs(ss.u[1] - 89.70) <= 5e-3
        assert abs(profit - 190.98) <= 5e-3


def test_williams_otto_conservation_makes_the_linearisation_uncontrollable():
    prob = L.williams_otto()
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    one = np.ones(6)
    np.testing.assert_allclose(one @ lqa.B, 0.0, atol=1e-10)          # inputs do not move Σ X_i
    F, W, h = 1.8275 + ss.u[0], 2105.2, prob.continuous["h"]
    np.testing.assert_allclose(one @ lqa.A, np.exp(-h * F / W) * one, rtol=1e-6)  # a stable, uncontrollable mode
    ctrb = np.hstack([np.linalg.matrix_power(lqa.A, k) @ lqa.B for k in range(6)])
    assert np.linalg.matrix_rank(ctrb, tol=1e-9 * np.abs(ctrb).max()) < 6


# ---------------------------------------------------------------------------------------------
# 2. ethylene oxide
# ---------------------------------------------------------------------------------------------

def eo_plain(T_c):
    def rhs(x, u):
        r1 = ca.exp(-8.13 / x[3]) * ca.sqrt(x[1] * x[3])
        r2 = ca.exp(-7.12 / x[3]) * (x[1] * x[3]) ** 0.25
        r3 = ca.exp(-11.07 / x[3]) * ca.sqrt(x[2] * x[3])
        return ca.vertcat(u[0] * (1 - x[0] * x[3]), u[0] * (u[1] - x[1] * x[3]) - 92.80 * r1 - 12.66 * r2,
                          -u[0] * x[2] * x[3] + 92.80 * r1 - 2412.71 * r3,
                          (u[0] * (1 - x[3]) + 7.32 * r1 + 10.39 * r2 + 2170.57 * r3 - 7.02 * (x[3] - T_c)) / x[0])

    return rhs, (lambda x, u: -u[0] * x[2] * x[3])


@pytest.mark.parametrize("T_c,active", [(1.1, {"h[0] <= 0"}), (1.0, {"u[1] <= ub", "h[0] <= 0"})])
def test_ethylene_oxide_steady_state(T_c, active):
    prob = L.ethylene_oxide(T_c=T_c)
    ss = lq.solve_steady_state(prob)
    rhs, cost = eo_plain(T_c)
    lb = np.concatenate([prob.x_lb, prob.u_lb])
    ub = np.concatenate([prob.x_ub, prob.u_ub])
    ref = plain_sop(rhs, cost, 4, 2, lb, ub, box_of(prob), path=lambda x, u: u[0] * u[1] - 0.175)
    h = prob.continuous["h"]
    compare(prob, ss, ref, h, active)
    assert ss.u[0] * ss.u[1] == pytest.approx(0.175, rel=1e-8)  # the feed limit is active
    if T_c == 1.1:
        # MathWorks, "Economic MPC Control of Ethylene Oxide Production" (after Durand, Ellis &
        # Christofides 2016): optimal production rate 0.0156 at a feed concentration of 1.6,
        # found on a sweep of step 0.1.
        assert abs(-ss.cost / h - 0.0156) <= 5e-5
        assert abs(ss.u[1] - 1.6) <= 0.05


def test_ethylene_oxide_without_feed_limit_goes_to_the_input_bounds():
    prob = L.ethylene_oxide(feed=None)
    assert prob.nh == 0
    ss = lq.solve_steady_state(prob)
    assert lqempc_active(prob, ss) == {"u[0] <= ub", "u[1] <= ub"}
    assert -ss.cost > -lq.solve_steady_state(L.ethylene_oxide()).cost  # more feed, more product


# ---------------------------------------------------------------------------------------------
# 3. jacketed CSTR with a heat-removal limit
# ---------------------------------------------------------------------------------------------

def test_jacketed_cstr_heat_removal_active():
    prob = L.jacketed_cstr()
    ss = lq.solve_steady_state(prob)
    k0, E, R = 8.46e6, 5.0e4, 8.314

    def rate(x):
        return k0 * ca.exp(-E / (R * x[1])) * x[0] ** 2

    def rhs(x, u):
        return ca.vertcat(5.0 * (u[0] - x[0]) - rate(x),
                          5.0 * (300.0 - x[1]) + 1.15e4 / (1000.0 * 0.231) * rate(x) + u[1] / 231.0)

    lb = np.concatenate([prob.x_lb, prob.u_lb])
    ub = np.concatenate([prob.x_ub, prob.u_ub])
    ref = plain_sop(rhs, lambda x, u: -rate(x), 2, 2, lb, ub, box_of(prob),
                    path=lambda x, u: (-u[1] - 1000.0 * (x[1] - 300.0)) / 1e5)
    h = prob.continuous["h"]
    compare(prob, ss, ref, h, {"x[1] <= ub", "h[0] <= 0"})
    # the mixed row binds: the jacket withdraws exactly UA_c (T - T_cw)
    assert -ss.u[1] == pytest.approx(1000.0 * (ss.x[1] - 300.0), rel=1e-8)
    assert 0.5 < ss.u[0] < 7.5 and -5e5 < ss.u[1] < 5e5  # both inputs interior
    # relaxing the heat-removal capacity raises production (the multiplier has the right sign)
    ss2 = lq.solve_steady_state(L.jacketed_cstr(UA_c=1100.0))
    assert ss2.cost < ss.cost


# ---------------------------------------------------------------------------------------------
# 4. evaporator
# ---------------------------------------------------------------------------------------------

def test_evaporator_steady_state_on_the_product_specification():
    prob = L.evaporator()
    ss = lq.solve_steady_state(prob)

    def flows(x, u):
        T2 = 0.5616 * x[1] + 0.3126 * x[0] + 48.43
        T3 = 0.507 * x[1] + 55.0
        Q100 = 0.16 * (10.0 + 50.0) * (0.1538 * u[0] + 90.0 - T2)
        Q200 = 6.84 * (T3 - 25.0) / (1.0 + 6.84 / (2.0 * 0.07 * u[1]))
        F4 = (Q100 - 10.0 * 0.07 * (T2 - 40.0)) / 38.5
        return 10.0 - F4, F4, Q200 / 38.5, Q100 / 36.6

    def rhs(x, u):
        F2, F4, F5, _ = flows(x, u)
        return ca.vertcat((10.0 * 5.0 - F2 * x[0]) / 20.0, (F4 - F5) / 4.0)

    def cost(x, u):
        F2, _, _, F100 = flows(x, u)
        return 10.09 * (F2 + 50.0) + 600.0 * F100 + 0.6 * u[1]

    lb = np.concatenate([prob.x_lb, prob.u_lb])
    ub = np.concatenate([prob.x_ub, prob.u_ub])
    lo, hi = box_of(prob)
    ref = plain_sop(rhs, cost, 2, 2, lb, ub, (np.maximum(lo, [25, 40, 50, 50]), hi))
    compare(prob, ss, ref, prob.continuous["h"], {"x[0] >= lb"})
    # Optimal steady state of Amrit, Rawlings & Biegler (2013) as used in the tunempc example
    # (Zanon, Gros & Diehl 2016): X2 = 25 %, P2 = 49.743 kPa, P100 = 191.713 kPa, F200 = 215.888 kg/min.
    np.testing.assert_allclose(np.concatenate([ss.x, ss.u]), [25.0, 49.743, 191.713, 215.888], atol=5e-4)


# ---------------------------------------------------------------------------------------------
# 5. optimal growth
# ---------------------------------------------------------------------------------------------

def test_growth_closed_form():
    A, alpha = 5.0, 0.34
    prob = L.growth()
    ss = lq.solve_steady_state(prob)
    xbar = (alpha * A) ** (1.0 / (1.0 - alpha))  # α A x^(α-1) = 1
    lb = np.concatenate([prob.x_lb, prob.u_lb])
    ub = np.concatenate([prob.x_ub, prob.u_ub])
    ref = plain_sop(lambda x, u: u - x, lambda x, u: -ca.log(A * x[0] ** alpha - u[0]), 1, 1, lb, ub,
                    ([0.5, 0.1], [6.0, 1.0]), path=lambda x, u: u[0] - A * x[0] ** alpha + 1e-6)
    compare(prob, ss, ref, 1.0, set())
    assert xbar == pytest.approx(2.2344, abs=5e-5)  # the value quoted by Grüne
    np.testing.assert_allclose([ss.x[0], ss.u[0]], [xbar, xbar], rtol=1e-8)
    assert ss.cost == pytest.approx(-np.log(xbar * (1 / alpha - 1)), rel=1e-10)
    assert ss.lam[0] == pytest.approx(-1.0 / (A * xbar ** alpha - xbar), rel=1e-7)  # ℓ_u + λ = 0


# ---------------------------------------------------------------------------------------------
# 6. quadruple tank
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("setting", ["minimum_phase", "nonminimum_phase"])
def test_quadruple_tank(setting):
    k, gam = {"minimum_phase": ((3.33, 3.35), (0.70, 0.60)), "nonminimum_phase": ((3.14, 3.29), (0.43, 0.34))}[setting]
    A, a, g = (28.0, 32.0, 28.0, 32.0), (0.071, 0.057, 0.071, 0.057), 981.0
    prob = L.quadruple_tank(setting=setting)
    ss = lq.solve_steady_state(prob)

    def q(x, i):
        return a[i] * ca.sqrt(2 * g * x[i])

    def rhs(x, u):
        return ca.vertcat((-q(x, 0) + q(x, 2) + gam[0] * k[0] * u[0]) / A[0],
                          (-q(x, 1) + q(x, 3) + gam[1] * k[1] * u[1]) / A[1],
                          (-q(x, 2) + (1 - gam[1]) * k[1] * u[1]) / A[2],
                          (-q(x, 3) + (1 - gam[0]) * k[0] * u[0]) / A[3])

    lb = np.concatenate([prob.x_lb, prob.u_lb])
    ub = np.concatenate([prob.x_ub, prob.u_ub])
    ref = plain_sop(rhs, lambda x, u: 0.5 * (u[0] ** 2 + u[1] ** 2) - 0.9 * (q(x, 0) + q(x, 1)), 4, 2, lb, ub,
                    box_of(prob))
    compare(prob, ss, ref, prob.continuous["h"], set())
    np.testing.assert_allclose(ss.u, [0.9 * k[0] / (2 * 0.5), 0.9 * k[1] / (2 * 0.5)], rtol=1e-8)  # closed form


def test_quadruple_tank_published_operating_point():
    """Johansson (2000), P₋: v₀ = (3, 3) V gives h⁰ = (12.4, 12.7, 1.8, 1.4) cm and the time
    constants (62, 90, 23, 30) s."""
    prob = L.quadruple_tank()
    f = prob.continuous["ode"]
    from scipy.optimize import fsolve

    h0 = np.array([12.4, 12.7, 1.8, 1.4])
    heq = fsolve(lambda x: np.asarray(ca.evalf(f(ca.DM(x), ca.DM([3.0, 3.0])))).ravel(), h0, xtol=1e-12)
    # the published levels are measured: h1, h2, h4 within 2 %, h3 within 10 % (model: 1.63 cm)
    np.testing.assert_allclose(heq[[0, 1, 3]], h0[[0, 1, 3]], rtol=0.02)
    np.testing.assert_allclose(heq[2], h0[2], rtol=0.10)
    A, a = np.array([28.0, 32.0, 28.0, 32.0]), np.array([0.071, 0.057, 0.071, 0.057])
    np.testing.assert_allclose(A / a * np.sqrt(2 * h0 / 981.0), [62, 90, 23, 30], rtol=0.05)


# ---------------------------------------------------------------------------------------------
# 7. linear example
# ---------------------------------------------------------------------------------------------

def test_gruene_linear():
    prob = L.gruene_linear()
    ss = lq.solve_steady_state(prob)
    ref = plain_sop(lambda x, u: 2 * x + u - x, lambda x, u: u[0] ** 2, 1, 1, [-2, -3], [2, 3], ([-2, -3], [2, 3]))
    compare(prob, ss, ref, 1.0, set())
    np.testing.assert_allclose([ss.x[0], ss.u[0], ss.lam[0], ss.cost], 0.0, atol=1e-8)
    lqa = lq.linearize(prob, ss)
    np.testing.assert_allclose(lqa.A, [[2.0]]) and np.testing.assert_allclose(lqa.B, [[1.0]])
    W = np.block([[lqa.Q, lqa.S], [lqa.S.T, lqa.R]])
    np.testing.assert_allclose(W, [[0.0, 0.0], [0.0, 2.0]], atol=1e-12)  # semidefinite, singular


# ---------------------------------------------------------------------------------------------
# 8. CSTR with a CVODES integrator as dynamics
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cost", ["integrate", "sample"])
def test_cstr_cvodes(cost):
    h = 0.1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob = L.cstr_cvodes(h, cost=cost)
        assert isinstance(prob.dynamics, ca.Function) and prob.dynamics.class_name() == "CvodesInterface"
        ss = lq.solve_steady_state(prob)

    def rhs(x, u):
        return ca.vertcat(u[0] * (1 - x[0]) / 10 - 1.2 * x[0], -u[0] * x[1] / 10 + 1.2 * x[0])

    ref = plain_sop(rhs, lambda x, u: -2 * u[0] * x[1] + 0.5 * u[0] + 0.1 * (u[0] - 12) ** 2, 2, 1,
                    [0, 0, 0], [1, 1, 20], ([0, 0, 0], [1, 1, 20]), n_starts=6)
    assert ss.success
    np.testing.assert_allclose(np.concatenate([ss.x, ss.u]), ref["z"], atol=1e-6 * 20)
    # the paper's optimum: x̄ = (0.5, 0.5), ū = 12, ℓ_c = -6
    np.testing.assert_allclose(np.concatenate([ss.x, ss.u]), [0.5, 0.5, 12.0], atol=1e-6)
    assert ss.cost == pytest.approx(-6.0 * h, abs=1e-7)
    if cost == "integrate":
        # exact flow and integrated cost: λ̄ is the continuous-time adjoint, h times the paper's
        # λ̄ = (-100, -200) of its Euler model with step h (stage cost ℓ_c per step)
        np.testing.assert_allclose(ss.lam, [-100.0 * h, -200.0 * h], rtol=1e-6)
    # one step of the integrator against the exact solution of the linear ODE at u = 12
    x0 = np.array([0.2, 0.3])
    Ac = np.array([[-1.2 - 1.2, 0.0], [1.2, -1.2]])
    from scipy.linalg import expm
    xe = expm(Ac * h) @ (x0 - 0.5) + 0.5
    np.testing.assert_allclose(np.asarray(prob.f(x0, 12.0)).ravel(), xe, atol=1e-8)


# ---------------------------------------------------------------------------------------------
# existing models against published data
# ---------------------------------------------------------------------------------------------

def test_van_de_vusse_has_chen_operating_point():
    """Chen, Kremling & Allgöwer (1995): at F/V_R = 14.19 1/h, Q̇_K = -1113.5 kJ/h the reactor is at
    c_A = 2.1402, c_B = 1.0903 mol/l, ϑ = 114.191, ϑ_K = 112.9066 °C (the values of the tunempc example)."""
    from scipy.optimize import fsolve

    f = lq.models.van_de_vusse().continuous["ode"]
    pub = np.array([2.1402, 1.0903, 114.191, 112.9066])
    xeq = fsolve(lambda x: np.asarray(ca.evalf(f(ca.DM(x), ca.DM([14.19, -1113.5])))).ravel(), pub, xtol=1e-13)
    np.testing.assert_array_less(np.abs(xeq - pub), [5e-5, 5e-5, 5e-4, 5e-5])
