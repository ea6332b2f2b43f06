r"""A Newton–Riccati iteration with bounds held in the working set, compiled into one CasADi function.

The economic optimum usually sits on a bound, held at every stage of a
closed loop (the evaporator's :math:`X_2 \ge 25`, van de Vusse's heat input).
:mod:`lqempc.ocp.newton.fused` fuses the interior iteration; this module fuses the
iteration for a fixed working set of *bounds* (state bounds from stage 1,
input bounds), where no stage carries rows to the stage before.  A stage's
rows (its own input bounds and the next stage's state bounds through the
linearised dynamics) are held in the saddle-point form of the stage

.. math:: \begin{bmatrix} M_{uu} & F_u^\top \\ F_u & 0 \end{bmatrix}
          \begin{bmatrix} K_k \\ K^\nu_k \end{bmatrix} = -\begin{bmatrix} M_{u\hat x} \\ F_{\hat x} \end{bmatrix},
          \qquad \hat P_k = M_{\hat x\hat x} + M_{\hat x u} K_k + F_{\hat x}^\top K^\nu_k,

so that :math:`\delta u_k = K_k \hat x_k` and the rows' multipliers are
:math:`\nu_k = K^\nu_k \hat x_k`; the reduced Hessian on the face is positive
definite if and only if the saddle matrix has ``nu`` positive and ``r``
negative eigenvalues (its inertia, tested in numpy on the stacked matrices).
The adjoints are :math:`\lambda_k = \hat P_k[:n_x]\hat x_k + G_x^\top\mu_k`
with the multipliers of the state rows at stage ``k``.

A point is accepted only where the stepwise path would accept it: residuals
within ``tol``, every multiplier of the working set above ``-tol_μ`` and none
weakly active, no other row violated, every inertia right.  Anything else is
handed to :class:`lqempc.ocp.newton.method.RiccatiNewton`'s iteration-by-iteration path
at the current point, which decides as before (a working-set change, a row
carried back, a refusal).  So does a stall: on Williams–Otto's badly scaled
rows the explicit solves stalled at a dual residual of 1e-7 (of 1e6 at the
start) where the stepwise path's SVD reaches 1e-9.

Measured (``python analysis/bench.py --section peers``, scheme (iii), N = 20,
the previous release side by side): the evaporator (``X₂ ≥ 25`` held at every
stage) 1.72 → 0.56 ms a step, van de Vusse (its heat input on its bound)
6.17 → 3.65 ms; FATROP 1.64 and 14.1 ms.  The 30 closed-loop inputs of the
evaporator agree with the stepwise path's to 2e-13.
"""

from __future__ import annotations

from typing import Optional

import casadi as ca
import numpy as np

from ...core.buffered import Buffered
from .fused import (FUSED_MAX, _check_stage, _dual_stage, converged_result, existing_rows, flat,
                           residual_norms, row_values, scaled_rows_of, stage_symbols)
from ...model.problem import Scheme

__all__ = ["FusedRows", "rows_start"]

#: largest nu + rows of one stage whose saddle system is solved in SX: CasADi inverts up to 3×3 by minors;
#: larger systems get a QR without pivoting, which met an exact zero pivot and gave NaN (the evaporator with
#: an input bound and a state bound at one stage)
SADDLE_MAX = 3


def _rows_of(nw, W: np.ndarray) -> Optional[list]:
    """Per stage ``k < N``: ``[(kind, i, sign, j), ...]`` (``kind`` "u": an input bound of stage k, "x": a state
    bound of stage k+1; ``i`` and ``sign`` its variable and coefficient in :meth:`RowSet.jacobian`; ``j`` the
    row of ``g``), or None where a row is not a bound or a stage has too many."""
    nx, nu, N = nw.prob.nx, nw.prob.nu, nw.N
    nb = 2 * nx + 2 * nu
    if W[:, nb:].any() or W[0, :2 * nx].any() or W[N, 2 * nx:].any():
        return None
    Gb = _bound_jacobian(nw)
    col = np.argmax(np.abs(Gb), axis=1)

    def row(kind, j):
        return (kind, int(col[j] - (nx if kind == "u" else 0)), float(Gb[j, col[j]]), int(j))

    out = []
    for k in range(N):
        rows = [row("u", j) for j in np.nonzero(W[k, 2 * nx:nb])[0] + 2 * nx]
        rows += [row("x", j) for j in np.nonzero(W[k + 1, :2 * nx])[0]]
        if len(rows) > nu or nu + len(rows) > SADDLE_MAX:
            return None
        out.append(rows)
    return out


def _bound_jacobian(nw) -> np.ndarray:
    """``∂g/∂z`` of the bounds' rows (:meth:`lqempc.ocp.newton.stage_rows.RowSet.jacobian`), ``(2nx + 2nu, nx + nu)``."""
    nb = 2 * nw.prob.nx + 2 * nw.prob.nu
    return nw.rows.jacobian(np.arange(nb), np.zeros((0, nw.prob.nx + nw.prob.nu)))


def _stage_fn(nx: int, nu: int, sig: tuple) -> ca.Function:
    """``(P̂_{k+1}, [A B], ∇ℓ, H, c, g_rows) -> (P̂_k, K, K^ν, S)`` of a stage with the rows ``sig``."""
    m, r = nx + 1, len(sig)
    (P, J, G, H, c), M = stage_symbols(nx, nu)
    gv = ca.SX.sym("g", r)
    Fx, Fu = ca.SX(r, m), ca.SX(r, nu)
    for a, (kind, i, s, _) in enumerate(sig):
        if kind == "u":
            Fx[a, nx], Fu[a, i] = gv[a], s
        else:  # s (A_i δx + B_i δu + c_i) + g = 0
            Fx[a, :nx], Fx[a, nx], Fu[a, :] = s * J[i, :nx], s * c[i] + gv[a], s * J[i, nx:]
    # rows normalised as the stepwise path does (lqempc.ocp.newton.step.stage_constraints: by their largest
    # coefficient in z); the multipliers are scaled back.  Where the inputs' part is then rank-deficient
    # (a row the inputs cannot hold: the stepwise path carries it back) FusedRows.stages_ok declines
    sc = ca.vertcat(*[ca.fmax(ca.fmax(ca.mmax(ca.fabs(Fx[a, :nx])), ca.mmax(ca.fabs(Fu[a, :]))), 1e-300)
                      for a in range(r)]) if r else ca.SX(0, 1)
    Fx, Fu = Fx / ca.repmat(sc, 1, m), Fu / ca.repmat(sc, 1, nu)
    S = ca.vertcat(ca.horzcat(M[m:, m:], Fu.T), ca.horzcat(Fu, ca.SX(r, r)))
    sol = -ca.solve(S, ca.vertcat(M[m:, :m], Fx))
    K, Kn = sol[:nu, :], sol[nu:, :] / ca.repmat(sc, 1, m)
    Fx = Fx * ca.repmat(sc, 1, m)
    Pk = M[:m, :m] + ca.mtimes(M[:m, m:], K) + ca.mtimes(Fx.T, Kn)
    return ca.Function("fused_rows_stage", [P, J, G, H, c, gv], [0.5 * (Pk + Pk.T), K, Kn, S])


class FusedRows:
    """The iteration of :class:`~lqempc.ocp.newton.method.RiccatiNewton` for one working set of bounds, as one function.

    Called with ``(x̂, X, U, λ, μ)`` it returns ``(X⁺, U⁺, λ⁺, μ⁺, S, s₀, s₁)``: the new iterate and
    multipliers, the stages' saddle matrices (flattened), and at both points
    ``(primal, dual, finiteness sum, cost, min μ on the working set, max g off it, max |∇ℓ|)``.
    """

    @staticmethod
    def applies(nw, W: np.ndarray) -> bool:
        p = nw.prob
        return (nw.scheme is not Scheme.TERMINAL_EQUALITY and not p.embedded and p.nx + 1 + p.nu <= FUSED_MAX
                and nw.stages.function is not None and _rows_of(nw, W) is not None)

    def __init__(self, nw, W: np.ndarray):
        prob, N = nw.prob, nw.N
        nx, nu, ng = prob.nx, prob.nu, nw.rows.ng
        self.rows = _rows_of(nw, W)
        self.W = W.copy()
        self._Gb = _bound_jacobian(nw)
        sym = ca.MX.sym
        x0, X, U, L, Mu = sym("x0", nx), sym("X", nx, N + 1), sym("U", nu, N), sym("L", nx, N + 1), sym("Mu", ng, N + 1)
        bounds = nw.stages.bounds
        st = nw.stages.function(X[:, :N], U, L[:, 1:], ca.DM(prob.nh, N))
        s0 = self._tests(nw, x0, X, U, L, Mu, st[0], st[2], st[4], st[5], bounds, J=st[1])
        X1, U1, L1, Mu1, S = self._step(nw, x0, X, U, st, bounds)
        c1, du1, ell1, h1, g1 = _check_stage(prob, with_gradient=True).map(N)(X1[:, :N], U1, X1[:, 1:], L1[:, :N],
                                                                                 L1[:, 1:])
        s1 = self._tests(nw, x0, X1, U1, L1, Mu1, c1 + X1[:, 1:], g1, ell1, h1, bounds, du=du1)
        outs = [ca.densify(o) for o in (X1, U1, L1, Mu1, S, s0, s1)]  # the buffers are dense arrays
        self._sizes = [nu + len(r) for r in self.rows]
        self._groups = self._group_stages()
        self._F = Buffered(ca.Function("fused_rows_newton", [x0, X, U, L, Mu], outs),
                           (np.zeros((N + 1, nx)), np.zeros((N, nu)), np.zeros((N + 1, nx)), np.zeros((N + 1, ng)),
                            np.zeros(sum(n * n for n in self._sizes)), np.zeros(7), np.zeros(7)))

    def _step(self, nw, x0, X, U, st, bounds) -> tuple:
        """Backward over the stages (unrolled: their rows differ), then forward: the new iterate and μ."""
        prob, N = nw.prob, nw.N
        nx, nu, nz, m, ng = prob.nx, prob.nu, prob.nx + prob.nu, prob.nx + 1, nw.rows.ng
        F, J, G, H = st[0], st[1], st[2], st[3]
        fns, g = {}, row_values(X, U, st[5], bounds)
        P = ca.DM(m, m)
        P[:nx, nx] = nw.qN
        P[nx, :nx] = nw.qN.reshape(1, -1)
        Ps, Ks, Kns, Ss = [None] * (N + 1), [None] * N, [None] * N, [None] * N
        Ps[N] = P
        for k in range(N - 1, -1, -1):
            sig = tuple(self.rows[k])
            if sig not in fns:
                fns[sig] = _stage_fn(nx, nu, sig)
            gv = ca.vertcat(*[g[(k if kd == "u" else k + 1) * ng + j] for kd, _, _, j in sig]) if sig else ca.MX(0, 1)
            Ps[k], Ks[k], Kns[k], Ss[k] = fns[sig](Ps[k + 1], J[:, k * nz:(k + 1) * nz], G[:, k], H[:, k * nz:(k + 1) * nz],
                                                   F[:, k] - X[:, k + 1], gv)
        xh = ca.vertcat(x0 - X[:, 0], 1.0)
        dX, dU, lam, cols = [xh[:nx]], [], [], [[ca.MX(1, 1)] * ng for _ in range(N + 1)]
        for k in range(N):
            v, nu_k = ca.mtimes(Ks[k], xh), ca.mtimes(Kns[k], xh)
            for a, (kind, i, s, j) in enumerate(self.rows[k]):
                cols[k if kind == "u" else k + 1][j] = nu_k[a]
            lam.append(ca.mtimes(Ps[k][:nx, :], xh))
            xh = ca.vertcat(ca.mtimes(J[:, k * nz:k * nz + nx], xh[:nx]) + (F[:, k] - X[:, k + 1]) * xh[nx]
                            + ca.mtimes(J[:, k * nz + nx:(k + 1) * nz], v), xh[nx])
            dX.append(xh[:nx])
            dU.append(v)
        lam.append(ca.DM(nw.qN.reshape(-1, 1)))
        Mu1 = ca.horzcat(*[ca.vertcat(*c) for c in cols])
        L1 = ca.horzcat(*lam) + self._row_terms(Mu1)[:nx, :]
        S = ca.vertcat(*[ca.vec(s) for s in Ss])
        return X + ca.horzcat(*dX), U + ca.horzcat(*dU), L1, Mu1, S

    def _tests(self, nw, x0, X, U, L, Mu, Fx, G, ell, h, bounds, J=None, du=None) -> ca.MX:
        """``(primal, dual, finiteness, cost, min μ_W, max g off W, max |∇ℓ|)`` at ``(X, U, λ, μ)``, the residuals,
        multipliers and rows units-free (:func:`lqempc.ocp.newton.fused.residual_norms`)."""
        N, nx, nu = nw.N, nw.prob.nx, nw.prob.nu
        if du is None:
            du = _dual_stage(nx, nu).map(N)(J, G, L[:, 1:], L[:, :N])
        terms = self._row_terms(Mu)
        du = du + terms[:, :N]
        dN = ca.DM(nw.qN.reshape(-1, 1)) - L[:, N] + terms[:nx, N]
        g = scaled_rows_of(nw, row_values(X, U, h, bounds))
        ex = existing_rows(bounds, nx, nu, N, nw.rows.ng)
        iw, io = flat(self.W & ex), flat(~self.W & ex)
        pr, d = residual_norms(nw, x0 - X[:, 0], Fx - X[:, 1:], du, dN)
        if iw:
            pr = ca.fmax(pr, ca.mmax(ca.fabs(g[iw])))
        fin = ca.sum2(ca.sum1(Fx)) + ca.sum2(ca.sum1(du)) + ca.sum2(ca.sum1(L)) + ca.sum2(ell)
        mu_s = ca.vec(Mu * ca.repmat(ca.DM(nw.row_scale.reshape(-1, 1)) / nw.cost_scale, 1, N + 1))
        mu_min = ca.mmin(mu_s[iw]) if iw else ca.MX(np.inf)
        g_max = ca.mmax(g[io]) if io else ca.MX(-np.inf)
        return ca.vertcat(pr, d, fin, ca.sum2(ell), mu_min, g_max, ca.mmax(ca.fabs(G)))

    def _row_terms(self, Mu: ca.MX) -> ca.MX:
        """``G_zᵀμ`` of the bounds at every stage, ``(nz, N+1)`` (``μ`` is zero off the working set)."""
        return ca.mtimes(ca.DM(self._Gb.T), Mu[:self._Gb.shape[0], :])

    def __call__(self, x0, X, U, lam, mu) -> tuple:
        return self._F(x0, X, U, lam, mu)

    def stages_ok(self, S: np.ndarray) -> bool:
        """Every stage's rows are held by its inputs (their normalised ``F_u`` of full row rank, as the
        stepwise path's SVD decides) and its saddle matrix has ``nu`` positive and ``r`` negative eigenvalues
        (one stacked ``svd`` and ``eigvalsh`` per size of stage)."""
        if not np.all(np.isfinite(S)):  # a singular saddle matrix, inverted by minors
            return False
        for n, r, idx in self._groups:
            Sk = S[idx].reshape(-1, n, n)
            if r:
                sv = np.linalg.svd(Sk[:, n - r:, :n - r], compute_uv=False)
                if np.any(sv[:, -1] <= 1e-10 * np.maximum(1.0, sv[:, 0])):
                    return False
            ev = np.linalg.eigvalsh(Sk)
            tol = 1e-12 * np.maximum(1.0, np.abs(ev).max(axis=1))
            if np.any(np.sum(ev > tol[:, None], axis=1) != n - r) or np.any(np.sum(ev < -tol[:, None], axis=1) != r):
                return False
        return True

    def _group_stages(self) -> list:
        """``(n, r, indices into S)`` of the stages with ``n = nu + r`` (their saddle matrices stacked)."""
        offs = np.cumsum([0] + [n * n for n in self._sizes])
        groups = {}
        for k, (n, rows) in enumerate(zip(self._sizes, self.rows)):
            groups.setdefault((n, len(rows)), []).append(np.arange(offs[k], offs[k] + n * n))
        return [(n, r, np.concatenate(ix)) for (n, r), ix in groups.items()]


def rows_start(nw, x0, X, U, lam, mu, uN, W):
    """The first iterations of :meth:`RiccatiNewton.solve` on a working set of bounds, each one fused call.

    Returns the converged :class:`~lqempc.ocp.newton.result.NewtonResult`, ``(X, U, λ, μ, iterations)`` to go on from
    with the iteration-by-iteration path, or None where it must decide from the start.
    """
    fr = nw.fused_rows(W)
    tol, last = nw.tol, np.inf
    for it in range(nw.max_iter):
        try:
            X1, U1, L1, Mu1, S, s0, s1 = fr(x0, X, U, lam, mu)
        except RuntimeError:
            return None if it == 0 else (X, U, lam, mu, it)
        if it == 0:
            if not np.isfinite(s0[2]):
                return None
            if s0[0] <= tol and s0[1] <= tol:
                r = _accept(nw, X, U, lam, mu, W, s0, uN, 0)
                return r if r is not None else (X, U, lam, mu, 0)
        if not fr.stages_ok(S):
            return None if it == 0 else (X, U, lam, mu, it)
        X, U, lam, mu = X1.copy(), U1.copy(), L1.copy(), Mu1.copy()
        if not np.isfinite(s1[2]):
            return X, U, lam, mu, it + 1
        if s1[0] <= tol and s1[1] <= tol:
            r = _accept(nw, X, U, lam, mu, W, s1, uN, it + 1)
            return r if r is not None else (X, U, lam, mu, it + 1)
        res = max(s1[0], s1[1])
        if res > 0.1 * last:  # no longer converging fast: the explicit saddle solves' accuracy is spent
            return X, U, lam, mu, it + 1  # (Williams–Otto: du stalled at 1e-7 of 1e6); the stepwise path ends it
        last = res
    return X, U, lam, mu, nw.max_iter


def _accept(nw, X, U, lam, mu, W, s, uN, its: int):
    """The converged result where the working set stands (multipliers clearly positive, no other row
    violated) and the auxiliary ``u_N`` exists; else None."""
    if not (s[4] > nw.tol_mu and s[5] <= nw.tol_g):  # a weak or negative multiplier, a violated row: the stepwise path
        return None
    return converged_result(nw, X, U, lam, mu, W, float(s[3]), its, uN)
