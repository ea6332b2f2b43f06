"""Skogestad's column A against code written here from the published equations, independently of the model.

The column is written once more below in plain numpy (batched over points, complex-safe), with its own RK4;
its sampled map and cost must equal the model's, its steady-state problem solved by an NLP of the ODE's
equilibria (not of the sampled map) must give the model's steady state, and the LQ data (``A``, ``B`` and
``W`` along random directions) must match finite differences of this code.
"""

import casadi as ca
import numpy as np
import pytest

import lqempc as lq
from lqempc.models.distillation import nominal_guess

NT, NF, ALPHA, TAUL, F, ZF, M0 = 41, 21, 1.5, 0.063, 1.0, 0.5, 0.5
L0, V0 = 2.70629, 3.20629
PF, PV, PD, PB = 1.0, 0.01, 2.0, 1.0


def column_ode(x, u, np_=np):
    """Column A's ODE for points in the columns of ``x`` (82, K) and ``u`` (2, K), as in ``colamod.m``:
    stage by stage flows, one tray at a time (the model vectorises; this code loops)."""
    c, M = x[:NT], x[NT:]
    LT, VB = u[0], u[1]
    D = 0.5 + 10.0 * (M[NT - 1] - M0)
    B = 0.5 + 10.0 * (M[0] - M0)
    y = [ALPHA * c[i] / (1.0 + (ALPHA - 1.0) * c[i]) for i in range(NT - 1)]
    V = [VB for _ in range(NT - 1)]  # saturated liquid feed: the vapour flow is the boilup on every tray
    L = [None] * NT  # L[i]: liquid leaving tray i (0-based), trays 1..NT-2; L[NT-1] the reflux
    for i in range(1, NT - 1):
        L[i] = (L0 + F if i + 1 <= NF else L0) + (M[i] - M0) / TAUL
    L[NT - 1] = LT
    dM, dMx = [], []
    for i in range(NT):
        feed = F if i == NF - 1 else 0.0
        if i == 0:  # reboiler
            dM.append(L[1] - V[0] - B)
            dMx.append(L[1] * c[1] - V[0] * y[0] - B * c[0])
        elif i == NT - 1:  # total condenser
            dM.append(V[NT - 2] - LT - D)
            dMx.append(V[NT - 2] * y[NT - 2] - LT * c[NT - 1] - D * c[NT - 1])
        else:
            dM.append(L[i + 1] - L[i] + V[i - 1] - V[i] + feed)
            dMx.append(L[i + 1] * c[i + 1] - L[i] * c[i] + V[i - 1] * y[i - 1] - V[i] * y[i] + feed * ZF)
    dc = [(dMx[i] - c[i] * dM[i]) / M[i] for i in range(NT)]
    cat = np_.stack if np_ is np else (lambda v: ca.vertcat(*v))
    return cat(dc + dM)


def column_cost_rate(x, u):
    D = 0.5 + 10.0 * (x[2 * NT - 1] - M0)
    B = 0.5 + 10.0 * (x[NT] - M0)
    return PF * F + PV * u[1] - PD * D - PB * B


def rk4(x, u, steps=15, h=1.0):
    """The sampled map and the integrated cost by classical RK4 (the model's default)."""
    dt, cost = h / steps, 0.0
    for _ in range(steps):
        k1, c1 = column_ode(x, u), column_cost_rate(x, u)
        x2 = x + dt / 2 * k1
        k2, c2 = column_ode(x2, u), column_cost_rate(x2, u)
        x3 = x + dt / 2 * k2
        k3, c3 = column_ode(x3, u), column_cost_rate(x3, u)
        x4 = x + dt * k3
        k4, c4 = column_ode(x4, u), column_cost_rate(x4, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        cost = cost + dt / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
    return x, cost


@pytest.fixture(scope="module")
def column():
    prob = lq.models.distillation_column()
    ss = lq.solve_steady_state(prob, initial_guesses=[nominal_guess(prob)])
    return prob, ss


def test_the_map_and_the_cost_equal_the_independent_code(column):
    prob, ss = column
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = ss.x * (1 + 0.02 * rng.standard_normal(prob.nx))
        u = ss.u * (1 + 0.05 * rng.standard_normal(2))
        xn, c = rk4(x[:, None], u[:, None])
        np.testing.assert_allclose(np.asarray(prob.f(x, u), float).ravel(), xn[:, 0], rtol=0, atol=1e-12)
        assert abs(float(prob.ell(x, u)) - c[0]) <= 1e-12


def test_the_nominal_point_is_skogestads():
    """At L_T = 2.70629, V_B = 3.20629 the published steady state has x_D = 0.99 and x_B = 0.01."""
    z = nominal_guess(lq.models.distillation_column())
    assert abs(z[NT - 1] - 0.99) < 1e-4 and abs(z[0] - 0.01) < 1e-4
    np.testing.assert_allclose(column_ode(z[:82, None], z[82:, None])[:, 0], 0.0, atol=1e-10)


def test_the_steady_state_solves_an_independent_nlp(column):
    """min p_F F + p_V V_B − p_D D − p_B B over the ODE's equilibria (not the sampled map), by Ipopt on code
    written here: the same point and cost (the integrated cost over one minute is the rate), and x_D ≥ 0.99
    active."""
    prob, ss = column
    w = ca.SX.sym("w", 84)
    x, u = w[:82], w[82:]
    g = column_ode(x, u, np_=ca)
    S = ca.nlpsol("ref", "ipopt", {"x": w, "f": column_cost_rate(x, u), "g": g},
                  {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12}, "print_time": False})
    lbx = np.concatenate([np.zeros(NT), np.full(NT, 0.2), [0.0, 0.0]])
    ubx = np.concatenate([np.ones(NT), np.full(NT, 1.5), [10.0, 10.0]])
    lbx[NT - 1], lbx[NT], lbx[2 * NT - 1] = 0.99, 0.45, 0.45
    r = S(x0=np.concatenate([np.linspace(0.01, 0.99, NT), np.full(NT, 0.5), [L0, V0]]), lbx=lbx, ubx=ubx,
          lbg=0, ubg=0)
    assert S.stats()["success"]
    z = np.asarray(r["x"]).ravel()
    assert abs(z[NT - 1] - 0.99) < 1e-7  # the purity bound is active (an interior point stays ~1e-8 inside)
    np.testing.assert_allclose(ss.u, z[82:], rtol=0, atol=1e-6)
    np.testing.assert_allclose(ss.x, z[:82], rtol=0, atol=1e-6)
    assert abs(ss.cost - float(r["f"])) < 1e-8


def _grad_lagrangian(Z, lam):
    """∇_z (ℓ + λᵀ(f − x)) at the columns of Z (84, K), by the complex step (exact to round-off)."""
    n, K = Z.shape
    out = np.empty((n, K))
    hc = 1e-30
    for j in range(n):
        Zc = Z.astype(complex)
        Zc[j] += 1j * hc
        xn, c = rk4(Zc[:82], Zc[82:])
        out[j] = (c + lam @ (xn - Zc[:82])).imag / hc
    return out


def test_the_lq_data_match_finite_differences(column):
    prob, ss = column
    lqa = lq.linearize(prob, ss)
    z = np.concatenate([ss.x, ss.u])
    # A and B: the complex step of the independent map, column by column (exact to round-off)
    Zc = np.repeat(z[:, None], 84, axis=1).astype(complex)
    Zc[np.arange(84), np.arange(84)] += 1e-30j
    xn, _ = rk4(Zc[:82], Zc[82:])
    AB = xn.imag / 1e-30
    np.testing.assert_allclose(np.hstack([lqa.A, lqa.B]), AB, rtol=0, atol=1e-9 * np.abs(AB).max())
    # W along random directions: central differences of the complex-step gradient of the Lagrangian
    rng = np.random.default_rng(1)
    scale = np.concatenate([np.full(NT, 0.01), np.full(NT, 0.05), [0.1, 0.1]])
    V = rng.standard_normal((84, 3)) * scale[:, None]
    eps = 1e-4
    G = _grad_lagrangian(np.hstack([z[:, None] + eps * V, z[:, None] - eps * V]), ss.lam)
    WV = (G[:, :3] - G[:, 3:]) / (2 * eps)
    np.testing.assert_allclose(lqa.W @ V, WV, rtol=0, atol=1e-6 * np.abs(WV).max())
    # and the gradient of the Lagrangian vanishes in the free directions (the SOP's KKT conditions)
    g0 = _grad_lagrangian(z[:, None], ss.lam)[:, 0]
    free = np.ones(84, bool)
    free[NT - 1] = False  # x_D on its bound
    assert np.abs(g0[free]).max() < 1e-6


def test_reachable_states_of_a_composed_model_stay_on_the_linear_subspace(column):
    """No SX projection NLP over the horizon for a composed model: the points lie on x̄ + span(Z) (scaled),
    inside the box, and the note says they were not projected."""
    prob, ss = column
    rs = lq.reachable_states(prob, 3, 4, steady_state=ss)
    assert "not projected" in rs.note and rs.states.shape == (3, prob.nx)
    lqa = lq.linearize(prob, ss)
    Z = lq.reachable_basis(prob, lqa, 4)
    assert np.all(rs.states >= prob.x_lb - 1e-12) and np.all(rs.states <= prob.x_ub + 1e-12)
    if Z.shape[1] < prob.nx:
        d = (rs.states - ss.x) / lqa.scaling.x
        inside = np.all((rs.states > prob.x_lb + 1e-9) & (rs.states < prob.x_ub - 1e-9), axis=1)
        off = d[inside] - d[inside] @ Z @ Z.T
        assert off.size == 0 or np.abs(off).max() < 1e-8
