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


def test_scheme_i_failures_reported(cstr, cstr_ss):
    c = lq.compare_lq_nl(cstr, 10, "i", steady_state=cstr_ss, radii=[1e-2, 1e-3])
    assert c.failures and all(f["status"] for f in c.failures)
    assert np.all(np.isfinite(c.errors["x"]))  # the direction (1, -1)/√2 stays feasible


def test_lq_model_errors_vanish(lqex, lqex_ss):
    c = lq.compare_lq_nl(lqex, 6, "ii", steady_state=lqex_ss, radii=[1.0, 0.1])
    assert np.nanmax(c.errors["x"]) < 1e-6 and np.nanmax(c.errors["lam"]) < 1e-5
