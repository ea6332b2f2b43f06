import numpy as np
import pytest

import lqempc as lq
from lqempc.loops.horizon import MinTimeSolver


def test_min_time_closed_form_scalar():
    """x+ = x + u, |u| <= 1, x̄ = 0: from x̂ = 3.5 exactly 4 steps are needed."""
    prob = lq.EconomicOCP(lambda x, u: x + u, lambda x, u: x[0] ** 2 + u[0] ** 2, 1, 1,
                          x_bounds=([-10], [10]), u_bounds=([-1], [1]))
    ss = lq.solve_steady_state(prob)
    np.testing.assert_allclose(ss.x, [0.0], atol=1e-8)
    assert lq.min_time_horizon(prob, [3.5], N_max=10, steady_state=ss) == 4
    assert lq.min_time_horizon(prob, [3.0], N_max=10, steady_state=ss) == 3
    assert lq.min_time_horizon(prob, [9.5], N_max=5, steady_state=ss) is None
    assert lq.min_time_horizon(prob, [0.0], N_max=5, steady_state=ss) == 0


def test_reactor_line_is_reachable(cstr, cstr_ss):
    """On x_A + x_B = 1 the reactor reaches x̄ exactly in a few steps."""
    S = MinTimeSolver(cstr, steady_state=cstr_ss)
    r = S.min_time([0.3, 0.7], 30, 1e-6)
    assert r.N is not None and r.N <= 7
    assert r.distances[r.N] <= 1e-6 and (r.N - 1 not in r.distances or r.distances[r.N - 1] > 1e-6)


def test_reactor_off_line_depends_on_tolerance(cstr, cstr_ss):
    """x_A + x_B - 1 contracts by at most 0.8 per step (u <= 20), so from s_0 - 1 = -0.6
    the distance after N steps is at least 0.6·0.8^N / 2 (max norm): for tol = 1e-6
    that needs N > 55, hence None with N_max = 30; a loose tol gives a finite N."""
    S = MinTimeSolver(cstr, steady_state=cstr_ss)
    assert S.min_time([0.2, 0.2], 30, 1e-6).N is None
    d30 = S.distance(np.array([0.2, 0.2]), 30)[0]
    assert d30 >= 0.6 * 0.8 ** 30 / 2 * 0.99
    n = S.min_time([0.2, 0.2], 30, 1e-2).N
    assert n is not None and n < 30


def test_bisection_agrees_with_linear_scan(cstr, cstr_ss):
    S = MinTimeSolver(cstr, steady_state=cstr_ss)
    for x0 in ([1.0, 0.0], [0.6, 0.4], [0.5, 0.45]):
        res = S.min_time(x0, 20, 1e-3)
        scan = next((N for N in range(1, 21) if S.distance(np.asarray(x0), N)[0] <= 1e-3), None)
        assert res.N == scan


def test_bad_tolerance(cstr, cstr_ss):
    with pytest.raises(lq.ModelError, match="tol must be a positive number"):
        lq.min_time_horizon(cstr, [0.3, 0.7], 10, steady_state=cstr_ss, tol=0.0)


def test_several_tolerances_share_their_distances():
    """min_times / min_time_maps give each tolerance the N of a separate bisection, with fewer phase-1 solves."""
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    tols = (1e-6, 1e-4, 0.05, 0.2)
    states = [[1.0, 0.0], [0.3, 0.6], [0.8, 0.2]]
    shared_solves = separate_solves = 0
    for x0 in states:
        alone = [lq.MinTimeSolver(prob, steady_state=ss).min_time(x0, 10, t) for t in tols]
        together = lq.MinTimeSolver(prob, steady_state=ss).min_times(x0, 10, tols)
        assert [r.N for r in together] == [r.N for r in alone]
        for a, b in zip(alone, together):
            for N, d in a.distances.items():
                assert b.distances[N] == pytest.approx(d, abs=1e-9)
        separate_solves += sum(len(r.distances) for r in alone if r.N != 0)
        shared_solves += max(len(r.distances) for r in together)
    assert shared_solves < separate_solves
    maps = lq.min_time_maps(prob, states, 10, tols, steady_state=ss, serial=True)
    for t in tols:
        assert [r.N for r in maps[t]] == [r.N for r in lq.min_time_map(prob, states, 10, steady_state=ss, tol=t,
                                                                         serial=True)]


def test_several_tolerances_closed_form_scalar():
    """x+ = x + u, |u| <= 1, x̄ = 0, x in [-10, 10]: the distance is measured in the state's range 20,
    d(N) = max(|x̂| - N, 0) / 20, so N(tol) = ceil(|x̂| - 20 tol)."""
    prob = lq.EconomicOCP(lambda x, u: x + u, lambda x, u: x[0] ** 2 + u[0] ** 2, 1, 1,
                          x_bounds=([-10], [10]), u_bounds=([-1], [1]))
    ss = lq.solve_steady_state(prob)
    tols = (1e-6, 0.015, 0.03, 0.085)
    maps = lq.min_time_maps(prob, [[3.5], [-2.2]], 10, tols, steady_state=ss, serial=True)
    for t in tols:
        assert [r.N for r in maps[t]] == [int(np.ceil(3.5 - 20 * t)), int(np.ceil(2.2 - 20 * t))]


def test_a_failed_probe_at_n_max_proves_nothing():
    """Only a distance solved above tol at N_max says "not reached"; where that solve failed (inf) the
    horizons are stepped up from 1, and the true minimal time is found."""
    from lqempc.loops.horizon import _bisect

    true_d = {N: max(0.0, 1.0 - 0.25 * N) for N in range(31)}  # reached from N = 4 on

    def distance(N):
        return (np.inf, "Maximum_Iterations_Exceeded") if N == 30 else (true_d[N], "Solve_Succeeded")

    r = _bisect(distance, 1.0, 30, 1e-6, {}, {})
    assert r.N == 4
    solved = _bisect(lambda N: (0.5, "Solve_Succeeded"), 1.0, 30, 1e-6, {}, {})
    assert solved.N is None and list(solved.distances) == [30]  # a solved d(N_max) > tol: one probe, None


def test_min_time_does_not_depend_on_the_temperatures_unit():
    """The jacketed CSTR with T in mK (and Q in J/h): from (1 kmol/m³, 350 K) x̄ is reached in as many steps as
    with T in K.  Before, Ipopt ran out of iterations at d(30) in mK, and the search answered "not within 30"."""
    import casadi as ca

    F, V, T0, k0, E, R, dH, rho, Cp = 5.0, 1.0, 300.0, 8.46e6, 5.0e4, 8.314, -1.15e4, 1000.0, 0.231

    def ode(x, u):
        T, Q = x[1] / 1000.0, u[1] / 1000.0
        r = k0 * ca.exp(-E / (R * T)) * x[0] ** 2
        return ca.vertcat(F / V * (u[0] - x[0]) - r,
                          1000.0 * (F / V * (T0 - T) - dH / (rho * Cp) * r + Q / (rho * Cp * V)))

    mk = lq.EconomicOCP.from_ode(ode, lambda x, u: -k0 * ca.exp(-E / (R * x[1] / 1000.0)) * x[0] ** 2, 2, 2, 0.01,
                                 x_bounds=([0.0, None], [None, 420000.0]), u_bounds=([0.5, -5e8], [7.5, 5e8]),
                                 constraints=lambda x, u: -u[1] / 1000.0 - 1000.0 * (x[1] / 1000.0 - 300.0))
    ref = lq.min_time_horizon(lq.models.jacketed_cstr(), np.array([1.0, 350.0]), 30)
    assert ref is not None
    assert lq.min_time_horizon(mk, np.array([1.0, 350000.0]), 30) == ref
