"""A state met again in a closed loop starts from its own solution (lqempc.ocp.recall)."""

import numpy as np
import pytest

import lqempc as lq
from lqempc.ocp.recall import REVISIT, SolutionRecall


@pytest.fixture(scope="module")
def jacketed():
    prob = lq.models.jacketed_cstr()
    ss = lq.solve_steady_state(prob, n_starts=2)
    sc = lq.linearize(prob, ss).scaling
    x0 = np.clip(ss.x + 0.05 * sc.x * np.where(np.arange(prob.nx) % 2, -1.0, 1.0), prob.x_lb, prob.x_ub)
    return prob, ss, sc, x0


def _loop(prob, solver, x0, steps):
    """A closed loop as a user writes it: shifted warm starts, the model as the plant."""
    x, guess, xs, sols = np.array(x0, float), None, [], []
    for _ in range(steps):
        sol = solver.solve(x, warm_start=guess)
        assert sol.success
        xs.append(x)
        sols.append(sol)
        guess = lq.shift_solution(sol)
        x = np.asarray(prob.f(x, sol.u[0]), float).ravel()
    return np.array(xs), sols


def test_a_revisit_is_relative_to_each_states_scale():
    prob = lq.models.jacketed_cstr()  # C_A in kmol/m³, T in K: scales 3.5 and 90
    memo = SolutionRecall(prob)
    sol = lq.solve_ocp(prob, [2.0, 400.0], 5, "iii")
    memo.add([2.0, 400.0], sol)
    for i in range(prob.nx):
        e = np.eye(prob.nx)[i] * memo.scale[i]
        assert np.array_equal(memo.revisited(np.array([2.0, 400.0]) + 0.5 * REVISIT * e).u, sol.u)
        assert memo.revisited(np.array([2.0, 400.0]) + 2.0 * REVISIT * e) is None
    np.testing.assert_allclose(memo.scale, [3.5, 90.0])


def test_size_and_clear(cstr):
    sol = lq.solve_ocp(cstr, [0.3, 0.6], 5, "iii")
    memo = SolutionRecall(cstr, 2)
    for x in ([0.1, 0.1], [0.2, 0.2], [0.3, 0.3]):
        memo.add(x, sol)
    assert memo.revisited([0.1, 0.1]) is None and memo.revisited([0.3, 0.3]) is not None
    memo.clear()
    assert memo.revisited([0.3, 0.3]) is None
    off = SolutionRecall(cstr, 0)
    off.add([0.3, 0.3], sol)
    assert off.revisited([0.3, 0.3]) is None


@pytest.mark.parametrize("bad", [-1, True, 1.5, "4", 10 ** 30])
def test_recall_option_is_validated(bad):
    with pytest.raises(lq.ModelError, match="recall must be an integer from 0 to 1000"):
        lq.OCPOptions(recall=bad)


def test_a_periodic_closed_loop_starts_from_its_own_solutions(jacketed):
    """The jacketed CSTR's loop (scheme iii, N = 20) settles into a period-2 cycle on T = T_max.  Its shifted
    starts decline there; with the recall every step of the cycle is certified by Newton–Riccati in zero
    iterations, to the inputs of the same loop solved by plain Ipopt."""
    prob, ss, sc, x0 = jacketed
    steps = 12
    xs, sols = _loop(prob, lq.OCPSolver(prob, 20, "iii", steady_state=ss), x0, steps)
    xo, plain = _loop(prob, lq.OCPSolver(prob, 20, "iii", steady_state=ss, options=lq.OCPOptions(recall=0)), x0,
                      steps)
    xr, ref = _loop(prob, lq.OCPSolver(prob, 20, "iii", steady_state=ss, method="ipopt"), x0, steps)
    cycle = [k for k in range(2, steps) if np.max(np.abs(xs[k] - xs[k - 2]) / sc.x) < 1e-12]
    assert len(cycle) >= 5 and cycle == list(range(cycle[0], steps))  # the premise: a period-2 cycle
    for k in cycle:
        assert sols[k].solver == "newton-riccati" and sols[k].iterations == 0
        assert plain[k].solver != "newton-riccati"  # without the recall these steps are not Newton's
    for mine in (sols, plain):  # Ipopt stops ~1e-6 of the range off in the last stages' feed (weakly determined)
        for a, b in zip(mine, ref):
            np.testing.assert_allclose((a.u - b.u) / sc.u, 0, atol=1e-5)
            np.testing.assert_allclose((a.u[0] - b.u[0]) / sc.u, 0, atol=1e-6)
            assert a.cost == pytest.approx(b.cost, rel=1e-8)
    np.testing.assert_allclose((xs - xr) / sc.x, 0, atol=1e-6)


def test_a_cold_solve_forgets(jacketed):
    prob, ss, sc, x0 = jacketed
    solver = lq.OCPSolver(prob, 20, "iii", steady_state=ss)
    xs, sols = _loop(prob, solver, x0, 9)
    assert len(solver.recall.items) == 4
    cold = solver.solve(xs[-2])  # a state of the cycle, solved cold: from the steady state, not recalled
    assert cold.success and len(solver.recall.items) == 1
    assert cold.solver != "newton-riccati" or cold.iterations > 0


def test_the_memory_holds_copies(cstr, cstr_ss):
    """A caller that changes a solution it was given (here: spoils it) does not change what is recalled."""
    solver = lq.OCPSolver(cstr, 15, "iii", steady_state=cstr_ss)
    x = np.array([0.3, 0.5])
    sol = solver.solve(x)
    ref_u, guess = sol.u.copy(), lq.shift_solution(sol)
    for a in (sol.x, sol.u, sol.lam, sol.mu):
        a[...] = np.nan
    again = solver.solve(x, warm_start=guess)
    assert again.success and again.iterations == 0 and again.solver == "newton-riccati"
    np.testing.assert_allclose(again.u, ref_u, atol=1e-12)


def test_a_recalled_start_is_checked(cstr, cstr_ss):
    """A memory that returns another state's solution (forged here) only changes the start: the result is
    the OCP's solution from the true state, as a cold Ipopt solve finds it."""
    solver = lq.OCPSolver(cstr, 15, "iii", steady_state=cstr_ss)
    other = solver.solve([0.6, 0.3])
    x = np.array([0.3, 0.5])
    solver.recall.add(x, other)  # stored under the wrong state
    sol = solver.solve(x, warm_start=lq.shift_solution(other))
    ref = lq.solve_ocp(cstr, x, 15, "iii", steady_state=cstr_ss, method="ipopt")
    assert sol.success and np.allclose(sol.x[0], x)
    np.testing.assert_allclose(sol.u, ref.u, atol=1e-7)
    assert sol.iterations > 0
