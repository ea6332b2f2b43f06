import json

import numpy as np
import pytest

import lqempc as lq
from lqempc.analysis.assumptions import check_assumptions
from lqempc.core.systems import observable_mismatch, pbh_modes, unobservable_subspace

NAMES = ["multiplier_unique", "steady_state_interior", "controllable", "stabilizable",
         "strict_complementarity", "adjoint_observable", "local_strict_dissipativity",
         "sampled_strict_dissipativity", "lq_ocp_convex", "lq_receding_horizon_stabilizing",
         "lq_nl_second_order", "optimal_steady_state_operation"]


# --- closed-form system theory --------------------------------------------------------
def test_pbh_controllable_pair():
    A = np.array([[1.0, 1.0], [0.0, 1.0]])  # double integrator: controllable
    B = np.array([[0.0], [1.0]])
    assert all(m["controllable"] for m in pbh_modes(A, B))
    assert unobservable_subspace(A, B).shape == (2, 0)


def test_pbh_uncontrollable_pair_names_the_mode():
    A = np.diag([0.5, 2.0])
    B = np.array([[1.0], [0.0]])  # the mode 2.0 is not actuated
    modes = {round(m["eigenvalue"].real, 6): m for m in pbh_modes(A, B)}
    assert modes[0.5]["controllable"] and not modes[2.0]["controllable"]
    np.testing.assert_allclose(np.abs(modes[2.0]["left_vector"]), [0, 1], atol=1e-12)
    V = unobservable_subspace(A, B)
    np.testing.assert_allclose(np.abs(V.ravel()), [0, 1], atol=1e-12)


def test_pbh_repeated_eigenvalue():
    """A = I (2x2) with one input: rank [A - I, B] = 1 < 2, uncontrollable although
    the controllability matrix of a perturbed version might look full rank."""
    A = np.eye(2)
    B = np.array([[1.0], [1.0]])
    assert not pbh_modes(A, B)[0]["controllable"]
    V = unobservable_subspace(A, B)
    assert V.shape[1] == 1
    np.testing.assert_allclose(np.abs(V.ravel()), [1 / np.sqrt(2)] * 2, atol=1e-12)


def test_pbh_badly_scaled_but_controllable():
    """Eigenvalues 1e-3 and 1: ctrb columns differ by 1e3 in scale; PBH still decides."""
    A = np.diag([1e-3, 1.0])
    B = np.array([[1e-4], [1.0]])
    assert all(m["controllable"] for m in pbh_modes(A, B))


def test_observable_mismatch():
    A = np.diag([0.5, 0.9])
    B = np.array([[1.0], [0.0]])
    assert observable_mismatch(A, B, np.array([0.0, 3.0]), 5) == 0.0
    assert observable_mismatch(A, B, np.array([2.0, 0.0]), 5) == pytest.approx(2.0)


# --- reports on models ------------------------------------------------------------------
@pytest.fixture(scope="module")
def cstr_report(cstr, cstr_ss):
    return check_assumptions(cstr, steady_state=cstr_ss, N=10)


def test_report_structure(cstr_report):
    assert list(cstr_report) == NAMES
    d = cstr_report.to_dict()
    json.dumps(d)  # JSON-ready
    for name, c in cstr_report.items():
        assert c.holds in (True, False, None) and c.detail and isinstance(c.data, dict)
    text = str(cstr_report)
    assert all(n in text for n in NAMES)


def test_reactor_verdicts(cstr_report):
    r = cstr_report
    assert r["multiplier_unique"].holds and r["steady_state_interior"].holds
    # x_A + x_B - 1 evolves as (1 - 0.01 u)·(x_A + x_B - 1): not controllable, stable mode 0.88
    assert r["controllable"].holds is False and "0.88" in r["controllable"].detail
    assert r["stabilizable"].holds is True
    assert r["adjoint_observable"].holds is False
    np.testing.assert_allclose(np.abs(r["adjoint_observable"].data["unobservable_basis"]),
                               [[2 ** -0.5, 2 ** -0.5]], atol=1e-9)
    assert r["local_strict_dissipativity"].holds and r["local_strict_dissipativity"].data["margin"] > 0.1
    assert r["sampled_strict_dissipativity"].holds
    assert r["lq_receding_horizon_stabilizing"].holds
    assert r["lq_nl_second_order"].holds
    assert r["lq_ocp_convex"].holds
    per = r["lq_receding_horizon_stabilizing"].data["per_scheme"]
    assert per["iii"]["stabilizing"] and per["ii"]["stabilizing"]
    assert not per["i"]["feasible"] and "1-dimensional subspace" in per["i"]["reason"]
    # scheme (i) compared where it is defined: on the line x_A + x_B = 1, λ modulo [1, 1]
    so = r["lq_nl_second_order"].data["per_scheme"]
    assert so["i"]["defined"] and so["i"]["failures"] == 0 and so["i"]["excluded"]["count"] > 0
    assert all(so["i"]["order"][k] >= 1.8 for k in ("x", "u", "lam")), so["i"]["order"]
    assert all(so["iii"]["order"][k] >= 1.8 for k in ("x", "u", "lam"))


def test_indefinite_storage_report():
    """Dissipative with an indefinite storage: (i) convex at every N, (ii)/(iii) at none;
    the second-order check is done for (i) and declared undefined, with the reason, for the others."""
    prob = lq.models.indefinite_storage()
    r = check_assumptions(prob, N=6)
    assert r["local_strict_dissipativity"].holds is True
    conv = r["lq_ocp_convex"]
    assert conv.holds is False
    assert conv.data["per_scheme"]["i"]["strictly_convex"] == list(range(1, 7))
    assert conv.data["per_scheme"]["ii"]["strictly_convex"] == []
    rh = r["lq_receding_horizon_stabilizing"].data["per_scheme"]
    assert rh["i"]["stabilizing"] and not rh["ii"]["stabilizing"]
    assert "not strictly convex" in rh["ii"]["reason"]
    so = r["lq_nl_second_order"].data["per_scheme"]
    assert so["i"]["defined"] and so["i"]["holds"] is True  # the model is LQ: exact
    assert not so["ii"]["defined"] and "not convex (reduced Hessian eigenvalue" in so["ii"]["reason"]
    assert r["lq_nl_second_order"].holds is None  # scheme (iii) is not defined


def test_critical_cone_dissipativity():
    """W = diag(2, 2, -1) is indefinite for every storage, but positive definite on the
    critical cone Δu_2 = 0 of the strictly active bound u_2 <= 1 (μ̄ = 2)."""
    prob = lq.models.active_indefinite()
    r = check_assumptions(prob, N=5, compare=False)
    assert r["steady_state_interior"].holds is False
    sc = r["strict_complementarity"]
    assert sc.holds is True and "u[1] <= ub (μ̄ = 2)" in sc.detail
    c = r["local_strict_dissipativity"]
    assert c.holds is True and "critical cone" in c.detail and "u[1] <= ub" in c.detail
    assert c.data["active_names"] == ["u[1] <= ub"]
    assert c.data["margin"] > 0.01  # scaled: relative to the largest curvature over the variables' ranges
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    raw = lq.quadratic_storage(lqa, psd=False, active=lqa.active_rows(), scaled=False)
    assert raw.margin > 0.5  # in the model's own units
    full = lq.quadratic_storage(lqa, psd=False)
    assert full.margin < 0  # on all of R^3 no storage works


def test_weakly_active_is_inconclusive():
    """ℓ = (x - 2)² + u², u <= 0.8 with the unconstrained optimum u = 0.8 on the bound:
    active with μ̄ = 0, so the critical cone is not a subspace."""
    prob = lq.models.bound_active(0.8)
    r = check_assumptions(prob, N=5, compare=False)
    assert r["strict_complementarity"].holds is False
    assert r["local_strict_dissipativity"].holds is None
    assert "strict complementarity" in r["local_strict_dissipativity"].detail


def test_steady_state_on_bound():
    prob = lq.models.bound_active(0.5)
    r = check_assumptions(prob, N=5, compare=False)
    c = r["steady_state_interior"]
    assert c.holds is False and "u[0] <= ub" in c.detail
    assert c.data["active"][0]["mu"] == pytest.approx(3.0, abs=1e-5)
    assert r["multiplier_unique"].holds is True


def test_licq_failure():
    """Two active constraints u <= 1 and 2u <= 2 with parallel gradients: μ̄ is not unique."""
    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: (x[0] - 4) ** 2 + (u[0] - 3) ** 2, 1, 1,
                          x_bounds=([-10], [10]), u_bounds=([-10], [10]),
                          constraints=lambda x, u: [u[0] - 1, 2 * u[0] - 2])
    ss = lq.solve_steady_state(prob)
    np.testing.assert_allclose(ss.u, [1.0], atol=1e-6)
    r = check_assumptions(prob, steady_state=ss, N=5, compare=False)
    c = r["multiplier_unique"]
    assert c.holds is False and "LICQ fails" in c.detail and len(c.data["active"]) == 2


def test_not_strictly_dissipative():
    """ℓ = -x² + 0.01u², x+ = 0.9x + u: the SOP optimum x̄ = 0 is a *maximum* along
    steady states x = 10 u, so no storage can make the rotated cost positive."""
    prob = lq.EconomicOCP(lambda x, u: 0.9 * x + u, lambda x, u: -x[0] ** 2 + 0.01 * u[0] ** 2, 1, 1,
                          x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    ss = lq.solve_steady_state(prob, initial_guesses=[[0.0, 0.0]])
    r = check_assumptions(prob, steady_state=ss, N=5, compare=False)
    assert r["local_strict_dissipativity"].holds is False


def test_uncontrollable_unstable_not_stabilizable():
    prob = lq.EconomicOCP(lambda x, u: [1.2 * x[0], 0.5 * x[1] + u[0]],
                          lambda x, u: x[0] ** 2 + x[1] ** 2 + u[0] ** 2, 2, 1,
                          x_bounds=([-1, -1], [1, 1]), u_bounds=([-1], [1]))
    r = check_assumptions(prob, N=5, compare=False)
    assert r["controllable"].holds is False and r["stabilizable"].holds is False
    assert "1.2" in r["stabilizable"].detail


def test_lq_example_report(lqex, lqex_ss):
    r = check_assumptions(lqex, steady_state=lqex_ss, N=10)
    assert all(r[n].holds for n in NAMES), str(r)
    assert "exact" in r["lq_nl_second_order"].detail


# --- invariance -----------------------------------------------------------------------
def test_adjoint_invariance_reactor(cstr, cstr_ss):
    inv = lq.adjoint_invariance(cstr, 10, steady_state=cstr_ss)
    i, ii, iii = (inv[s] for s in lq.Scheme)
    assert iii.invariant and iii.u0_error < 1e-8 and iii.lam0_error < 1e-6
    assert ii.invariant is False and ii.u0_error > 0.1 and ii.predicted_invariant is False
    assert i.invariant and i.predicted_invariant
    assert all(r.agrees for r in inv.values())
    # scheme (i): λ is unique only modulo the unobservable direction [1, 1], and solvers pick
    # different representatives: the default (Newton from λ̄) λ̄ itself, Ipopt one far from it;
    # both differ from λ̄ only inside V, and their canonical representatives agree
    ip = lq.adjoint_invariance(cstr, 10, steady_state=cstr_ss, method="ipopt")[lq.Scheme.TERMINAL_EQUALITY]
    assert i.lam0_error < 1e-6 and ip.lam0_error > 1.0
    assert i.lam0_error_observable < 1e-6 and ip.lam0_error_observable < 1e-6
    np.testing.assert_allclose(ip.lam_canonical, i.lam_canonical, atol=1e-6)


def test_adjoint_invariance_controllable_model(lqex, lqex_ss):
    inv = lq.adjoint_invariance(lqex, 8, steady_state=lqex_ss)
    assert inv[lq.Scheme.LINEAR_PENALTY].invariant and not inv[lq.Scheme.FREE].invariant
    assert inv[lq.Scheme.FREE].observable_mismatch > 1e-3
    assert all(r.agrees for r in inv.values())


def test_adjoint_invariance_active_bounds_pin_u():
    """Williams–Otto: the SOP has active input bounds with μ̄ > 0.  Scheme (ii)'s terminal mismatch
    -λ̄ is observable (the unconstrained LQ conditions say "moves"), but the bounds absorb it: the
    nonlinear solution from x̄ stays at ū, and the prediction (the LQ-OCP with its constraints) says so."""
    prob = lq.models.williams_otto()
    ss = lq.solve_steady_state(prob)
    ii = lq.adjoint_invariance(prob, 10, steady_state=ss)[lq.Scheme.FREE]
    assert ii.observable_mismatch > 1e-3          # the old, unconstrained prediction: not invariant
    assert ii.invariant and ii.u0_error < 1e-8
    assert ii.predicted_invariant and ii.prediction == "LQ-OCP" and ii.agrees
    # independent check: the same N-stage problem from x̄ with plain Ipopt keeps u_0 at ū
    sol = lq.solve_ocp(prob, ss.x, 10, "ii", steady_state=ss, method="ipopt")
    assert np.max(np.abs(sol.u[0] - ss.u)) < 1e-5 * (1 + np.max(np.abs(ss.u)))


def test_multiplier_estimate_converges(cstr, cstr_ss):
    est = lq.estimate_multiplier(cstr, [0.3, 0.7], (10, 20, 40, 80), steady_state=cstr_ss)
    assert est.success.all()
    assert np.all(np.diff(est.lam_error) < 0) and est.lam_error[-1] < 2.0
    # the error that remains lies along the unobservable direction [1, 1]
    d = est.lam[-1] - cstr_ss.lam
    assert abs(d[0] - d[1]) < 1e-3 * abs(d[0]) + 1e-6


def test_receding_horizon_undecided_with_active_constraints():
    """The LQ feedback without inequalities says nothing when bounds are active at (x̄, ū)."""
    r = check_assumptions(lq.models.active_indefinite(), N=5, compare=False)
    c = r["lq_receding_horizon_stabilizing"]
    assert c.holds is None and "constraints are active" in c.detail
    assert "critical cone" in r["lq_ocp_convex"].detail


def test_weakly_controllable_pair_is_not_a_false_no():
    """A = diag(1, 1 + 1e-9), B = [1, 1]: controllable, but PBH's σ_min is about 7e-10."""
    from lqempc.analysis.assumptions import check_controllable
    from lqempc.lq import LQApproximation

    A = np.diag([1.0, 1.0 + 1e-9]); B = np.array([[1.0], [1.0]])
    z = np.zeros
    lqa = LQApproximation(A=A, B=B, C=z((0, 2)), D=z((0, 1)), Q=np.eye(2), S=z((2, 1)), R=np.eye(1),
                          q=z(2), r=z(1), g_bar=z(0), x_bar=z(2), u_bar=z(1), lam_bar=z(2), mu_bar=z(0))
    assert not all(m["controllable"] for m in pbh_modes(A, B))  # the old, PBH-only verdict
    c, s = check_controllable(lqa)
    assert c.holds is True and "weakly controllable" in c.detail and s.holds is True


@pytest.mark.parametrize("n_tanks", [8, 16])
def test_chain_of_identical_reactors(n_tanks):
    """Each tank's x_A + x_B is not actuated at the steady state (as in the paper's reactor):
    the staircase finds an n_tanks-dimensional controllable subspace, stable modes outside it."""
    from lqempc.core.systems import controllability_staircase

    prob = lq.models.cstr_chain(n_tanks)
    ss = lq.solve_steady_state(prob, n_starts=2)
    lqa = lq.linearize(prob, ss)
    st = controllability_staircase(lqa.A, lqa.B)
    assert st["dim"] == n_tanks
    r = check_assumptions(prob, steady_state=ss, N=5, compare=False)
    assert r["controllable"].holds is False and f"dimension {n_tanks} of {2 * n_tanks}" in r["controllable"].detail
    assert r["stabilizable"].holds is True


def test_chain_of_controllable_subsystems():
    """Identical 2-state subsystems in series, input into the first: controllable at nx = 32,
    although the controllability matrix's numerical rank is far below 32."""
    from lqempc.core.systems import controllability_staircase

    As = np.array([[0.9, 0.2], [-0.1, 0.8]])
    m = 16
    A = np.kron(np.eye(m), As) + np.kron(np.eye(m, k=-1), 0.1 * np.eye(2))
    B = np.zeros((2 * m, 1)); B[0] = 1.0
    st = controllability_staircase(A, B)
    assert st["controllable"] and st["margin"] > 1e-4
    assert np.linalg.matrix_rank(np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(2 * m)])) < 2 * m


def test_sampled_dissipation_excludes_an_overflowed_integrator():
    """Explicit Euler of ẋ = −x³ + u blows up from the box's far corner (f(4, ·) ≈ −1e47): those samples are
    counted and left out, and the worst sample named is finite; the count is checked against the model's
    map on the same Sobol points, evaluated here."""
    from scipy.stats import qmc

    from data.hostile_models import explicit_cubic

    prob = explicit_cubic()
    ss = lq.solve_steady_state(prob)
    chk = lq.check_assumptions(prob, N=5, compare=False)["sampled_strict_dissipativity"]
    Z = qmc.scale(qmc.Sobol(d=2, scramble=True, seed=0).random(2048), [0, 0], [4, 3])
    f = np.array([float(prob.f(z[0], z[1])) for z in Z])
    far = ~np.isfinite(f) | (np.abs(f - ss.x[0]) / 4 > 1e6)
    assert far.sum() > 100 and chk.data["overflowed"] == int(far.sum())
    assert "overflowed" in chk.detail
    c = lq.linearize(prob, ss).scaling.cost
    assert abs(chk.data["worst_value"]) <= 1e12 * c  # before: the corner z = (3.99, 0.26), rotated cost −1.3e93
    worst = chk.data["worst_point"]
    assert abs(float(prob.f(worst[0], worst[1])) - ss.x[0]) / 4 <= 1e6
    assert np.isfinite(chk.data["worst_value"])
