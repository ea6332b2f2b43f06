"""The standing test over the model zoo: every public analysis on every model, checked independently.

For each model of :data:`lqempc.models.ZOO` (and the constructed hostile ones):

- every public analysis runs with small horizons and raises nothing but ``ModelError`` or
  ``SolverError``;
- the optimal steady state, λ̄ and μ̄ equal those of a plain CasADi/Ipopt SOP written here (bounds
  as rows of g, a seeded multistart, CasADi's own multiplier signs);
- the dissipativity margin has the sign of an SDP written here with cvxpy (a generous bound on
  |P|, in the model's own units, on the critical subspace computed here);
- every verdict of ``check_assumptions`` is the same after the model is rewritten in other units:
  states, inputs, constraint rows and the cost multiplied by factors from 1e-3 to 1e3.
"""

import pathlib
import time
import warnings

import casadi as ca
import numpy as np
import pytest

import lqempc as lq
from lqempc.cli import load_factory

DATA = pathlib.Path(__file__).parent / "data" / "hostile_models.py"

#: name -> factory with the small, quick variants used here
MODELS = {name: (lambda f=f: f()) for name, f in lq.models.ZOO.items()}
MODELS["cstr_chain"] = lambda: lq.models.cstr_chain(3)
MODELS.update({"lq_example": lq.models.lq_example, "indefinite_storage": lq.models.indefinite_storage,
               "active_indefinite": lq.models.active_indefinite, "bound_active": lq.models.bound_active,
               "not_dissipative": load_factory(f"{DATA}:not_dissipative"), "tank3": load_factory(f"{DATA}:tank3")})
SLOW = {"bailey", "cstr_cvodes"}  # a stiff collocation map, an adaptive integrator: seconds per OCP build

_CACHE: dict = {}


def model(name):
    if name not in _CACHE:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the CVODES model warns that it keeps a call node
            prob = MODELS[name]()
        _CACHE[name] = (prob, lq.solve_steady_state(prob))
    return _CACHE[name]


def params(names=None):
    names = names or list(MODELS)
    return [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in names]


def near(prob, ss, r=0.01):
    """An initial state a small step from x̄ inside the box (the step relative to the state ranges)."""
    lo, hi = prob.sampling_box()
    span = hi[:prob.nx] - lo[:prob.nx]
    return np.clip(ss.x + r * span * np.where(np.arange(prob.nx) % 2, -1.0, 1.0), prob.x_lb, prob.x_ub)


# -- every public analysis runs -------------------------------------------------------------------------
@pytest.mark.parametrize("name", params())
def test_every_public_analysis_runs(name):
    prob, ss = model(name)
    assert ss.success, ss.message
    x0 = near(prob, ss)
    lqa = lq.linearize(prob, ss)
    allowed = (lq.ModelError, lq.SolverError)
    calls = {
        "check_assumptions": lambda: lq.check_assumptions(prob, steady_state=ss, N=3, compare=False, n_samples=64),
        "compare_lq_nl": lambda: lq.compare_lq_nl(prob, 3, "iii", steady_state=ss, radii=[0.02, 0.005],
                                                  directions=np.eye(prob.nx)[:2]),
        "solve_ocp": lambda: [lq.solve_ocp(prob, x0, 3, s, steady_state=ss) for s in ("i", "ii", "iii")],
        "solve_lq_ocp": lambda: [lq.solve_lq_ocp(lqa, x0, 3, s, method="auto") for s in ("i", "ii", "iii")],
        "adjoint_invariance": lambda: lq.adjoint_invariance(prob, 3, steady_state=ss),
        "simulate_closed_loop": lambda: lq.simulate_closed_loop(prob, x0, 3, "iii", 3, steady_state=ss),
        "min_time_horizon": lambda: lq.min_time_horizon(prob, x0, N_max=3, steady_state=ss),
        "stabilizing_horizon": lambda: lq.stabilizing_horizon(prob, "ii", [x0], [2], steady_state=ss, steps=3,
                                                              serial=True, quiet=True),
        "estimate_multiplier": lambda: lq.estimate_multiplier(prob, x0, (4, 8), steady_state=ss),
    }
    for what, call in calls.items():
        try:
            out = call()
        except allowed:
            continue
        assert out is not None or what == "min_time_horizon", what  # None: x̄ not reachable in N_max
    sol = lq.solve_ocp(prob, ss.x, 3, "iii", steady_state=ss)
    # a result is a status, never a silent failure: success says so, and so does the message otherwise
    assert isinstance(sol.status, lq.Status) and (sol.success or "failed" in sol.message or sol.attempts)


# -- the steady state against a plain Ipopt formulation -------------------------------------------------
def plain_sop(prob, n_starts=8, seed=1):
    """min ℓ s.t. f(x, u) = x, bounds and h as rows of g; CasADi's multipliers: λ of f − x, μ ≥ 0 of g ≤ 0."""
    nx, nu = prob.nx, prob.nu
    z = ca.SX.sym("z", nx + nu)
    x, u = z[:nx], z[nx:]
    lb = np.concatenate([prob.x_lb, prob.u_lb])
    ub = np.concatenate([prob.x_ub, prob.u_ub])
    rows, idx = [], []  # idx: the position of the row in lqempc's g (x<=ub, x>=lb, u<=ub, u>=lb, h)
    for i in range(nx + nu):
        base = 0 if i < nx else 2 * nx
        j = i if i < nx else i - nx
        n = nx if i < nx else nu
        if np.isfinite(ub[i]):
            rows.append(z[i] - ub[i]); idx.append(base + j)
        if np.isfinite(lb[i]):
            rows.append(lb[i] - z[i]); idx.append(base + n + j)
    hv = prob.h(x, u)
    for j in range(prob.nh):
        rows.append(hv[j]); idx.append(2 * nx + 2 * nu + j)
    g = ca.vertcat(prob.f(x, u) - x, *rows)
    S = ca.nlpsol("plain_sop", "ipopt", {"x": z, "f": prob.ell(x, u), "g": g},
                  {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12, "max_iter": 3000, "bound_relax_factor": 0.0},
                   "print_time": False, "error_on_fail": False})
    lo, hi = prob.sampling_box()
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(n_starts):
        z0 = lo + rng.uniform(0.2, 0.8, lo.size) * (hi - lo)
        with lq.noise.quiet():
            r = S(x0=z0, lbg=np.concatenate([np.zeros(nx), np.full(len(rows), -np.inf)]), ubg=np.zeros(nx + len(rows)))
        if S.stats()["success"] and (best is None or float(r["f"]) < best[1] - 1e-12):
            lg = np.asarray(r["lam_g"]).ravel()
            mu = np.zeros(prob.ng)
            mu[idx] = np.maximum(lg[nx:], 0.0)
            best = (np.asarray(r["x"]).ravel(), float(r["f"]), lg[:nx], mu)
    return best


@pytest.mark.parametrize("name", params())
def test_steady_state_against_plain_ipopt(name):
    prob, ss = model(name)
    ref = plain_sop(prob)
    assert ref is not None, "no start of the plain SOP converged"
    z, cost, lam, mu = ref
    lqa = lq.linearize(prob, ss)
    span = lqa.scaling.z
    if name == "not_dissipative":  # its SOP has a maximiser at x̄ = 0 and optima on the bounds
        assert cost <= ss.cost + 1e-9 * max(1.0, abs(cost))
        return
    assert cost == pytest.approx(ss.cost, rel=1e-8, abs=1e-9) or cost > ss.cost  # interior point: from inside
    np.testing.assert_allclose((np.concatenate([ss.x, ss.u]) - z) / span, 0, atol=1e-6)
    # multipliers in scaled units (their size over the cost's scale); unique where LICQ holds
    sc = lqa.scaling
    np.testing.assert_allclose((ss.lam - lam) * sc.x / sc.cost, 0, atol=1e-5)
    np.testing.assert_allclose((ss.mu - mu) * sc.rows / sc.cost, 0, atol=1e-5)


# -- the dissipativity margin against an SDP written here -----------------------------------------------
def critical_subspace(lqa, rows):
    """The pairs Δz_0 = (Δx_0, Δu_0) that start a trajectory of the linearisation along which the active
    rows hold with equality for nx + 1 stages: the projection of one big null space (brute force)."""
    from scipy.linalg import null_space, orth

    nx, nu = lqa.nx, lqa.nu
    if not len(rows):
        return np.eye(nx + nu)
    G = np.hstack([lqa.C, lqa.D])[rows]
    T = nx + 1
    n = nx + (T + 1) * nu  # Δx_0, Δu_0, ..., Δu_T
    blocks, Phi = [], np.hstack([np.eye(nx), np.zeros((nx, n - nx))])  # Δx_k as a map of the variables
    for k in range(T + 1):
        Uk = np.zeros((nu, n))
        Uk[:, nx + k * nu:nx + (k + 1) * nu] = np.eye(nu)
        blocks.append(G @ np.vstack([Phi, Uk]))
        Phi = lqa.A @ Phi + lqa.B @ Uk
    Nsp = null_space(np.vstack(blocks), rcond=1e-10)
    return orth(Nsp[:nx + nu], rcond=1e-10) if Nsp.size else np.zeros((nx + nu, 0))


def rotated(lqa, P):
    nx, nu = lqa.nx, lqa.nu
    AB = np.hstack([lqa.A, lqa.B])
    E = np.vstack([np.eye(nx), np.zeros((nu, nx))])
    return lqa.W + E @ P @ E.T - AB.T @ P @ AB


def sdp_margin(prob, lqa, rows, p_bound=1e6):
    """max t s.t. Zᵀ(W + rot(P))Z ⪰ t I, |P_ij| <= p_bound, in the test's own diagonal scaling (each
    variable over its bound range, else its value; the cost over its gradient there)."""
    import cvxpy as cp

    nx, nu = lqa.nx, lqa.nu
    lo, hi = prob.sampling_box()
    zb = np.concatenate([lqa.x_bar, lqa.u_bar])
    d = np.where(np.isfinite(hi - lo) & (hi - lo > 0), hi - lo, np.maximum(np.abs(zb), 1.0))
    D = np.diag(d)
    c = max(float(np.max(np.abs(lqa.w) * d)), float(np.max(np.abs(D @ lqa.W @ D))), 1e-12)
    Z = critical_subspace(lqa, rows)
    if Z.shape[1] == 0:
        return np.inf
    Zs = np.linalg.qr(np.linalg.solve(D, Z))[0]  # the same subspace in the scaled variables
    As, Bs = lqa.A * d[None, :nx] / d[:nx, None], lqa.B * d[None, nx:] / d[:nx, None]
    Ws = D @ lqa.W @ D / c
    P = cp.Variable((nx, nx), symmetric=True)
    t = cp.Variable()
    AB = np.hstack([As, Bs])
    E = np.vstack([np.eye(nx), np.zeros((nu, nx))])
    M = Zs.T @ (Ws + E @ P @ E.T - AB.T @ P @ AB) @ Zs
    pr = cp.Problem(cp.Maximize(t), [0.5 * (M + M.T) >> t * np.eye(Zs.shape[1]), cp.abs(P) <= p_bound, t <= 10.0])
    pr.solve(solver=cp.CLARABEL)
    return float(t.value) if t.value is not None else np.nan


@pytest.mark.parametrize("name", params())
def test_margin_sign_against_an_independent_sdp(name):
    prob, ss = model(name)
    lqa = lq.linearize(prob, ss)
    rep = lq.check_assumptions(prob, steady_state=ss, N=3, compare=False, n_samples=32)
    chk = rep["local_strict_dissipativity"]
    if chk.holds is None:
        pytest.skip(f"inconclusive by design: {chk.detail[:80]}")
    rows = list(chk.data.get("active_rows", []))
    t = sdp_margin(prob, lqa, rows)
    mine = chk.data["margin"]
    # both margins are decided away from zero; their signs agree (the normalisations differ)
    assert abs(t) > 1e-9 or abs(mine) < 1e-6
    assert (t > 1e-9) == (mine > 1e-9), (t, mine)
    if mine > 0 and np.isfinite(mine):  # lqempc's certificate itself, checked in numpy here
        P = np.asarray(chk.data["P"], float)
        Z = critical_subspace(lqa, rows)
        assert np.linalg.eigvalsh(Z.T @ rotated(lqa, P) @ Z).min() > 0


# -- verdicts do not depend on units ----------------------------------------------------------------------
def rescaled(prob, seed=0):
    """The same model in other units: x = Dx x', u = Du u', rows of h and the cost multiplied."""
    rng = np.random.default_rng(seed)
    dx = 10.0 ** rng.uniform(-3, 3, prob.nx)
    du = 10.0 ** rng.uniform(-3, 3, prob.nu)
    dh = 10.0 ** rng.uniform(-3, 3, prob.nh)
    c = 10.0 ** rng.uniform(-3, 3)
    X, U = ca.DM(dx), ca.DM(du)
    f = lambda x, u: prob.f(x * X, u * U) / X
    ell = lambda x, u: c * prob.ell(x * X, u * U)
    h = (lambda x, u: prob.h(x * X, u * U) * ca.DM(dh)) if prob.nh else None
    box = prob.sample_box
    if box is not None:
        s = np.concatenate([dx, du])
        box = tuple(None if side is None else [None if v is None else v / s[i] for i, v in
                                                 enumerate(np.atleast_1d(np.asarray(side, dtype=object)))]
                    for side in box)
    return lq.EconomicOCP(f, ell, prob.nx, prob.nu, x_bounds=(prob.x_lb / dx, prob.x_ub / dx),
                          u_bounds=(prob.u_lb / du, prob.u_ub / du), constraints=h, sample_box=box,
                          name=prob.name + "-rescaled", jacobian_rtol=prob.jacobian_rtol
                          if prob.jacobian_rtol is not None else (prob.derivative_rtol or None))


@pytest.mark.parametrize("name", params())
def test_verdicts_do_not_change_with_units(name):
    prob, ss = model(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        other = rescaled(prob)
    a = lq.check_assumptions(prob, steady_state=ss, N=3, compare=False, n_samples=64)
    b = lq.check_assumptions(other, N=3, compare=False, n_samples=64)
    va = {k: c.holds for k, c in a.items()}
    vb = {k: c.holds for k, c in b.items()}
    assert va == vb, {k: (va[k], vb.get(k)) for k in va if va[k] != vb.get(k)}
    for key in ("local_strict_dissipativity",):
        ma, mb = a[key].data.get("margin"), b[key].data.get("margin")
        if ma is not None and np.isfinite(ma) and abs(ma) < 1.0:
            assert mb == pytest.approx(ma, rel=1e-3, abs=1e-6)
