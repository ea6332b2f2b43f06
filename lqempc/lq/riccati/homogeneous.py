r"""The backward Riccati recursion in homogeneous form: the stage recursion of every Newton step.

With ``x̂ = (δx, 1, (ν))`` the affine terms of a Newton step (gaps,
gradients, the multiplier of ``x_N = x̄``) join the stage matrices, and a
stage of the recursion is

.. math:: M_k = \hat H_k + \hat J_k^\top \hat P_{k+1} \hat J_k, \qquad
          K_k = -M_{uu}^{-1} M_{ux}, \qquad \hat P_k = M_{xx} + M_{ux}^\top K_k,

with the pivot :math:`M_{uu}` tested for positive definiteness (the reduced
Hessian's test).  :func:`backward` runs it on stacked, equal-sized stages
(numpy, or compiled into one CasADi ``mapaccum`` for small stages:
:class:`CompiledBackward`); :func:`backward_list` on stages whose free-input
dimension differs (stages with active rows, :mod:`lqempc.ocp.newton.stage_rows`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...core.buffered import Buffered

__all__ = ["backward", "backward_list", "pivots_pd", "CompiledBackward", "CompiledForward", "COMPILED_MAX", "NOT_PD"]

#: stages with ``dim x̂ + nu`` up to this run the backward recursion compiled (CompiledBackward)
COMPILED_MAX = 8  # measured: compiled wins at 4 and 6 (nx = 2, 4), numpy from 10 on
NOT_PD = "reduced Hessian not positive definite"


def pivots_pd(Quu: np.ndarray) -> bool:
    """Whether every stacked pivot ``Quu (N, nu, nu)`` is positive definite (one Cholesky test per stage)."""
    if Quu.shape[1] == 1:
        return bool(np.all(Quu > 0.0))
    try:
        np.linalg.cholesky(Quu)
    except np.linalg.LinAlgError:
        return False
    return True


def _pivot(Quu: np.ndarray, Qux: np.ndarray):
    """``K = -Quu⁻¹Qux`` after the test ``Quu ≻ 0``; ``None`` when it fails."""
    if Quu.size == 0:
        return np.zeros((0, Qux.shape[1]))
    if Quu.shape[0] == 1:  # one input: the test and the solve are a division
        return Qux / -Quu[0, 0] if Quu[0, 0] > 0.0 else None
    try:
        np.linalg.cholesky(Quu)  # raises unless positive definite
    except np.linalg.LinAlgError:
        return None
    return -np.linalg.solve(Quu, Qux)


def backward_list(Jr, Hr, PN: np.ndarray):
    """``(P̂_0..P̂_N, K̂_0..K̂_{N-1})`` of stages given one by one (any free-input dimension), or why it stops."""
    N = len(Jr)
    m = PN.shape[0]
    Ps, Ks = [None] * (N + 1), [None] * N
    Ps[N] = Pt = PN
    for k in range(N - 1, -1, -1):
        M = Hr[k] + Jr[k].T @ (Pt @ Jr[k])
        K = _pivot(M[m:, m:], M[m:, :m])
        if K is None:
            return NOT_PD
        Pt = M[:m, :m] + M[m:, :m].T @ K
        Ps[k], Ks[k] = 0.5 * (Pt + Pt.T), K
    return Ps, Ks


def backward(Jt: np.ndarray, Ht: np.ndarray, PN: np.ndarray, compiled: "CompiledBackward | None" = None):
    """The recursion on stacked stages ``Jt (N, m, m+nu)``, ``Ht (N, m+nu, m+nu)``: arrays ``(Ps, Ks)`` or why not."""
    if compiled is not None:
        return compiled(Jt, Ht, PN)
    N, m, nu = Jt.shape[0], PN.shape[0], Jt.shape[2] - PN.shape[0]
    Ps, Ks = np.zeros((N + 1, m, m)), np.zeros((N, nu, m))
    Ps[N] = Pt = PN
    for k in range(N - 1, -1, -1):
        M = Ht[k] + Jt[k].T @ (Pt @ Jt[k])
        K = _pivot(M[m:, m:], M[m:, :m])
        if K is None:
            return NOT_PD
        Pt = M[:m, :m] + M[m:, :m].T @ K
        Ps[k], Ks[k] = Pt, K
    return Ps, Ks


class CompiledBackward:
    """The backward recursion as one CasADi function (a ``mapaccum`` of the SX stage).

    For small stages the interpreted loop spends its time in numpy's call
    overhead (about 20 µs a stage at nx = 2); compiled into CasADi's
    virtual machine the recursion costs a few microseconds a stage.  The
    virtual machine's scalar operations grow like ``(m + nu)^3``, so from
    ``m + nu = 10`` on numpy's BLAS products are faster (at 18, scheme (i)
    with nx = 8, the compiled recursion took 8 ms a step at N = 200, and
    ``check_assumptions(N=200)`` 11.6 s against 4.1–4.7 s with numpy).
    """

    @staticmethod
    def applies(m: int, nu: int) -> bool:
        return m + nu <= COMPILED_MAX and nu <= 3  # ca.solve on an SX Q^uu is explicit: small nu only

    def __init__(self, N: int, m: int, nu: int):
        P, J, H = ca.SX.sym("P", m, m), ca.SX.sym("J", m, m + nu), ca.SX.sym("H", m + nu, m + nu)
        M = H + ca.mtimes([J.T, P, J])
        Quu, Qux = M[m:, m:], M[m:, :m]
        K = -ca.solve(Quu, Qux)
        Pn = M[:m, :m] + ca.mtimes(Qux.T, K)
        self._F = Buffered(ca.Function("riccati_stage", [P, J, H], [Pn, K, Quu]).mapaccum("riccati_backward", N),
                           (np.zeros((N, m, m)), np.zeros((N, m, nu)), np.zeros((N, nu, nu))))

    def __call__(self, Jt: np.ndarray, Ht: np.ndarray, PN: np.ndarray):
        # column-major inputs: the blocks of a horzcat are C-ordered (N, cols, rows) arrays
        Pa, Ka, Quu = self._F(PN, Jt[::-1].transpose(0, 2, 1), Ht[::-1])
        if not pivots_pd(Quu):
            return NOT_PD
        Ps = np.concatenate([Pa[::-1], PN[None]])  # P̂ symmetric: its transpose is itself
        return Ps, Ka[::-1].transpose(0, 2, 1)


class CompiledForward:
    """The forward pass of unreduced stages as one CasADi ``mapaccum``, beside :class:`CompiledBackward`.

    ``v_k = K_k x̂_k``, ``x̂_{k+1} = Ĵ_k (x̂_k, v_k)`` and the adjoint part
    ``P̂_k[:n_x] x̂_k``; in numpy each stage is three small products at a few
    microseconds of call overhead each (a quarter of a warm reactor step).
    """

    def __init__(self, N: int, m: int, nu: int, nx: int):
        xh, J, K, P = ca.SX.sym("xh", m), ca.SX.sym("J", m, m + nu), ca.SX.sym("K", nu, m), ca.SX.sym("P", m, m)
        v = ca.mtimes(K, xh)
        nxt = ca.mtimes(J, ca.vertcat(xh, v))
        lam = ca.mtimes(P[:nx, :], xh)
        self._F = Buffered(ca.Function("riccati_forward_stage", [xh, J, K, P], [nxt, v, lam])
                           .mapaccum("riccati_forward", N), (np.zeros((N, m)), np.zeros((N, nu)), np.zeros((N, nx))))
        self.nx = nx

    def __call__(self, xh0: np.ndarray, Jt: np.ndarray, Ks: np.ndarray, Ps: np.ndarray):
        """``(X̂ (N+1, m), V (N, nu), λ (N+1, nx))`` from ``x̂_0`` and the stage data."""
        Xn, V, L = self._F(xh0, Jt.transpose(0, 2, 1), Ks.transpose(0, 2, 1), Ps[:-1].transpose(0, 2, 1))
        Xh = np.vstack([xh0[None], Xn])
        lam = np.vstack([L, (Ps[-1][:self.nx] @ Xh[-1])[None]])
        return Xh, V.copy(), lam
