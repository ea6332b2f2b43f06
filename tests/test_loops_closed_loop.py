import numpy as np
import pytest

import lqempc as lq
from lqempc import ModelError


def test_scheme_iii_converges_to_steady_state(cstr, cstr_ss):
    cl = lq.simulate_closed_loop(cstr, [0.2, 0.3], 3, "iii", 400, steady_state=cstr_ss)
    assert cl.success and cl.stopped_early and cl.steps < 400
    assert cl.x.shape == (cl.steps + 1, 2) and cl.u.shape == (cl.steps, 1)
    assert cl.deviation < 1e-8
    # the loop really follows the model: x_{i+1} = f(x_i, u_i)
    for i in range(cl.steps):
        np.testing.assert_allclose(cl.x[i + 1], np.asarray(cstr.f(cl.x[i], cl.u[i])).ravel(), atol=1e-14)


def test_scheme_ii_settles_off_steady_state(cstr, cstr_ss):
    """Practical stability only: the fixed point differs from x̄ and moves closer with N."""
    a = lq.simulate_closed_loop(cstr, [0.2, 0.3], 2, "ii", 400, steady_state=cstr_ss)
    b = lq.simulate_closed_loop(cstr, [0.2, 0.3], 8, "ii", 400, steady_state=cstr_ss)
    assert a.success and b.success and a.stopped_early and b.stopped_early
    assert a.deviation > b.deviation > 1e-4


def test_scheme_ii_fixed_point_matches_lq_prediction(cstr, cstr_ss):
    """The closed-loop fixed point lies where the LQ receding-horizon feedback puts it,
    Δx̃ = (I - A - BK)^{-1} B k, in direction exactly and in size to about 10 %: the
    open-loop solutions of (ii) leave the neighbourhood of x̄ at the end of the horizon,
    where the LQ approximation is not accurate (compare_lq_nl finds order ≈ 0 for (ii))."""
    from lqempc.lq.qp.solver import lq_feedback

    lqa = lq.linearize(cstr, cstr_ss)
    N = 15
    fb = lq_feedback(lqa, N, "ii")
    cl = lq.simulate_closed_loop(cstr, cstr_ss.x, N, "ii", 600, steady_state=cstr_ss)
    dx = cl.x[-1] - cstr_ss.x
    assert cl.stopped_early
    p = fb.fixed_point
    assert dx @ p / (np.linalg.norm(dx) * np.linalg.norm(p)) > 0.9999
    assert np.linalg.norm(dx) == pytest.approx(np.linalg.norm(p), rel=0.2)


def test_failed_ocp_ends_run(cstr, cstr_ss):
    cl = lq.simulate_closed_loop(cstr, [0.2, 0.2], 8, "i", 50, steady_state=cstr_ss)
    assert not cl.success and cl.failed_step == 0 and cl.steps == 0 and cl.statuses[0]


def test_scheme_i_on_reachable_line(cstr, cstr_ss):
    cl = lq.simulate_closed_loop(cstr, [0.3, 0.7], 6, "i", 300, steady_state=cstr_ss)
    assert cl.success and cl.deviation < 1e-8


def test_sqp_and_ipopt_closed_loops_agree(cstr, cstr_ss):
    a = lq.simulate_closed_loop(cstr, [0.1, 0.9], 20, "iii", 30, steady_state=cstr_ss, method="sqp",
                                fixed_point_tol=None)
    b = lq.simulate_closed_loop(cstr, [0.1, 0.9], 20, "iii", 30, steady_state=cstr_ss, method="ipopt",
                                fixed_point_tol=None)
    assert a.steps == b.steps == 30
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    assert "ipopt" not in a.solvers and set(b.solvers) == {"ipopt"}


@pytest.mark.parametrize("steps, match", [(-1, "steps must be a non-negative integer"),
                                          (2.5, "steps must be a non-negative integer")])
def test_bad_steps(cstr, cstr_ss, steps, match):
    with pytest.raises(ModelError, match=match):
        lq.simulate_closed_loop(cstr, [0.2, 0.3], 3, "iii", steps, steady_state=cstr_ss)


def test_zero_steps(cstr, cstr_ss):
    cl = lq.simulate_closed_loop(cstr, [0.2, 0.3], 3, "iii", 0, steady_state=cstr_ss)
    assert cl.success and cl.steps == 0 and cl.x.shape == (1, 2)
