"""The failures seen on models lqempc's authors did not write, one test per class of failure.

1. fast paths that crashed instead of handing over; 2. verdicts that changed with units;
3. inexact derivatives deciding a rank; 4. round-off read as failure; 5. radii crossing bounds;
6. NaN samples; 7. integrators called inside a user's function; 8. solver noise on stderr.
"""

import warnings

import casadi as ca
import numpy as np
import pytest

import lqempc as lq


def growth_with_path_constraint():
    """The issue's reproducer: x⁺ = u, ℓ = -ln(5x^0.34 - u), u <= 5x^0.34 as a path constraint."""
    return lq.EconomicOCP(lambda x, u: u, lambda x, u: -ca.log(5 * x[0] ** 0.34 - u[0]), 1, 1,
                          x_bounds=([0.1], [10]), u_bounds=([0.1], [10]),
                          constraints=lambda x, u: u[0] - 5 * x[0] ** 0.34 + 1e-3)


def cvodes_tank():
    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    F = ca.integrator("F", "cvodes", {"x": x, "p": u, "ode": u - ca.sqrt(x)}, 0.0, 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the embedded call is warned about; tested below
        return lq.EconomicOCP(F, lambda x, u: 0.1 * (u[0] ** 2 - 2 * ca.sqrt(x[0])), 1, 1,
                              x_bounds=([0.01], [4]), u_bounds=([0], [3]))


# 1 -------------------------------------------------------------------------------------------------------
def test_path_constraints_do_not_crash_the_fast_paths():
    p = growth_with_path_constraint()
    rep = lq.check_assumptions(p, N=10)
    assert rep["lq_nl_second_order"].holds is True, rep["lq_nl_second_order"].detail
    c = lq.compare_lq_nl(p, 6, "i")
    assert c.outcome in ("second order", "exact") and not c.failures
    ss = lq.solve_steady_state(p)
    sol = lq.solve_lq_ocp(lq.linearize(p, ss), [2.0], 6, "i", method="riccati")
    assert isinstance(sol.status, lq.Status)  # a result (declined: the model has h), not a crash
    assert not sol.success and "h" in sol.message


def test_an_integrator_failing_inside_newton_hands_over():
    p = cvodes_tank()
    sol = lq.solve_ocp(p, [0.05], 10, "ii")
    assert sol.success, sol.message
    for a in sol.attempts:  # every method that did not give the result says why
        assert a.reason


def test_compare_reaches_a_solver_where_riccati_does_not_apply():
    c = lq.compare_lq_nl(lq.models.active_indefinite(), 10, "iii")
    assert c.outcome == "exact" and not c.failures  # the model is LQ: LQ and nonlinear solutions agree


# 2 -------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [1.0, 1e3, 1e-3])
def test_row_scaling_does_not_change_the_verdicts(k):
    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: -x[0] + u[0] ** 2, 1, 1,
                          x_bounds=([-5], [5]), u_bounds=([-5], [5]), constraints=lambda x, u: k * (x[0] - 1))
    rep = lq.check_assumptions(prob, N=5, compare=False)
    assert rep["strict_complementarity"].holds is True
    assert rep["local_strict_dissipativity"].holds is True
    assert "h[0] <= 0" in rep["steady_state_interior"].detail


def test_a_state_in_other_units_keeps_its_certified_margin():
    """x_A in millionths: the SDP's storage bound is relative to the scale, so no false NO."""
    prob = lq.models.cstr()
    si = lambda x: ca.vertcat(x[0] / 1e6, x[1])
    mm = lq.EconomicOCP(lambda x, u: ca.diag(ca.DM([1e6, 1])) @ prob.f(si(x), u), lambda x, u: prob.ell(si(x), u),
                        2, 1, x_bounds=([0, 0], [1e6, 1]), u_bounds=([0], [20]))
    a = lq.check_assumptions(prob, N=5, compare=False)["local_strict_dissipativity"]
    b = lq.check_assumptions(mm, N=5, compare=False)["local_strict_dissipativity"]
    assert a.holds and b.holds
    assert b.data["margin"] == pytest.approx(a.data["margin"], rel=1e-6)


# 3 -------------------------------------------------------------------------------------------------------
def test_rank_decisions_use_the_integrators_accuracy():
    """Diehl's CSTR through CVODES: x_A + x_B is not actuated (analytically), and the two dual tests agree."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the embedded call is warned about
        prob = lq.models.cstr_cvodes(abstol=1e-8, reltol=1e-6)  # CVODES's default tolerances
    assert prob.embedded == ("CvodesInterface",) and prob.derivative_rtol >= 1e-6
    rep = lq.check_assumptions(prob, N=5, compare=False)
    assert rep["controllable"].holds is False and rep["adjoint_observable"].holds is False
    assert "gap" in rep["controllable"].detail
    st = rep["controllable"].data["staircase"]
    assert st["dim"] == 1 and st["dropped"] < st["tolerance"] < st["margin"]


def test_controllable_and_adjoint_observable_never_contradict():
    rng = np.random.default_rng(0)
    from lqempc.analysis.assumptions import CheckContext, run_check
    from lqempc.lq import LQApproximation

    z = np.zeros
    for _ in range(20):
        n = int(rng.integers(1, 5))
        A = rng.standard_normal((n, n))
        B = rng.standard_normal((n, 1)) * (rng.uniform() > 0.3)
        if rng.uniform() < 0.5:  # an uncontrollable block
            A[0, 1:] = 0.0
            B[0] = 0.0
        lqa = LQApproximation(A=A, B=B, C=z((0, n)), D=z((0, 1)), Q=np.eye(n), S=z((n, 1)), R=np.eye(1), q=z(n),
                              r=z(1), g_bar=z(0), x_bar=z(n), u_bar=z(1), lam_bar=z(n), mu_bar=z(0))
        ctx = CheckContext(None, None, lqa)
        assert run_check("controllable", ctx).holds == run_check("adjoint_observable", ctx).holds


# 4 -------------------------------------------------------------------------------------------------------
def test_round_off_is_exact_not_missing():
    prob = lq.EconomicOCP(lambda x, u: x + 0.1 * (u - ca.sqrt(x)), lambda x, u: 0.1 * (u[0] ** 2 - 2 * ca.sqrt(x[0])),
                          1, 1, x_bounds=([0.1], [4]), u_bounds=([0], [3]))
    rep = lq.check_assumptions(prob, N=10)
    so = rep["lq_nl_second_order"]
    assert so.holds is True, so.detail
    outs = {k: v["outcome"] for k, v in so.data["per_scheme"].items()}
    assert outs["iii"] in ("exact", "second order") and outs["ii"] == "not second order"


def test_four_outcomes_are_distinct():
    from lqempc.analysis.compare import OUTCOMES, classify_order

    r = np.geomspace(1e-1, 1e-3, 6)
    got = {classify_order(r, 3 * r ** 2)[0], classify_order(r, np.full(6, 1e-14))[0],
           classify_order(r, 0.1 * r ** 0.5)[0], classify_order(r, np.full(6, np.nan))[0]}
    assert got == set(OUTCOMES)


def test_the_error_figure_draws_every_outcome():
    from types import SimpleNamespace

    from lqempc import plotting

    r = np.geomspace(1e-1, 1e-3, 4)
    nan = np.full(4, np.nan)
    comps = [SimpleNamespace(scheme="iii", errors={"x": r ** 2, "u": r ** 2, "lam": r ** 2}, N=5, radii=r,
                             order={"x": 2.0, "u": 2.0, "lam": 2.0}, unobservable_basis=None),
             SimpleNamespace(scheme="ii", errors={"x": nan, "u": nan, "lam": nan}, N=5, radii=r,
                             order={"x": np.nan, "u": np.nan, "lam": np.nan}, unobservable_basis=None)]
    fig = plotting.plot_lq_errors(comps, left_out={"i": "not computed: every solve failed"})
    assert fig.axes


# 5 -------------------------------------------------------------------------------------------------------
def test_radii_stay_inside_the_inactive_bounds():
    """x̄ two hundredths from a bound it does not touch: the largest radius keeps inside it."""
    from lqempc.analysis.compare import default_radii

    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: (x[0] - 0.98) ** 2 + 0.01 * (u[0] - 0.3) ** 2, 1, 1,
                          x_bounds=([0.0], [1.0]), u_bounds=([-5], [5]))
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    assert lqa.active_rows().size == 0 and 1.0 - ss.x[0] < 0.05
    r0 = default_radii(lqa)[0]
    assert ss.x[0] + r0 * lqa.scaling.x[0] < 1.0
    c = lq.compare_lq_nl(prob, 5, "iii", steady_state=ss)
    assert c.outcome in ("second order", "exact") and not c.active_set_changed


def test_an_active_set_change_is_said():
    c = lq.compare_lq_nl(lq.models.van_de_vusse(), 5, "iii", radii=[0.2, 0.1, 0.05, 0.01, 0.005, 0.001])
    assert c.active_set_changed and max(c.active_set_changed) >= 0.1
    assert c.outcome == "second order"  # on the radii where the active set holds


# 6 -------------------------------------------------------------------------------------------------------
def test_nan_samples_are_counted_and_left_out():
    rep = lq.check_assumptions(growth_with_path_constraint(), N=5, compare=False, n_samples=256)
    chk = rep["sampled_strict_dissipativity"]
    assert chk.data["undefined"] > 0 and "undefined" in chk.detail
    assert np.isfinite(chk.data["worst_value"])


# 7 -------------------------------------------------------------------------------------------------------
def test_an_integrator_inside_a_lambda_is_treated_like_a_function():
    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    F = ca.integrator("Fl", "cvodes", {"x": x, "p": u, "ode": u - ca.sqrt(x)}, 0.0, 0.5)
    with pytest.warns(UserWarning, match="embedded call node"):
        p = lq.EconomicOCP(lambda x, u: F(x0=x, p=u)["xf"], lambda x, u: (x[0] - 1) ** 2 + u[0] ** 2, 1, 1,
                           x_bounds=([0.01], [4]), u_bounds=([0], [3]), name="lambda-cvodes")
    assert p.embedded == ("CvodesInterface",)
    G = ca.integrator("Gl", "rk", {"x": x, "p": u, "ode": u - ca.sqrt(x)}, 0.0, 0.5, {"simplify": True})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an expandable integrator in a lambda is expanded, with no warning
        q = lq.EconomicOCP(lambda x, u: G(x0=x, p=u)["xf"], lambda x, u: (x[0] - 1) ** 2 + u[0] ** 2, 1, 1,
                           x_bounds=([0.01], [4]), u_bounds=([0], [3]))
    assert q.embedded == () and q.f.is_a("SXFunction")


# 8 -------------------------------------------------------------------------------------------------------
def test_library_calls_do_not_print_solver_noise(capfd):
    before = lq.noise.messages()["nan"]
    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: (x[0] - 0.5) ** 2 + u[0] ** 2
                          + 0.1 * ca.sqrt(x[0] + 0.5), 1, 1, x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    lq.solve_steady_state(prob)
    out = capfd.readouterr()
    assert "NaN detected" not in out.err + out.out
    assert lq.noise.messages()["nan"] > before
    lq.noise.set_verbose(True)
    try:
        lq.solve_steady_state(prob)
    finally:
        lq.noise.set_verbose(False)
    out = capfd.readouterr()
    assert "NaN detected" in out.err + out.out
