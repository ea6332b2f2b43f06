"""Structure of the optimality conditions: the discrete Euler–Lagrange equations, the paper's equation (9).

The residuals here are computed from an :class:`OCPSolution`'s trajectories
and the model's derivatives only, independently of any solver's internal
ordering or sign convention.
"""

from __future__ import annotations

from typing import Optional

import casadi as ca
import numpy as np

from ..model.problem import EconomicOCP, Scheme, as_scheme

__all__ = ["euler_lagrange_residuals", "max_residual"]


def _derivative_function(prob: EconomicOCP):
    """``(x, u) ↦ f, f_x, f_u, ℓ_x, ℓ_u, g, g_x, g_u``, built once per model (:mod:`lqempc.core.cache`); for a
    composed model, ``f`` and ``ℓ``'s derivatives from its stage evaluator (:mod:`lqempc.model.evaluation`)."""
    from ..core.cache import cached

    if prob.evaluation == "compose":
        return cached(prob, "NCOFunction", lambda: _composed_derivatives(prob), "NCOFunction")
    return cached(prob, "NCOFunction", lambda: _build_derivative_function(prob), "NCOFunction")


def _composed_derivatives(prob: EconomicOCP):
    from ..model.evaluation import stages_of

    st, nx = stages_of(prob), prob.nx
    x, u = ca.SX.sym("x", prob.nx), ca.SX.sym("u", prob.nu)
    g = prob.g(x, u)
    rows = ca.Function("nco_rows", [x, u], [g, ca.jacobian(g, x), ca.jacobian(g, u)])

    def fun(xv, uv):
        d = st.first(np.asarray(xv, float).reshape(1, -1), np.asarray(uv, float).reshape(1, -1))
        gv, gx, gu = rows(xv, uv)
        return (d.F[0], d.J[0][:, :nx], d.J[0][:, nx:], d.G[0][:nx], d.G[0][nx:], gv, gx, gu)

    return fun


def _build_derivative_function(prob: EconomicOCP) -> ca.Function:
    x = ca.SX.sym("x", prob.nx)
    u = ca.SX.sym("u", prob.nu)
    f = prob.f(x, u)
    ell = prob.ell(x, u)
    g = prob.g(x, u)
    return ca.Function("nco", [x, u], [f, ca.jacobian(f, x), ca.jacobian(f, u), ca.gradient(ell, x),
                                       ca.gradient(ell, u), g, ca.jacobian(g, x), ca.jacobian(g, u)])


def euler_lagrange_residuals(prob: EconomicOCP, sol, scheme, x0, *, x_bar=None, lam_bar=None,
                             u_terminal: Optional[np.ndarray] = None) -> dict:
    r"""Residuals of the discrete Euler–Lagrange equations and the rest of the KKT conditions.

    Parameters
    ----------
    prob : EconomicOCP
        The model whose OCP ``sol`` solves (use :func:`lqempc.lq.lq_model` for an LQ-OCP).
    sol : OCPSolution
    scheme : Scheme or str
    x0 : array_like
        The initial state ``x̂`` of the solve.
    x_bar, lam_bar : array_like
        Steady state (scheme i) and ``λ̄`` (scheme iii).

    Returns
    -------
    dict of ndarray
        ``initial`` (``x̂ - x_0``), ``dynamics`` (``f - x_{k+1}``), ``adjoint``
        (``λ_k - f_xᵀλ_{k+1} - ℓ_x - g_xᵀμ_k``), ``stationarity_u``
        (``f_uᵀλ_{k+1} + ℓ_u + g_uᵀμ_k``), ``terminal_adjoint``
        (``λ_N - ∇V_f - g_xᵀμ_N``; in scheme (i) ``λ_N - ν - g_xᵀμ_N``),
        ``terminal_state`` (``x_N - x̄``, scheme i), ``primal_infeasibility``
        (``max(g, 0)``), ``dual_infeasibility`` (``max(-μ, 0)``),
        ``complementarity`` (``μ ∘ g``).

    Notes
    -----
    The paper's eq. (9a)–(9c) with the boundary conditions of eq. (9d), in lqempc's
    multiplier convention (:math:`\lambda_{k+1}` multiplies
    :math:`f(x_k,u_k) - x_{k+1}`), so the control condition pairs
    :math:`f_u` with :math:`\lambda_{k+1}`:

    .. math:: \lambda_k - f_x^\top\lambda_{k+1} - \ell_x - g_x^\top\mu_k = 0, \qquad
              f_u^\top\lambda_{k+1} + \ell_u + g_u^\top\mu_k = 0.

    Rows of :math:`g` belonging to :math:`x_0` are excluded (:math:`x_0` is
    fixed) and at :math:`k = N` the input rows refer to the auxiliary
    :math:`u_N` (zero rows without :math:`h`).

    Examples
    --------
    The KKT conditions of a solution, checked without the solver:

    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> sol = lq.solve_ocp(prob, [0.3, 0.6], 10, "iii", steady_state=ss)
    >>> res = lq.euler_lagrange_residuals(prob, sol, "iii", [0.3, 0.6], x_bar=ss.x, lam_bar=ss.lam)
    >>> sorted(res)[:4]
    ['adjoint', 'complementarity', 'dual_infeasibility', 'dynamics']
    >>> bool(max(np.max(np.abs(r), initial=0.0) for r in res.values()) < 1e-8)
    True
    """
    s = as_scheme(scheme)
    fun = _derivative_function(prob)
    N, nx, nu = sol.u.shape[0], prob.nx, prob.nu
    X, U, lam, mu = sol.x, sol.u, sol.lam, sol.mu
    x0 = np.asarray(x0, float).reshape(-1)
    res = {"initial": x0 - X[0], "dynamics": [], "adjoint": [], "stationarity_u": [],
           "primal_infeasibility": [], "complementarity": []}
    for k in range(N):
        f, fx, fu, lx, lu, g, gx, gu = (np.array(v, float) for v in fun(X[k], U[k]))
        gmask = np.ones(prob.ng, bool)
        if k == 0:
            gmask[: 2 * nx] = False  # x_0 is fixed: its bounds are not constraints
        m = np.where(gmask, mu[k], 0.0)
        res["dynamics"].append(f.reshape(-1) - X[k + 1])
        res["adjoint"].append(lam[k] - fx.T @ lam[k + 1] - lx.reshape(-1) - gx.T @ m)
        res["stationarity_u"].append(fu.T @ lam[k + 1] + lu.reshape(-1) + gu.T @ m)
        gk = np.where(gmask, g.reshape(-1), -np.inf)
        res["primal_infeasibility"].append(np.maximum(gk, 0.0))
        res["complementarity"].append(_complementarity(m, np.where(gmask, g.reshape(-1), -np.inf)))
    uN = sol.u_terminal if sol.u_terminal is not None else (u_terminal if u_terminal is not None else U[-1])
    *_, gN, gxN, guN = (np.array(v, float) for v in fun(X[N], uN))
    gN = gN.reshape(-1)
    mN = mu[N].copy()
    if prob.nh == 0:
        mN[2 * nx: 2 * nx + 2 * nu] = 0.0  # no u_N without h
        gN[2 * nx: 2 * nx + 2 * nu] = -np.inf
    term = lam[N] - gxN.T @ mN
    if s is Scheme.LINEAR_PENALTY:
        term = term - np.asarray(lam_bar, float)
    elif s is Scheme.TERMINAL_EQUALITY:
        term = term - (sol.terminal_multiplier if sol.terminal_multiplier is not None else 0.0)
        res["terminal_state"] = X[N] - np.asarray(x_bar, float)
    res["terminal_adjoint"] = term
    res["primal_infeasibility"].append(np.maximum(gN, 0.0))
    res["complementarity"].append(_complementarity(mN, gN))
    res["dual_infeasibility"] = np.maximum(-mu, 0.0)
    return {k: np.asarray(v, float) for k, v in res.items()}


def _complementarity(mu: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``μ ∘ g`` with rows of infinite bounds (``g = -inf``) counted as 0."""
    out = np.zeros_like(mu)
    fin = np.isfinite(g)
    out[fin] = mu[fin] * g[fin]
    return out


def max_residual(res: dict) -> float:
    """Largest absolute entry over all residual arrays."""
    return max(float(np.max(np.abs(v))) if np.size(v) else 0.0 for v in res.values())
