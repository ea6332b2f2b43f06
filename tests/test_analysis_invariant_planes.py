"""Invariant hyperplanes of uncontrollable modes: found, proved exactly, declined where they do not hold."""

from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
from mpmath import iv

import lqempc as lq
from lqempc.core import sx_eval
from lqempc.loops.horizon import MinTimeSolver


def _reactor(u_max=20.0, x_bounds=([0.0, 0.0], [1.0, 1.0]), leak=0.0):
    """The paper's reactor (Euler, h = 0.1) with its input range, state box and a non-conserving term."""
    def dynamics(x, u):
        xa, xb = x[0], x[1]
        return [xa + 0.01 * u[0] * (1 - xa) - 0.12 * xa, xb - 0.01 * u[0] * xb + 0.12 * xa + leak * xa * xb * u[0]]

    return lq.EconomicOCP(dynamics, lambda x, u: -2 * u[0] * x[1] + 0.5 * u[0] + 0.1 * (u[0] - 12) ** 2, 2, 1,
                          x_bounds=x_bounds, u_bounds=([0.0], [u_max]), x_names=("x_A", "x_B"))


def test_reactor_plane_is_its_mass_balance(cstr, cstr_ss):
    """s = x_A + x_B obeys s⁺ − 1 = (1 − 0.01u)(s − 1): the plane s = 1 with rate 1 − 0.01u, u ∈ [0, 20]."""
    cert = lq.invariant_planes(cstr, cstr_ss)
    assert len(cert.planes) == 1 and cert.declined == ()
    p = cert.planes[0]
    np.testing.assert_array_equal(p.w, [1.0, 1.0])
    assert p.c == 1.0 and p.label == "x_A + x_B = 1"
    np.testing.assert_allclose(p.rate, (0.8, 1.0), rtol=1e-14)
    assert p.rate[0] <= 0.8 and p.rate[1] >= 1.0          # an enclosure, rounded outwards
    assert p.mode == pytest.approx(1 - 0.01 * 12)           # A's uncontrollable eigenvalue at ū = 12


def test_lower_bound_is_attained_by_full_flow_and_below_every_phase1_distance(cstr, cstr_ss):
    """u = 20 throughout shrinks |s − 1| by exactly 0.8 per step, so |t_N|/2 = 0.8^N |t_0|/2 is the
    closed form of the bound; no admissible trajectory (phase-1, certificates off) gets closer to x̄."""
    cert = lq.invariant_planes(cstr, cstr_ss)
    S = MinTimeSolver(cstr, steady_state=cstr_ss, options=lq.MinTimeOptions(certify=False))
    rng = np.random.default_rng(3)
    for x0 in rng.uniform(0, 1, (6, 2)):
        t0 = abs(x0.sum() - 1)
        for N in (1, 4, 9):
            b = cert.lower_bound(x0, N, cstr_ss.x)
            assert b == pytest.approx(0.8 ** N * t0 / 2, rel=1e-12, abs=1e-15)
            assert b <= S.distance(x0, N)[0] * (1 + 1e-9) + 1e-13
    x = np.array([0.2, 0.2])
    for _ in range(7):
        x = np.asarray(cstr.f(x, [20.0])).ravel()
    assert abs(x.sum() - 1) == pytest.approx(0.6 * 0.8 ** 7, rel=1e-12)


def test_min_times_equal_with_and_without_the_certificate_in_fewer_solves(cstr, cstr_ss):
    tols = (1e-6, 1e-4, 1e-2)
    on = MinTimeSolver(cstr, steady_state=cstr_ss)
    off = MinTimeSolver(cstr, steady_state=cstr_ss, options=lq.MinTimeOptions(certify=False))
    solves = {True: 0, False: 0}
    for x0 in lq.grid_states(cstr, 6):
        a, b = on.min_times(x0, 20, tols), off.min_times(x0, 20, tols)
        assert [r.N for r in a] == [r.N for r in b]
        solves[True] += len(a[-1].distances) if a[-1].N != 0 else 0
        solves[False] += len(b[-1].distances) if b[-1].N != 0 else 0
        for r in a:
            if r.N is not None and r.N > 0:   # the answer is never below what the certificate excluded
                assert r.N >= r.excluded_below
    assert solves[True] < 0.7 * solves[False]
    r = on.min_time([0.2, 0.2], 20, 1e-6)
    assert r.N is None and r.excluded_below == 21 and r.distances == {}   # proved without a solve


def test_a_plane_kept_only_to_first_order_is_declined():
    """x₂⁺ = x₂/2 + (x₁ − 1)²: e₂ is uncontrollable at x̄ = (1, 0), yet x₁ ≠ 1 moves x₂ off x₂ = 0."""
    prob = lq.EconomicOCP(lambda x, u: [x[0] + u[0], 0.5 * x[1] + (x[0] - 1) ** 2],
                          lambda x, u: (x[0] - 1) ** 2 + x[1] ** 2 + u[0] ** 2, 2, 1,
                          x_bounds=([-3, -3], [3, 3]), u_bounds=([-1], [1]))
    ss = lq.solve_steady_state(prob)
    cert = lq.invariant_planes(prob, ss)
    assert cert.planes == () and len(cert.declined) == 1 and "only to first order" in cert.declined[0]


def test_a_term_below_rounding_is_caught_by_the_exact_identity_test():
    """A 1e-13·x_A·x_B·u leak breaks s = 1 by less than floating-point sampling could see."""
    prob = _reactor(leak=1e-13)
    cert = lq.invariant_planes(prob, lq.solve_steady_state(prob))
    assert cert.planes == () and "does not keep" in cert.declined[0]


def test_a_rate_through_zero_is_declined_and_the_line_is_then_reached():
    """With u ≤ 150, u = 100 puts any state on s = 1 in one step: the certificate must not hold."""
    prob = _reactor(u_max=150.0)
    ss = lq.solve_steady_state(prob)
    cert = lq.invariant_planes(prob, ss)
    assert cert.planes == () and "changes sign" in cert.declined[0], cert.declined
    assert lq.min_time_horizon(prob, [0.3, 0.6], 10, steady_state=ss) is not None


def test_an_unbounded_box_is_declined():
    prob = _reactor(x_bounds=([0.0, -np.inf], [1.0, np.inf]))
    cert = lq.invariant_planes(prob, lq.solve_steady_state(prob))
    assert cert.planes == () and "unbounded" in cert.declined[0]


def test_a_chain_certifies_its_first_tank():
    prob = lq.models.cstr_chain(3)
    cert = lq.invariant_planes(prob, lq.solve_steady_state(prob))
    assert [p.label for p in cert.planes] == ["x_A0 + x_B0 = 1"]


def test_exact_evaluation_equals_casadi_on_a_rational_function():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    F = ca.Function("F", [x, u], [ca.vertcat(x[0] * u + 3.5, (x[1] - 2) / (x[0] + u), x[0] ** 3, 1 / x[1],
                                             x[0] ** -2, 2 * x[1] - x[0])])
    rng = np.random.default_rng(0)
    for _ in range(5):
        pt = [Fraction(int(v), 7) for v in rng.integers(1, 50, 3)]
        got = sx_eval.exact(F, [pt[:2], pt[2:]])[0]
        assert all(isinstance(g, Fraction) for g in got)
        np.testing.assert_allclose([float(g) for g in got], np.asarray(F([float(p) for p in pt[:2]], float(pt[2]))).ravel(), rtol=1e-14)
    G = ca.Function("G", [x, u], [ca.exp(x[0])])
    with pytest.raises(sx_eval.Unsupported):
        sx_eval.exact(G, [[Fraction(1), Fraction(1)], [Fraction(1)]])


def test_interval_evaluation_encloses_samples():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    e = ca.vertcat(ca.exp(x[0]) * u - x[1] ** 2, ca.sqrt(x[1]) / (1 + x[0] ** 2), ca.log(x[1]) * x[0])
    F = ca.Function("F", [x, u], [e])
    lo, hi = np.array([-1.0, 0.5, -2.0]), np.array([2.0, 4.0, 3.0])
    enc = sx_eval.interval(F, [[iv.mpf([lo[0], hi[0]]), iv.mpf([lo[1], hi[1]])], [iv.mpf([lo[2], hi[2]])]])[0]
    P = np.random.default_rng(1).uniform(lo, hi, (2000, 3))
    vals = np.asarray(F(P[:, :2].T, P[:, 2:].T))
    for k, I in enumerate(enc):
        assert float(I.a) <= vals[k].min() and vals[k].max() <= float(I.b)
    with pytest.raises(sx_eval.Unsupported):    # a denominator through 0
        sx_eval.interval(ca.Function("D", [x, u], [1 / x[0]]), [[iv.mpf([-1, 1]), iv.mpf(1)], [iv.mpf(0)]])


def test_certify_is_part_of_the_solvers_cache_key(cstr, cstr_ss):
    a = lq.loops.horizon.min_time_solver(cstr, steady_state=cstr_ss)
    b = lq.loops.horizon.min_time_solver(cstr, steady_state=cstr_ss, options=lq.MinTimeOptions(certify=False))
    assert a is not b and a.certificate.planes and not b.certificate.planes
    with pytest.raises(lq.ModelError):
        lq.MinTimeOptions(certify="yes")


def _sir(apart: bool):
    """SIR with births and deaths (μ) and vaccination u (Hethcote 2000), Euler h = 0.5: N = S + I + R obeys
    N⁺ − 1 = (1 − hμ)(N − 1).  ``apart``: ``−γI − μI``; else the textbook ``−(γ + μ)I``, which in doubles
    (0.1 + 0.02 ≠ 0.12) no longer cancels against ``+γI`` and ``−μI`` exactly."""
    beta, gamma, mu, h = 0.3, 0.1, 0.02, 0.5

    def f(x, u):
        S, I, R = x[0], x[1], x[2]
        dI = beta * S * I - gamma * I - mu * I if apart else beta * S * I - (gamma + mu) * I
        d = [mu - beta * S * I - mu * S - u[0] * S, dI, gamma * I - mu * R + u[0] * S]
        return [x[i] + h * d[i] for i in range(3)]

    return lq.EconomicOCP(f, lambda x, u: 10 * x[1] + u[0] ** 2 + 0.5 * u[0], 3, 1, x_bounds=([0] * 3, [1.5] * 3),
                          u_bounds=([0], [0.5]), x_names=("S", "I", "R"))


def test_sir_population_plane_has_its_exact_rate_and_rounding_is_named():
    """Mass moves between S, I and R (±βSI, ±γI, ±uS): summed first, the rate is the constant 1 − hμ = 0.99,
    not an enclosure that counts each transfer twice.  Written the textbook way, the doubles break the identity
    and the decline says so."""
    prob = _sir(apart=True)
    cert = lq.invariant_planes(prob, lq.solve_steady_state(prob))
    pop = [p for p in cert.planes if p.label == "S + I + R = 1"]
    assert len(pop) == 1
    np.testing.assert_allclose(pop[0].rate, (0.99, 0.99), rtol=1e-14)
    prob = _sir(apart=False)
    cert = lq.invariant_planes(prob, lq.solve_steady_state(prob))
    assert not any(p.label.startswith("S + I + R") for p in cert.planes)
    assert any("rounding of its constants" in d for d in cert.declined)


def test_the_level_is_the_feed_as_the_double_it_is():
    """x_A + x_B relaxes to the feed 0.1 exactly in the model's doubles (0.1 is not 1/10 in binary)."""
    def dynamics(x, u):
        return [x[0] + 0.01 * u[0] * (0.1 - x[0]) - 0.12 * x[0], x[1] - 0.01 * u[0] * x[1] + 0.12 * x[0]]

    prob = lq.EconomicOCP(dynamics, lambda x, u: -2 * u[0] * x[1] + 0.5 * u[0] + 0.1 * (u[0] - 12) ** 2, 2, 1,
                          x_bounds=([0.0, 0.0], [1.0, 1.0]), u_bounds=([0.0], [20.0]), x_names=("x_A", "x_B"))
    ss = lq.solve_steady_state(prob)
    p, = lq.invariant_planes(prob, ss).planes
    assert p.c == 0.1 and p.c_exact == Fraction(0.1) and p.label == "x_A + x_B = 0.1"
    assert p.lower_bound([0.5, 0.2], 3, ss.x) == pytest.approx(0.8 ** 3 * 0.6 / 2, rel=1e-12)


def test_a_second_order_reaction_keeps_its_weighted_balance():
    """2A → B (rate k x_A²) with a pure-A feed: x_A/2 + x_B relaxes to 1/2 at the rate 1 − 0.01u for every k;
    the reaction's ∓2kx_A², ±kx_A² cancel in the rate before it is enclosed."""
    for k in (0.5, 20.0):
        def dynamics(x, u, k=k):
            r = k * x[0] ** 2
            return [x[0] + 0.1 * (0.1 * u[0] * (1 - x[0]) - 2 * r), x[1] + 0.1 * (-0.1 * u[0] * x[1] + r)]

        prob = lq.EconomicOCP(dynamics, lambda x, u: -2 * u[0] * x[1] + 0.5 * u[0] + 0.1 * (u[0] - 12) ** 2, 2, 1,
                              x_bounds=([0.0, 0.0], [1.0, 0.5]), u_bounds=([0.0], [20.0]), x_names=("a", "b"))
        p, = lq.invariant_planes(prob, lq.solve_steady_state(prob)).planes
        assert p.label == "1/2·a + b = 1/2"
        np.testing.assert_allclose(p.rate, (0.8, 1.0), rtol=1e-12)


def test_a_model_that_fails_where_the_proof_evaluates_it_declines(cstr, cstr_ss, monkeypatch):
    """A model evaluated outside its domain (CasADi raises) at one of the proof's points: a decline with the
    error's name, and the phase-1 problems decide."""
    import lqempc.analysis.plane_proofs as pp

    def failing(F, inputs):
        raise RuntimeError("Error in Function::call for 'f': evaluation failed")

    monkeypatch.setattr(pp, "exact", failing)
    cert = lq.invariant_planes(cstr, cstr_ss)   # must not raise
    assert cert.planes == () and "RuntimeError" in cert.declined[0]
    S = MinTimeSolver(cstr, steady_state=cstr_ss)
    r = S.min_time([0.3, 0.7], 10, 1e-6)
    assert r.N is not None and r.excluded_below == 0
