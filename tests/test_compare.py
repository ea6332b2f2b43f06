import numpy as np
import pytest

import lqempc as lq
from lqempc.compare import fit_order


def test_fit_order_on_known_power():
    r = np.geomspace(1e-1, 1e-3, 6)
    assert fit_order(r, 3 * r ** 2) == pytest.approx(2.0, abs=1e-12)
    assert np.isnan(fit_order(r, np.zeros(6)))


def test_scheme_iii_second_order(cstr, cstr_ss):
    """Assumption 3(iii) for the reactor with V_f = λ̄ᵀx: errors are O(|x̂ - x̄|²)."""
    c = lq.compare_lq_nl(cstr, 10, "iii", steady_state=cstr_ss)
    for k in ("x", "u", "lam"):
        assert c.order[k] == pytest.approx(2.0, abs=0.15), (k, c.order)
        assert np.all(np.diff(c.errors[k]) < 0)
    assert not c.failures


def test_scheme_ii_error_does_not_vanish(cstr, cstr_ss):
    """With λ_N = 0 both solutions leave x̄ even from x̂ = x̄, so the LQ error tends
    to a nonzero constant (order near 0), not to zero."""
    c = lq.compare_lq_nl(cstr, 10, "ii", steady_state=cstr_ss, radii=np.geomspace(1e-2, 1e-3, 3))
    assert c.order["u"] < 0.5 and c.errors["u"][-1] > 1e-2


def test_scheme_i_sampled_where_defined(cstr, cstr_ss):
    """Only the line x_A + x_B = 1 reaches x̄: default directions are projected onto
    (1, -1)/√2, and every remaining sample solves."""
    c = lq.compare_lq_nl(cstr, 10, "i", steady_state=cstr_ss, radii=[1e-2, 1e-3])
    assert not c.failures and c.excluded["subspace_dim"] == 1 and c.excluded["count"] == 6
    np.testing.assert_allclose(np.abs(c.directions), 2 ** -0.5, atol=1e-12)
    assert np.all(np.isfinite(c.errors["x"]))
    # the raw λ error is dominated by the non-unique component along [1, 1], which does not decay
    # like r² (the two solutions pick their multipliers independently): modulo V it does
    assert np.all(c.errors["lam_raw"] > 10 * c.errors["lam"])
    assert c.order["lam"] > 1.8 and c.order["lam_raw"] < 1.5


def test_scheme_i_unreachable_direction_projected(cstr, cstr_ss):
    """Explicit directions are kept when they are reachable; the projection drops
    the part off the line, so (1, 0) becomes (1, -1)/√2 and nothing fails."""
    c = lq.compare_lq_nl(cstr, 10, "i", steady_state=cstr_ss, radii=[1e-2],
                         directions=np.array([[1.0, 1.0]]))
    assert c.excluded["count"] == 1 and len(c.directions) == 2  # only ±(1, -1)/√2 remain


def test_lq_model_errors_vanish(lqex, lqex_ss):
    c = lq.compare_lq_nl(lqex, 6, "ii", steady_state=lqex_ss, radii=[1.0, 0.1])
    assert np.nanmax(c.errors["x"]) < 1e-6 and np.nanmax(c.errors["lam"]) < 1e-5


def test_direction_budget_does_not_grow_with_nx():
    from lqempc.compare import DIRECTION_BUDGET, default_directions

    assert len(default_directions(2)) == 8  # the reactor's directions are unchanged
    for nx in (3, 8, 64):
        D = default_directions(nx)
        assert D.shape == (DIRECTION_BUDGET, nx)
        np.testing.assert_allclose(np.linalg.norm(D, axis=1), 1.0)
        np.testing.assert_array_equal(D, default_directions(nx))  # deterministic
