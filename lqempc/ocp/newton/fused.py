r"""One interior Newton–Riccati iteration compiled into one CasADi function.

Where no row of ``g`` is in the working set (the interior case: the paper's
reactor, the reactor chains) a warm-started closed-loop step is one Newton
iteration.  Done call by call (:class:`lqempc.ocp.newton.method.RiccatiNewton`), its
arithmetic takes a fifth of the time: the rest is the overhead of some forty
numpy and CasADi calls around two stage evaluations, the recursion and the
checks.  :class:`FusedIteration` composes them in one CasADi ``MX`` function:

1. the stage data at the iterate (``f``, ``[A B]``, ``∇ℓ``, the Lagrangian
   Hessian), mapped over the stages in reverse order;
2. the KKT residuals there, the rows' largest value and the cost;
3. the backward recursion in homogeneous form (``mapaccum``), with its pivots
   :math:`Q^{uu}_k` returned for the positive-definiteness test;
4. the forward pass, the new iterate and its adjoints;
5. the residuals, the rows' largest value and the cost at the new iterate.

:func:`interior_start` uses it as the first iteration of
:meth:`RiccatiNewton.solve`: a point is accepted only on the same tests as
there (residuals within ``tol``, every pivot positive definite, no row
violated); anything else is handed to the iteration-by-iteration path, which
decides as before.

Measured (``python analysis/bench.py --section peers``, scheme (iii), N = 20,
median step of a warm-started closed loop, the previous release side by
side): the reactor 0.30 → 0.09 ms, the chain at ``nx = 8`` 0.54 → 0.28 ms
(FATROP 0.31 and 0.75 ms).  The function is used where the stage is small
(``nx + 1 + nu <= FUSED_MAX``, ``nu <= 3``: ``ca.solve`` on an SX pivot is
explicit): its scalar virtual machine's ``O((nx + nu)^3)`` operations per
stage grow faster than numpy's BLAS products.  Median step on the chains
(one input), fused against stage by stage: nx = 6 0.17 / 0.35 ms, nx = 8
0.27 / 0.47, nx = 10 0.37 / 0.77, nx = 12 0.54 / 0.53, nx = 14 0.73 / 0.58,
nx = 16 1.19 / 0.57; hence ``nx + 1 + nu <= 12``.
"""

from __future__ import annotations

from typing import Optional

import casadi as ca
import numpy as np

from ...core.buffered import Buffered
from ...model.problem import Scheme
from ...lq.riccati.homogeneous import pivots_pd

__all__ = ["FusedIteration", "interior_start", "FUSED_MAX"]

#: largest ``nx + 1 + nu`` whose iteration is fused (see the module docstring)
FUSED_MAX = 12


def stage_symbols(nx: int, nu: int) -> tuple:
    """``(P̂_{k+1}, [A B], ∇ℓ, H, c)`` of one stage as SX symbols, and its ``M_k = Ĥ_k + Ĵ_kᵀP̂_{k+1}Ĵ_k`` in
    ``x̂ = (δx, 1)`` (the gap ``c`` and the gradient joined to ``[A B]`` and ``H``; structural zeros kept)."""
    m, nz = nx + 1, nx + nu
    P = ca.SX.sym("P", m, m)
    J, G, H, c = ca.SX.sym("J", nx, nz), ca.SX.sym("G", nz), ca.SX.sym("H", nz, nz), ca.SX.sym("c", nx)
    one = ca.SX(1, m + nu)
    one[0, nx] = 1.0
    Jh = ca.vertcat(ca.horzcat(J[:, :nx], c, J[:, nx:]), one)
    Hh = ca.vertcat(ca.horzcat(H[:nx, :nx], G[:nx], H[:nx, nx:]), ca.horzcat(G[:nx].T, ca.SX(1, 1), G[nx:].T),
                    ca.horzcat(H[nx:, :nx], G[nx:], H[nx:, nx:]))
    return (P, J, G, H, c), Hh + ca.mtimes([Jh.T, P, Jh])


def _backward_stage(nx: int, nu: int) -> ca.Function:
    """``(P̂_{k+1}, [A B], ∇ℓ, H, c) -> (P̂_k, K̂_k, Q^uu_k)`` in ``x̂ = (δx, 1)``."""
    m = nx + 1
    (P, J, G, H, c), M = stage_symbols(nx, nu)
    Quu, Qux = M[m:, m:], M[m:, :m]
    K = -Qux / Quu if nu == 1 else -ca.solve(Quu, Qux)
    return ca.Function("fused_backward", [P, J, G, H, c], [M[:m, :m] + ca.mtimes(Qux.T, K), K, Quu])


def _forward_stage(nx: int, nu: int) -> ca.Function:
    """``(x̂_k, [A B], c, K̂_k, P̂_k) -> (x̂_{k+1}, δu_k, λ_k)``."""
    m = nx + 1
    xh, J, c = ca.SX.sym("xh", m), ca.SX.sym("J", nx, nx + nu), ca.SX.sym("c", nx)
    K, P = ca.SX.sym("K", nu, m), ca.SX.sym("P", m, m)
    v = ca.mtimes(K, xh)
    nxt = ca.vertcat(ca.mtimes(J[:, :nx], xh[:nx]) + c * xh[nx] + ca.mtimes(J[:, nx:], v), xh[nx])
    return ca.Function("fused_forward", [xh, J, c, K, P], [nxt, v, ca.mtimes(P[:nx, :], xh)])


def _dual_stage(nx: int, nu: int) -> ca.Function:
    """``([A B], ∇ℓ, λ_{k+1}, λ_k) -> ∇_z L_k = ∇ℓ + [A B]ᵀλ_{k+1} - (λ_k, 0)``."""
    J, G, lk1, lk = ca.SX.sym("J", nx, nx + nu), ca.SX.sym("G", nx + nu), ca.SX.sym("lk1", nx), ca.SX.sym("lk", nx)
    return ca.Function("fused_dual", [J, G, lk1, lk], [G + ca.mtimes(J.T, lk1) - ca.vertcat(lk, ca.SX(nu, 1))])


def _check_stage(prob, with_gradient: bool = False) -> ca.Function:
    """``(x_k, u_k, x_{k+1}, λ_k, λ_{k+1}) -> (gap, ∇_z L_k, ℓ, h[, ∇ℓ])``: what the tests need at a new iterate."""
    nx, nu = prob.nx, prob.nu
    x, u, xn = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("xn", nx)
    lk, lk1 = ca.SX.sym("lk", nx), ca.SX.sym("lk1", nx)
    z = ca.vertcat(x, u)
    fx, ell = prob.f(x, u), prob.ell(x, u)
    du = ca.gradient(ell + ca.dot(lk1, fx), z) - ca.vertcat(lk, ca.SX(nu, 1))
    outs = [fx - xn, du, ell, prob.h(x, u)] + ([ca.gradient(ell, z)] if with_gradient else [])
    return ca.Function("fused_check", [x, u, xn, lk, lk1], outs)


def row_values(X, U, h, bounds) -> ca.MX:
    """Every row of ``g`` at every stage, flattened in the column-major order of ``(ng, N+1)``: the symbolic
    twin of :meth:`lqempc.ocp.newton.stage_rows.RowSet.values` (its rows that do not exist are left out by
    :func:`existing_rows`, not set to ``-inf``)."""
    xlb, xub, ulb, uub = (ca.DM(np.asarray(b, float).reshape(-1, 1)) for b in bounds)
    N = U.shape[1]
    Uf = ca.horzcat(U, ca.MX.zeros(U.shape[0], 1))  # no input rows at N
    hf = ca.horzcat(h, ca.MX.zeros(h.shape[0], 1))  # h at N: the auxiliary u_N's, checked apart
    rep = lambda b: ca.repmat(b, 1, N + 1)
    return ca.vec(ca.vertcat(X - rep(xub), rep(xlb) - X, Uf - rep(uub), rep(ulb) - Uf, hf))


def existing_rows(bounds, nx: int, nu: int, N: int, ng: int) -> np.ndarray:
    """``(N+1, ng)``: the rows the working set could take (finite state bounds from k = 1, finite input bounds
    and ``h`` below k = N), as :meth:`lqempc.ocp.newton.stage_rows.RowSet.values` keeps them."""
    xlb, xub, ulb, uub = (np.asarray(b, float) for b in bounds)
    ex = np.zeros((N + 1, ng), bool)
    ex[1:, :nx], ex[1:, nx:2 * nx] = np.isfinite(xub), np.isfinite(xlb)
    ex[:-1, 2 * nx:2 * nx + nu], ex[:-1, 2 * nx + nu:2 * nx + 2 * nu] = np.isfinite(uub), np.isfinite(ulb)
    ex[:-1, 2 * nx + 2 * nu:] = True
    return ex


def flat(mask: np.ndarray) -> list:
    """Indices of ``mask`` ``(N+1, ng)`` in :func:`row_values`' order."""
    ng = mask.shape[1]
    return [int(k * ng + j) for k, j in zip(*np.nonzero(mask))]


def _rows_max(nw, X, U, h) -> ca.MX:
    """The largest scaled value (over its row's scale) of the rows the working set could take."""
    idx = flat(existing_rows(nw.stages.bounds, nw.prob.nx, nw.prob.nu, nw.N, nw.rows.ng))
    return ca.mmax(scaled_rows_of(nw, row_values(X, U, h, nw.stages.bounds))[idx]) if idx else ca.MX(-np.inf)


def scaled_rows_of(nw, g: ca.MX) -> ca.MX:
    """:func:`row_values`' flat rows over their scales (the row scale of ``(k, j)`` is ``s_j``)."""
    return g / ca.DM(np.tile(nw.row_scale, nw.N + 1).reshape(-1, 1))


def _blocks(n: int, width: int) -> list:
    """Column indices reversing ``n`` blocks of ``width`` columns."""
    return [k * width + j for k in range(n - 1, -1, -1) for j in range(width)]


def _at_iterate(nw, x0, X, U, L) -> tuple:
    """The stage data at the iterate, in reverse stage order (the backward recursion's), and its tests
    ``(primal, dual, finiteness sum, cost, rows' max)``."""
    N, nx, nu, nh = nw.N, nw.prob.nx, nw.prob.nu, nw.prob.nh
    rev, nxt = list(range(N - 1, -1, -1)), list(range(N, 0, -1))
    F, J, G, H, ell, h = nw.stages.function(X[:, rev], U[:, rev], L[:, nxt], ca.DM(nh, N))[:6]
    c = F - X[:, nxt]  # gaps, stages N-1 .. 0
    du = _dual_stage(nx, nu).map(N)(J, G, L[:, nxt], L[:, rev])
    qN = ca.DM(nw.qN.reshape(-1, 1))
    pr, d = residual_norms(nw, x0 - X[:, 0], c, du, qN - L[:, N])
    fin = sum(ca.sum2(ca.sum1(a)) for a in (F, J, G, H, L))
    return (J, G, H, c), ca.vertcat(pr, d, fin, ca.sum2(ell), _rows_max(nw, X, U, h))


def _step(nw, x0, X, U, data) -> tuple:
    """The backward recursion over the reversed stages, then the forward pass: ``(X⁺, U⁺, λ⁺, Q^uu)``."""
    N, nx, nu = nw.N, nw.prob.nx, nw.prob.nu
    m, nz = nx + 1, nx + nu
    J, G, H, c = data
    PN = ca.DM(m, m)
    PN[:nx, nx] = nw.qN
    PN[nx, :nx] = nw.qN.reshape(1, -1)
    Ps, Ks, Quu = _backward_stage(nx, nu).mapaccum("fused_backward_N", N)(PN, J, G, H, c)
    # forward order again: stages 0 .. N-1
    Jf, cf = J[:, _blocks(N, nz)], c[:, list(range(N - 1, -1, -1))]
    Kf, Pf = Ks[:, _blocks(N, m)], Ps[:, _blocks(N, m)]
    xh0 = ca.vertcat(x0 - X[:, 0], 1.0)
    Xn, V, Lam = _forward_stage(nx, nu).mapaccum("fused_forward_N", N)(xh0, Jf, cf, Kf, Pf)
    return X + ca.horzcat(xh0[:nx], Xn[:nx, :]), U + V, ca.horzcat(Lam, ca.DM(nw.qN.reshape(-1, 1))), Quu


def _at_new_point(nw, x0, X1, U1, L1) -> ca.MX:
    """The tests at the new iterate: ``(primal, dual, finiteness sum, cost, rows' max)`` (``λ_N = q_N``)."""
    N = nw.N
    c1, du1, ell1, h1 = _check_stage(nw.prob).map(N)(X1[:, :N], U1, X1[:, 1:], L1[:, :N], L1[:, 1:])
    pr, d = residual_norms(nw, x0 - X1[:, 0], c1, du1, ca.DM.zeros(nw.prob.nx, 1))
    fin = ca.sum2(ca.sum1(c1)) + ca.sum2(ca.sum1(du1)) + ca.sum2(ca.sum1(L1)) + ca.sum2(ell1)
    return ca.vertcat(pr, d, fin, ca.sum2(ell1), _rows_max(nw, X1, U1, h1))


def residual_norms(nw, e0, gaps, du, dN) -> tuple:
    """The primal and dual residual norms of :func:`lqempc.ocp.newton.method.kkt_residuals` in the graph, units-free:
    ``e0`` and the gaps over the states' scales, the stages' ``∇_z L`` and the terminal ``dN`` times the
    variables' scales over the cost scale."""
    sx, sz, c = ca.DM(nw.sx.reshape(-1, 1)), ca.DM(nw.sz.reshape(-1, 1)), nw.cost_scale
    pr = ca.fmax(ca.mmax(ca.fabs(e0 / sx)), ca.mmax(ca.fabs(gaps / ca.repmat(sx, 1, gaps.shape[1]))))
    d = ca.fmax(ca.mmax(ca.fabs(du * ca.repmat(sz / c, 1, du.shape[1]))), ca.mmax(ca.fabs(dN * sx / c)))
    return pr, d


class FusedIteration:
    """The interior Newton iteration of one :class:`~lqempc.ocp.newton.method.RiccatiNewton` as one CasADi function.

    Called with ``(x̂, X, U, λ)`` it returns the new iterate ``(X⁺, U⁺, λ⁺)``,
    the pivots ``Q^uu_k`` and, at both points, the primal and dual residuals,
    a finiteness sum, the cost and the rows' largest value.
    """

    @staticmethod
    def applies(nw) -> bool:
        """Small stages of schemes (ii) and (iii) of a model that is plain SX.  A model that calls an
        integrator (``EconomicOCP.embedded``) keeps the stage-by-stage path: the paper's reactor integrated
        by CVODES took 298 ms a solve fused against 68 ms (scheme (ii), N = 5), its sensitivities
        evaluated through the call node for every output of the fused function."""
        p = nw.prob
        return (nw.scheme is not Scheme.TERMINAL_EQUALITY and p.nu <= 3 and p.nx + 1 + p.nu <= FUSED_MAX
                and not p.embedded and nw.stages.function is not None)

    def __init__(self, nw):
        prob, N = nw.prob, nw.N
        nx, nu = prob.nx, prob.nu
        x0, X, U, L = ca.MX.sym("x0", nx), ca.MX.sym("X", nx, N + 1), ca.MX.sym("U", nu, N), ca.MX.sym("L", nx, N + 1)
        data, s0 = _at_iterate(nw, x0, X, U, L)
        X1, U1, L1, Quu = _step(nw, x0, X, U, data)
        s1 = _at_new_point(nw, x0, X1, U1, L1)
        self._F = Buffered(ca.Function("fused_newton", [x0, X, U, L], [X1, U1, L1, Quu, s0, s1]),
                           (np.zeros((N + 1, nx)), np.zeros((N, nu)), np.zeros((N + 1, nx)), np.zeros((N, nu, nu)),
                            np.zeros(5), np.zeros(5)))

    def __call__(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, lam: np.ndarray) -> tuple:
        """``(X⁺, U⁺, λ⁺, Q^uu, s₀, s₁)``, ``s = (primal, dual, finiteness sum, cost, rows' max)``
        (raises where the model does)."""
        return self._F(x0, X, U, lam)


def interior_start(nw, x0, X, U, lam, uN):
    """The first iterations of :meth:`RiccatiNewton.solve` with an empty working set, each one fused call.

    Returns the converged :class:`~lqempc.ocp.newton.result.NewtonResult`,
    ``(X, U, λ, iterations)`` of the point from which the
    iteration-by-iteration path must go on (a violated row: the working set
    changes; an indefinite pivot or a non-finite value there: it declines as
    it would have; the iteration budget spent), or None where it must decide
    from the start (a failed evaluation, a non-finite value or a violated row
    at the start point).
    """
    tol = nw.tol
    for it in range(nw.max_iter):
        try:
            X1, U1, L1, Quu, s0, s1 = nw.fused(x0, X, U, lam)
        except RuntimeError:
            return None if it == 0 else (X, U, lam, it)
        if it == 0:  # the start point's own tests (later points passed them as s1 already)
            if not np.isfinite(s0[2]):
                return None
            if s0[0] <= tol and s0[1] <= tol:
                return _accept(nw, X, U, lam, s0, uN, 0)
        if not pivots_pd(Quu):
            return None if it == 0 else (X, U, lam, it)
        X, U, lam = X1.copy(), U1.copy(), L1.copy()
        if not np.isfinite(s1[2]):
            return X, U, lam, it + 1
        if s1[0] <= tol and s1[1] <= tol:
            r = _accept(nw, X, U, lam, s1, uN, it + 1)
            return r if r is not None else (X, U, lam, it + 1)
    return X, U, lam, nw.max_iter


def _accept(nw, X, U, lam, s, uN, its: int) -> "Optional[object]":
    """The converged result at a point whose residuals pass, or None where a row is violated (the working
    set must change) or the auxiliary ``u_N`` fails (decided by :func:`lqempc.ocp.newton.method.converged`)."""
    if s[4] > nw.tol_g or np.isnan(s[4]):
        return None
    N, ng = nw.N, nw.rows.ng
    return converged_result(nw, X, U, lam, np.zeros((N + 1, ng)), np.zeros((N + 1, ng), bool), float(s[3]), its, uN)


def converged_result(nw, X, U, lam, mu, W, cost: float, its: int, uN):
    """The :class:`~lqempc.ocp.newton.result.NewtonResult` of a fused start that passed, once the auxiliary ``u_N`` with
    ``h(x_N, u_N) <= 0`` is found (None where it is not: the stepwise path then refuses as before)."""
    from .result import NewtonResult

    uT = None
    if nw.prob.nh:
        uT = nw.stages.terminal_input(X[nw.N], nw.terminal_u(uN), nw.tol)
        if uT is None:
            return None
    X = np.array(X)
    return NewtonResult(True, "converged", X, np.array(U), np.array(lam), cost + float(nw.qN @ X[-1]), its, None,
                        uT, np.maximum(mu, 0.0), np.array(W, bool))
