import numpy as np
import pytest

import lqempc as lq
from lqempc.models.examples import LQ_EXAMPLE_DATA


def _fd(fun, z, eps=1e-6):
    """Central finite-difference Jacobian of fun at z."""
    z = np.asarray(z, float)
    f0 = np.atleast_1d(fun(z))
    J = np.zeros((f0.size, z.size))
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = eps
        J[:, i] = (np.atleast_1d(fun(z + e)) - np.atleast_1d(fun(z - e))) / (2 * eps)
    return J


def test_linearize_against_finite_differences(cstr, cstr_ss):
    lqa = lq.linearize(cstr, cstr_ss)
    nx = cstr.nx
    zb = np.concatenate([cstr_ss.x, cstr_ss.u])
    f = lambda z: np.array(cstr.f(z[:nx], z[nx:])).ravel()
    ell = lambda z: float(cstr.ell(z[:nx], z[nx:]))
    J = _fd(f, zb)
    np.testing.assert_allclose(lqa.A, J[:, :nx], atol=1e-8)
    np.testing.assert_allclose(lqa.B, J[:, nx:], atol=1e-8)
    grad = _fd(ell, zb).ravel()
    np.testing.assert_allclose(lqa.w, grad, atol=1e-6)
    lam = cstr_ss.lam
    Lgrad = lambda z: _fd(lambda y: ell(y) + lam @ (f(y) - y[:nx]), z, 1e-5).ravel()
    H = _fd(Lgrad, zb, 1e-4)
    np.testing.assert_allclose(lqa.W, 0.5 * (H + H.T), atol=1e-5)
    # the hand-derived values for the reactor: S = [1, 0], Q = 0, R = 0.2
    np.testing.assert_allclose(lqa.W, [[0, 0, 1], [0, 0, 0], [1, 0, 0.2]], atol=1e-12)
    assert np.linalg.eigvalsh(lqa.W).min() < -0.9  # indefinite (DESIGN)
    # bounds as linear constraints: C Δx + D Δu + g(z̄) <= 0
    np.testing.assert_allclose(lqa.C[:2], np.eye(2))
    np.testing.assert_allclose(lqa.g_bar[:2], cstr_ss.x - 1.0)


def test_linearize_lq_example_is_exact(lqex, lqex_ss):
    lqa = lq.linearize(lqex, lqex_ss)
    d = LQ_EXAMPLE_DATA
    np.testing.assert_allclose(lqa.A, d["A"], atol=1e-14)
    np.testing.assert_allclose(lqa.B, d["B"], atol=1e-14)
    np.testing.assert_allclose(lqa.W, d["H"], atol=1e-14)
    zb = np.concatenate([lqex_ss.x, lqex_ss.u])
    np.testing.assert_allclose(lqa.w, d["H"] @ zb + d["h"], atol=1e-12)


def test_linearize_with_constraints_hessian():
    """h = x² - 1 contributes μ̄ ∇²h to W when it is active."""
    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: -x[0] + u[0] ** 2, 1, 1,
                          constraints=lambda x, u: x[0] ** 2 - 1)
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    # x = 2u; min -2u + u² s.t. 4u² <= 1 -> u = 0.5 (active), x = 1
    np.testing.assert_allclose([ss.x[0], ss.u[0]], [1.0, 0.5], atol=1e-6)
    mu_h = ss.mu[-1]
    assert mu_h > 0.1
    np.testing.assert_allclose(lqa.W, [[2 * mu_h, 0], [0, 2.0]], atol=1e-6)


def test_linearize_refuses_failed_steady_state(cstr, cstr_ss):
    import dataclasses

    bad = dataclasses.replace(cstr_ss, success=False, status="Infeasible")
    with pytest.raises(lq.ModelError, match="failed steady-state"):
        lq.linearize(cstr, bad)
