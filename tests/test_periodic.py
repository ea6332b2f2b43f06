"""Periodic operation (issue 22): orbits, the lift, the witness, the time-varying schemes and the invariance argument.

Every number is checked against something independent of the code under test: a closed form (a scalar
linear plant whose optimal period-2 orbit is known), simulation with the model's own map, KKT residuals
assembled here from CasADi derivatives, and an NLP of the time-varying OCP written here with plain
CasADi/Ipopt.  Bailey's reactor runs with explicit RK4 (25 steps of 0.008: stable for its rate constants,
and about ten times cheaper to build than the default collocation).
"""

import casadi as ca
import numpy as np
import pytest

import lqempc as lq
from lqempc.periodic.lift import lifted_steady_state
from lqempc.periodic.schemes import orbit_cost, orbit_guess
from lqempc.periodic.invariance import cheaper_solutions, stationarity_at
from lqempc.periodic.witness import steady_state_witness


def tiny():
    """x⁺ = x/2 + u, ℓ = x² - 3u², |x|, |u| <= 1: steady state 0 (cost 0); the period-2 orbit x = ∓2/3, u = ±1."""
    return lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
                          x_bounds=([-1], [1]), u_bounds=([-1], [1]), name="tiny", x_names=["level"],
                          u_names=["flow"])


#: closed form of the period-2 orbit (phase with x_0 = -2/3): x, u, λ (adjoint equations λ_k = λ_{k+1}/2 + 2x_k)
TINY_ORBIT = {"x": [-2 / 3, 2 / 3], "u": [1.0, -1.0], "lam": [-8 / 9, 8 / 9], "mu_bound": 46 / 9,
              "average": 4 / 9 - 3}


def at_phase_of(orbit, x0):
    """The orbit shifted so that its phase 0 is the point nearest x0."""
    k = int(np.argmin(np.max(np.abs(orbit.x - x0), axis=1)))
    return orbit.shifted(k)


@pytest.fixture(scope="module")
def small():
    prob = tiny()
    return prob, lq.solve_steady_state(prob), lq.solve_periodic_orbit(prob, 2)


@pytest.fixture(scope="module")
def bailey():
    prob = lq.models.bailey(method="rk4", steps=25)
    ss = lq.solve_steady_state(prob)
    return prob, ss, lq.solve_periodic_orbit(prob, 10, steady_state=ss)


@pytest.fixture(scope="module")
def eo():
    prob = lq.models.ethylene_oxide(T_c=1.1)
    ss = lq.solve_steady_state(prob)
    return prob, ss, lq.solve_periodic_orbit(prob, 10, steady_state=ss)


def kkt_here(prob, orbit):
    """The periodic Lagrangian's gradient and the constraints, built here over the whole period in SX."""
    P, nx, nu = orbit.period, prob.nx, prob.nu
    X, U = ca.SX.sym("X", nx, P), ca.SX.sym("U", nu, P)
    L = 0
    for k in range(P):
        xk, uk, xn = X[:, k], U[:, k], X[:, (k + 1) % P]
        L += prob.ell(xk, uk) + ca.dot(ca.DM(orbit.lam[(k + 1) % P]), prob.f(xk, uk) - xn)
        L += ca.dot(ca.DM(orbit.mu[k]), prob.g(xk, uk))
    w = ca.vertcat(ca.vec(X), ca.vec(U))
    grad = ca.Function("grad", [w], [ca.gradient(L, w)])(np.concatenate([orbit.x.ravel(), orbit.u.ravel()]))
    g = np.array([np.asarray(prob.g(orbit.x[k], orbit.u[k]), float).ravel() for k in range(P)])
    fin = np.isfinite(g)
    return (float(np.abs(np.asarray(grad)).max()), float(np.max(np.where(fin, g, -np.inf))),
            float(np.max(np.abs(np.where(fin, orbit.mu * np.where(fin, g, 0), 0)))))


def simulate(prob, x0, U):
    xs = [np.asarray(x0, float)]
    for u in U:
        xs.append(np.asarray(prob.f(xs[-1], u), float).ravel())
    return np.array(xs)


# -- orbits and the search ------------------------------------------------------------------------------------
def test_tiny_orbit_is_the_closed_form(small):
    prob, ss, orb = small
    o = at_phase_of(orb, TINY_ORBIT["x"][0])
    assert orb.success and orb.status is lq.Status.SOLVED and orb.period == 2
    np.testing.assert_allclose(o.x.ravel(), TINY_ORBIT["x"], atol=1e-12)
    np.testing.assert_allclose(o.u.ravel(), TINY_ORBIT["u"], atol=1e-12)
    np.testing.assert_allclose(o.lam.ravel(), TINY_ORBIT["lam"], atol=1e-12)
    names = prob.g_names()
    assert o.mu[0, names.index("u[0] <= ub")] == pytest.approx(TINY_ORBIT["mu_bound"], abs=1e-10)
    assert o.mu[1, names.index("u[0] >= lb")] == pytest.approx(TINY_ORBIT["mu_bound"], abs=1e-10)
    assert o.average_cost == pytest.approx(TINY_ORBIT["average"], abs=1e-12)
    assert ss.cost == pytest.approx(0.0, abs=1e-12) and o.gain > 0.05
    assert o.verification["closure"] < 1e-12 and o.verification["kkt"] < 1e-12
    assert orb.to_dict()["period"] == 2 and "starts" not in orb.to_dict()


def test_search_finds_period_two_and_records_what_it_tried(small):
    prob, ss, _ = small
    res = lq.best_periodic_operation(prob, range(1, 5), steady_state=ss)
    assert res.success and res.beats and res.orbit.period == 2   # P = 4 ties with P = 2: the shorter is kept
    assert res.orbit.average_cost == pytest.approx(TINY_ORBIT["average"], abs=1e-10)
    assert [r["period"] for r in res.records] == [1, 2, 3, 4]
    assert res.starts == sum(r["starts"] for r in res.records) and res.successes <= res.starts
    assert res.records[3]["starts"] == res.records[2]["starts"] + 1   # P = 4 also starts from P = 2 twice round
    assert "P = 1..4" in res.searched()


def test_one_solver_per_period(small):
    from lqempc.core.cache import BUILDS

    prob, ss, _ = small
    before = BUILDS["OrbitNLP"]
    a = lq.solve_periodic_orbit(prob, 2, steady_state=ss)
    b = lq.solve_periodic_orbit(prob, 2, steady_state=ss, initial_guesses=[np.array([0.9, -0.9])])
    assert BUILDS["OrbitNLP"] == before and len(a.starts) == 5 and len(b.starts) == 1
    assert b.success and b.starts[0]["kind"] == "given 0"   # an input sequence alone: states simulated


def test_period_one_is_the_steady_state():
    for prob in (lq.models.cstr(), lq.models.bound_active()):
        ss = lq.solve_steady_state(prob)
        orb = lq.solve_periodic_orbit(prob, 1, steady_state=ss)
        assert orb.success and abs(orb.gain) < 1e-9
        np.testing.assert_allclose(orb.x[0], ss.x, atol=1e-9)
        np.testing.assert_allclose(orb.lam[0], ss.lam, rtol=1e-8, atol=1e-9)   # the same sign convention
        np.testing.assert_allclose(orb.mu[0], ss.mu, rtol=1e-6, atol=1e-9)


def test_bailey_orbit_verified_independently(bailey):
    prob, ss, orb = bailey
    assert orb.success and orb.gain > 0.1   # 12.1 % cheaper than the steady state
    sim = simulate(prob, orb.x[0], orb.u)   # closed by simulation with the model's own map
    assert np.max(np.abs(sim[-1] - sim[0])) < 1e-10
    avg = np.mean([float(prob.ell(sim[k], orb.u[k])) for k in range(orb.period)])
    assert avg == pytest.approx(orb.average_cost, abs=1e-12)
    assert (ss.cost - avg) / abs(ss.cost) == pytest.approx(orb.gain, rel=1e-9)
    stat, infeas, comp = kkt_here(prob, orb)
    assert stat < 1e-10 and infeas < 1e-12 and comp < 1e-12 and np.all(orb.mu >= 0)


def test_failed_search_is_a_status_not_a_result():
    """x⁺ = x + 1 has no periodic orbit: every solve fails, and the search says so."""
    prob = lq.EconomicOCP(lambda x, u: x + 1 + 0 * u, lambda x, u: x[0] ** 2 + u[0] ** 2, 1, 1,
                          x_bounds=([-5], [5]), u_bounds=([-1], [1]), name="drift")
    orb = lq.solve_periodic_orbit(prob, 2)
    assert not orb.success and orb.status is not lq.Status.SOLVED and "no start" in orb.message
    res = lq.best_periodic_operation(prob, [1, 2])
    assert not res.success and res.orbit is None and not res.beats and res.status is not lq.Status.SOLVED
    assert "no orbit converged" in res.message and res.successes == 0
    with pytest.raises(lq.ModelError):
        lq.solve_ocp(prob, [0.0], 3, "iii", orbit=orb)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", None])
def test_bad_period_is_one_line(small, bad):
    prob = small[0]
    for call in (lambda: lq.periodic.lift_model(prob, bad), lambda: lq.solve_periodic_orbit(prob, bad),
                 lambda: lq.best_periodic_operation(prob, [1, bad])):
        with pytest.raises(lq.ModelError) as err:
            call()
        assert "\n" not in str(err.value) and "positive integer" in str(err.value)


# -- the lift --------------------------------------------------------------------------------------------------
def test_lifted_steady_state_is_the_orbit(small):
    prob, _, orb = small
    lifted = lq.periodic.lift_model(prob, 2)
    assert (lifted.nx, lifted.nu, lifted.name) == (1, 2, "tiny-lift2")
    lss = lq.solve_steady_state(lifted)   # the lifted SOP, by its own multistart
    o = at_phase_of(orb, lss.x)
    np.testing.assert_allclose(lss.x, o.x[0], atol=1e-9)
    np.testing.assert_allclose(lss.u, o.u.ravel(), atol=1e-9)
    np.testing.assert_allclose(lss.lam, o.lam[0], atol=1e-9)
    assert lss.cost / 2 == pytest.approx(orb.average_cost, abs=1e-10)
    mapped = lifted_steady_state(prob, lifted, orb, int(np.argmin(np.abs(orb.x[:, 0] - lss.x[0]))))
    np.testing.assert_allclose(mapped.mu, lss.mu, atol=1e-8)


def test_lift_of_a_nonlinear_model(eo):
    prob, ss, _ = eo
    orb = lq.solve_periodic_orbit(prob, 2, steady_state=ss)
    lifted = lq.periodic.lift_model(prob, 2)
    lss = lq.solve_steady_state(lifted, initial_guesses=[np.concatenate([orb.x[0], orb.u.ravel()])])
    o = at_phase_of(orb, lss.x)
    np.testing.assert_allclose(lss.x, o.x[0], atol=1e-7)
    np.testing.assert_allclose(lss.u, o.u.ravel(), atol=1e-7)
    np.testing.assert_allclose(lss.lam, o.lam[0], rtol=1e-6, atol=1e-8)
    assert lss.cost / 2 == pytest.approx(orb.average_cost, rel=1e-10)
    # the lifted map and cost are the model's, composed
    U = orb.u
    assert np.allclose(np.asarray(lifted.f(orb.x[0], U.ravel())).ravel(), simulate(prob, orb.x[0], U)[-1])


# -- the witness -------------------------------------------------------------------------------------------------
def test_witness_check_is_registered_out_of_the_fast_set(small):
    from lqempc.analysis.checks import CHECKS

    assert CHECKS["optimal_steady_state_operation"].compare
    prob, ss, _ = small
    fast = lq.check_assumptions(prob, steady_state=ss, N=3, compare=False, n_samples=64)
    assert "optimal_steady_state_operation" not in fast
    holds, detail, data = steady_state_witness(prob, ss, lq.linearize(prob, ss))
    assert holds is False and data["period"] == 2 and data["gain"] > 0.05
    assert detail.startswith("a period-2 orbit is cheaper by ")
    assert "the steady state is not the optimal operating point, so no strict dissipativity at it" in detail
    assert data["orbit"]["period"] == 2 and data["periods"] == [2]  # the first witness ends the search
    assert "P = 3..12 not searched (after the first cheaper orbit)" in detail


def test_witness_true_only_with_a_global_certificate():
    ex = lq.models.lq_example()   # linear-quadratic: the quadratic storage is global
    ss = lq.solve_steady_state(ex)
    holds, detail, _ = steady_state_witness(ex, ss, lq.linearize(ex, ss))
    assert holds is True and "linear-quadratic" in detail
    prob = lq.models.cstr()       # nonlinear: the storage is local, so at most "not proven"
    ss = lq.solve_steady_state(prob)
    holds, detail, data = steady_state_witness(prob, ss, lq.linearize(prob, ss), local_margin=0.8)
    assert holds is None and "locally optimal" in detail and "P = 2..12" in data["searched"]


@pytest.mark.parametrize("name", ["cstr", "cstr_chain", "van_de_vusse", "williams_otto", "ethylene_oxide",
                                  "jacketed_cstr", "evaporator", "growth", "quadruple_tank", "gruene_linear",
                                  "lq_example", "indefinite_storage", "active_indefinite", "bound_active"])
def test_no_orbit_beats_the_dissipative_models(name):
    factory = getattr(lq.models, name)
    prob = factory(2) if name == "cstr_chain" else factory()
    res = lq.best_periodic_operation(prob, range(1, 4), n_phases=2)
    assert res.success and not res.beats, res.message
    assert res.orbit.period == 1 and res.successes >= len(res.periods)
    assert all(r["gain"] is None or not np.isfinite(r["gain"]) or r["gain"] <= res.tol for r in res.records)


def test_witness_with_a_period_ten_orbit():
    """The oscillator's best orbit has period 10 and none of period ≤ 6 beats x̄ = 0: the check finds a
    witness within P ≤ 12 (it stopped at P = 5 before), names the periods searched, and the witness is
    verified here: the orbit closes under the model's own map and its average cost is below ℓ(x̄, ū)."""
    from data.hostile_models import oscillator

    prob = oscillator()
    ss = lq.solve_steady_state(prob)
    np.testing.assert_allclose(ss.x, 0, atol=1e-8)
    holds, detail, data = steady_state_witness(prob, ss, lq.linearize(prob, ss))
    assert holds is False and 7 <= data["period"] <= 12 and "searched P = 2.." in detail
    assert lq.best_periodic_operation(prob, range(2, 6), steady_state=ss, n_phases=2).beats is False
    orb = data["orbit"]
    x, u = np.asarray(orb["x"]), np.asarray(orb["u"])
    nxt = np.array([np.array(prob.f(x[k], u[k])).ravel() for k in range(len(x))])
    np.testing.assert_allclose(nxt, np.roll(x, -1, axis=0), atol=1e-8)
    avg = np.mean([float(prob.ell(x[k], u[k])) for k in range(len(x))])
    assert avg < ss.cost - 1e-4
    best = lq.best_periodic_operation(prob, range(2, 13), steady_state=ss, n_phases=2)
    assert best.orbit.period == 10 and best.orbit.minimal_period == 10


def test_orbits_are_reported_with_their_minimal_period():
    """Nothing beats the reactor's steady state: a search over P = 2..4 returns the steady state itself,
    period 1 (it returned the steady state twice as a period-2 orbit), and every record names the minimal
    period; the oscillator's period-10 orbit found by a P = 20 solve is reported with period 10."""
    from data.hostile_models import oscillator

    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    res = lq.best_periodic_operation(prob, range(2, 5), steady_state=ss, n_phases=2)
    assert not res.beats and res.orbit.period == 1 and res.orbit.x.shape == (1, 2)
    np.testing.assert_allclose(res.orbit.x[0], ss.x, atol=1e-6)
    assert all(r["minimal_period"] == 1 for r in res.records)
    osc = oscillator()
    ten = lq.solve_periodic_orbit(osc, 10, n_phases=2)
    twenty = lq.solve_periodic_orbit(osc, 20, initial_guesses=[(np.tile(ten.x, (2, 1)), np.tile(ten.u, (2, 1)))])
    assert twenty.period == 20 and twenty.minimal_period == 10
    red = twenty.reduced()
    assert red.period == 10 and red.x.shape == (10, 2)
    assert red.average_cost == pytest.approx(ten.average_cost, abs=1e-9)


# -- the time-varying schemes --------------------------------------------------------------------------------------
def own_ocp(prob, x0, N, scheme, x_term, lam_term, guess):
    """The time-varying OCP written here with plain CasADi/Ipopt, warm-started (with duals' pushes small) at guess."""
    nx, nu = prob.nx, prob.nu
    X, U = ca.SX.sym("X", nx, N + 1), ca.SX.sym("U", nu, N)
    J = sum(prob.ell(X[:, k], U[:, k]) for k in range(N))
    g = [prob.f(X[:, k], U[:, k]) - X[:, k + 1] for k in range(N)]
    lbg, ubg = [np.zeros(N * nx)], [np.zeros(N * nx)]
    if prob.nh:
        g += [prob.h(X[:, k], U[:, k]) for k in range(N)]
        lbg.append(np.full(N * prob.nh, -np.inf))
        ubg.append(np.zeros(N * prob.nh))
    if scheme == "iii":
        J += ca.dot(ca.DM(lam_term), X[:, N])
    if scheme == "i":
        g.append(X[:, N] - x_term)
        lbg.append(np.zeros(nx))
        ubg.append(np.zeros(nx))
    lbx = np.concatenate([x0] + [prob.x_lb] * N + [prob.u_lb] * N)
    ubx = np.concatenate([x0] + [prob.x_ub] * N + [prob.u_ub] * N)
    S = ca.nlpsol("own", "ipopt", {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": J, "g": ca.vertcat(*g)},
                  {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12, "bound_relax_factor": 0.0,
                                                  "warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
                                                  "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-9}})
    w0 = np.concatenate([guess.x.ravel(), guess.u.ravel()])
    r = S(x0=np.clip(w0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    w = np.asarray(r["x"]).ravel()
    lam = np.asarray(r["lam_g"]).ravel()[:N * nx].reshape(N, nx)   # λ_1..λ_N
    return S.stats()["success"], w[:(N + 1) * nx].reshape(N + 1, nx), w[(N + 1) * nx:].reshape(N, nu), lam


@pytest.mark.parametrize("scheme,phase,start", [("iii", 1, "near"), ("ii", 1, "near"), ("i", None, "steady state"),
                                                ("iii", 3, "steady state")])
def test_time_varying_schemes_against_an_nlp_written_here(bailey, scheme, phase, start):
    prob, ss, orb = bailey
    lo, hi = prob.sampling_box()
    N = 10 if scheme == "i" else 6
    if phase is None:  # x_N = x̄_(k+N) is reachable from x̄ in 10 steps at few phases (the inputs sit on their
        phase = int(np.argmax(orb.x[:, 2]))  # bounds): the orbit's hottest point is one of them
    near = orb.x[phase] + 1e-3 * (hi - lo)[:prob.nx] * np.array([1.0, -1.0, 1.0])
    x0 = np.clip(near if start == "near" else ss.x, prob.x_lb, prob.x_ub)
    sol = lq.solve_ocp(prob, x0, N, scheme, orbit=orb, phase=phase)
    j = (phase + N) % orb.period
    assert sol.success
    # (a) the NLP written here, warm-started at lqempc's solution, stays there: a KKT point of the same problem
    ok, X, U, lam = own_ocp(prob, x0, N, scheme, orb.x[j], orb.lam[j], sol)
    assert ok and np.max(np.abs(sol.u - U)) < 1e-6 and np.max(np.abs(sol.x - X)) < 1e-6
    assert np.max(np.abs(sol.lam[1:] - lam)) < 1e-6
    if scheme != "ii":  # (b) from the orbit, both find the same solution (for (ii) the orbit is far from one)
        ok, X, U, lam = own_ocp(prob, x0, N, scheme, orb.x[j], orb.lam[j], orbit_guess(prob, orb, phase, N, scheme, x0))
        assert ok and np.max(np.abs(sol.u - U)) < 1e-6 and np.max(np.abs(sol.lam[1:] - lam)) < 1e-6
    if scheme == "iii":
        np.testing.assert_allclose(sol.lam[-1], orb.lam[j], atol=1e-9)   # λ_N = λ̄_(k+N)
    if scheme == "i":
        np.testing.assert_allclose(sol.x[-1], orb.x[j], atol=1e-9)       # x_N = x̄_(k+N)


def test_orbit_of_another_model_or_a_bad_phase_is_refused(small):
    prob, _, orb = small
    other_cost = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 2 * u[0] ** 2, 1, 1,
                                x_bounds=([-1], [1]), u_bounds=([-1], [1]), name="other")
    cstr_orbit = lq.solve_periodic_orbit(lq.models.cstr(), 1)
    calls = {"fingerprint": lambda: lq.solve_ocp(other_cost, [0.0], 3, "iii", orbit=orb),
             "dimensions": lambda: lq.solve_ocp(prob, [0.0], 3, "iii", orbit=cstr_orbit),
             "not an orbit": lambda: lq.solve_ocp(prob, [0.0], 3, "iii", orbit=object()),
             "closed loop": lambda: lq.simulate_closed_loop(other_cost, [0.0], 3, "i", 2, orbit=orb)}
    for bad in (-1, 2, 1.0, True, "0"):
        calls[f"phase {bad!r}"] = lambda bad=bad: lq.solve_ocp(prob, [0.0], 3, "iii", orbit=orb, phase=bad)
    for what, call in calls.items():
        with pytest.raises(lq.ModelError) as err:
            call()
        assert "\n" not in str(err.value), what
    with pytest.raises(lq.ModelError, match="fingerprint"):
        calls["fingerprint"]()


def test_tiny_closed_loops_reach_the_orbit(small):
    prob, ss, orb = small
    tab = lq.periodic_horizons(prob, orb, horizons=(1, 2), steps=30, steady_state=ss)
    assert [tab.per_scheme[s]["N_min"] for s in ("i", "ii", "iii")] == [1, 1, 1]
    assert max(tab.per_scheme["iii"]["deviation"]) <= 1e-7   # the loops stop once a period is within tol/10
    cl = lq.simulate_closed_loop(prob, [0.0], 2, "iii", 40, orbit=orb)
    np.testing.assert_allclose(np.abs(cl.u[-4:].ravel()), 1.0, atol=1e-7)   # bang-bang, as the orbit
    assert cl.deviation < 1e-9


# -- the invariance argument ------------------------------------------------------------------------------------------
def test_stationarity_at_every_phase_of_bailey(bailey):
    prob, ss, orb = bailey
    N, moved = 10, []
    for k in range(orb.period):
        r = stationarity_at(prob, orb, k, N, steady_state=ss)
        assert r["nco_iii"] <= 1e-8, (k, r)                     # the orbit with λ̄_k solves (iii)'s NCOs
        assert r["return_error"] <= 1e-6, (k, r)                 # and the warm-started solve returns it
        assert r["nco_ii"] > 0.1                                 # (ii)'s NCOs fail: λ_N = 0, not λ̄_(k+N)
        moved.append(r["u0_move_ii"])
    assert max(moved) > 0.1   # and u_0 moves, where no active bound holds it


def test_optimality_refuted_by_a_solve_from_the_steady_state(eo):
    """The ethylene oxide reactor: from a point of its best period-10 orbit, a horizon-10 solve of scheme (iii)
    started from the steady state ends at a KKT point cheaper than following the orbit."""
    prob, ss, orb = eo
    assert orb.success and orb.gain > 5e-3
    found = None
    for k in range(orb.period):
        r = cheaper_solutions(prob, orb, k, 10, steady_state=ss, n_sinusoids=0)
        if r["cheaper"]:
            found = (k, r)
            break
    assert found is not None
    k, r = found
    # independent: simulate the cheaper inputs from x̄_k and price them with the terminal penalty
    U = r["best_u"]
    X = simulate(prob, orb.x[k], U)
    j = (k + 10) % orb.period
    J = sum(float(prob.ell(X[i], U[i])) for i in range(10)) + float(orb.lam[j] @ X[-1])
    assert J == pytest.approx(r["best_cost"], abs=1e-8)
    assert np.all(U >= prob.u_lb - 1e-8) and np.all(U <= prob.u_ub + 1e-8)
    assert np.all(np.asarray([prob.h(x, u) for x, u in zip(X[:-1], U)]).ravel() <= 1e-8)
    assert J < orbit_cost(prob, orb, k, 10, "iii") - 1e-6


def test_bailey_certificate_and_lq_along_the_orbit(bailey):
    prob, ss, orb = bailey
    cert = lq.periodic_certificate(prob, orb)
    assert cert.method == "periodic storage" and cert.holds is False and cert.margin < 0
    plq = lq.linearize_orbit(prob, orb)
    # W_k at one stage, independently: the Hessian of ℓ + λ̄_(k+1)ᵀf there
    k = 4
    z = ca.SX.sym("z", 4)
    L = prob.ell(z[:3], z[3:]) + ca.dot(ca.DM(orb.lam[(k + 1) % 10]), prob.f(z[:3], z[3:]))
    H = np.asarray(ca.Function("H", [z], [ca.hessian(L, z)[0]])(np.concatenate([orb.x[k], orb.u[k]])))
    np.testing.assert_allclose(plq.W[k], H, atol=1e-10)
    cmp = lq.compare_orbit_lq_nl(prob, orb, 5, "iii", phase=0, steady_state=ss)
    assert cmp.outcome == "second order" and not cmp.failures
    assert all(o > 1.8 for o in cmp.order.values() if np.isfinite(o)) and np.isfinite(cmp.order["x"])


def test_tiny_orbit_certified_locally(small):
    prob, ss, orb = small
    for method in ("periodic", "lifted"):
        assert lq.periodic_certificate(prob, orb, method=method).holds is True
    inv = lq.periodic_invariance(prob, orb, 3, steady_state=ss, certificate=lq.periodic_certificate(prob, orb))
    assert inv.stationary and inv.optimal is True and "local" in inv.optimality


def test_closed_loop_of_periodic_iii_converges_to_the_orbit(eo):
    prob, ss, orb = eo
    lo, hi = prob.sampling_box()
    span = (hi - lo)[:prob.nx]
    x0 = orb.x[0] + 0.01 * span
    cl = lq.simulate_closed_loop(prob, x0, 3, "iii", 60, orbit=orb)
    dev = lq.periodic.orbit_deviation(cl.x, orb, 0, span)
    assert cl.success and dev[0] > 5e-3 and dev[-orb.period:].max() < 1e-4
    # the same horizon with the free end settles far from the orbit
    cl2 = lq.simulate_closed_loop(prob, x0, 3, "ii", 20, orbit=orb)
    assert lq.periodic.orbit_deviation(cl2.x, orb, 0, span, any_phase=True)[-orb.period:].max() > 0.1


# -- the study's pieces ------------------------------------------------------------------------------------------------
def test_study_and_its_section(small, tmp_path):
    prob, ss, orb = small
    st = lq.periodic_study(prob, ss, "1:3", quick=True, N=2)
    d = st.to_dict()
    import json

    json.dumps(d)
    assert st.witness["holds"] is False and st.orbit.period == 2 and st.invariance.stationary
    text = "\n".join(lq.periodic_markdown(d, figure="orbit.png"))
    assert text.startswith("## Periodic operation") and "period-2 orbit is cheaper" in text
    assert "![" in text and "(i) V_f(x) = 0" in text and "(ii) V_f(x) = 0" in text and "(iii) V_f(x) = λ̄" in text
    assert "Stationarity holds" in text and "Optimality" in text
    out = lq.plot_orbit(orb, ss, tmp_path / "orbit.png")
    assert out.stat().st_size > 10_000


def test_the_model_layer_shims_warn_and_give_the_same_model(small):
    """``EconomicOCP.lift`` and ``EconomicOCP.from_do_mpc`` stay one release as shims of
    :func:`lqempc.periodic.lift_model` and :func:`lqempc.interop.from_do_mpc`, with a DeprecationWarning."""
    prob = small[0]
    with pytest.warns(DeprecationWarning, match="lqempc.periodic.lift_model"):
        old = prob.lift(2)
    new = lq.periodic.lift_model(prob, 2)
    z = np.linspace(0.1, 0.9, old.nx + old.nu)
    x, u = z[:old.nx], z[old.nx:]
    assert (old.nx, old.nu, old.name) == (new.nx, new.nu, new.name)
    np.testing.assert_allclose(np.array(old.f(x, u), float), np.array(new.f(x, u), float))
    np.testing.assert_allclose(float(old.ell(x, u)), float(new.ell(x, u)))
    with pytest.warns(DeprecationWarning, match="lqempc.interop.from_do_mpc"), pytest.raises(lq.ModelError):
        lq.EconomicOCP.from_do_mpc(object(), t_step=0.1)
