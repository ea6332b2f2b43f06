"""The parts of :class:`lqempc.LQOCPSolver`'s QP: Hessian, equalities and linear term in the OCP's layout,
the critical-cone check, and the solution of the unrotated LQ-OCP recovered from the QP's."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..convexify import stage_hessians
from ..convexity import equality_qp_data, repeated_block_diag
from ...model.layout import OCPLayout
from ..approximation import LQApproximation
from ...core.multipliers import unrotate_adjoints
from ...model.problem import Scheme
from ..riccati.affine import lq_cost
from ...model.solution import OCPSolution

__all__ = ["qp_hessian", "qp_equalities", "qp_linear_term", "cone_violation", "lq_solution"]


def qp_hessian(lqa: LQApproximation, N: int, scheme: Scheme, cv, L: OCPLayout, Eq: "sp.spmatrix") -> "sp.csr_matrix":
    """QP Hessian in the layout ``[X; U; (u_N)]`` for the convexification ``cv``."""
    te = scheme is Scheme.TERMINAL_EQUALITY
    PN, _ = lqa.terminal_cost(scheme)
    W0, Ws = stage_hessians(lqa, cv.P, cv.f, cv.rho0, cv.active_rows)
    HN = PN + (0 * cv.P if te else cv.P)  # x_N = x̄ is fixed in (i): the constant term is dropped
    blocks = [W0] + [Ws] * (N - 1) + [HN] + ([np.zeros((L.nu, L.nu))] if L.aux else [])
    Hs = repeated_block_diag(blocks)
    perm = L.stage_permutation()
    Pm = sp.csr_matrix((np.ones(L.nw), (perm, np.arange(L.nw))), shape=(L.nw, L.nw))
    H = Pm @ Hs @ Pm.T
    if cv.rho:
        H = H + cv.rho * (Eq.T @ Eq)
    return H.tocsr()


def qp_equalities(lqa: LQApproximation, N: int, scheme: Scheme, L: OCPLayout) -> "sp.csr_matrix":
    """Rows ``Δx_0``, ``AΔx_k + BΔu_k - Δx_{k+1}`` (and ``Δx_N`` in scheme (i)) over the layout."""
    _, E = equality_qp_data(lqa, N, scheme)
    return sp.hstack([E, sp.csr_matrix((E.shape[0], L.nw - E.shape[1]))]).tocsr()


def qp_linear_term(lqa: LQApproximation, N: int, scheme: Scheme, L: OCPLayout) -> np.ndarray:
    """The gradient ``(q, …, q, p_N; r, …, r; 0)`` of the LQ-OCP's cost in the layout."""
    _, pN = lqa.terminal_cost(scheme)
    c = np.zeros(L.nw)
    c[:N * L.nx] = np.tile(lqa.q, N)
    c[L.nX:L.nX + L.nU] = np.tile(lqa.r, N)
    c[N * L.nx:L.nX] += pN
    return c


def cone_violation(lqa: LQApproximation, L: OCPLayout, active_rows, y: np.ndarray) -> float:
    """Largest ``|Ĉ Δz_k|`` over the stages where the critical-cone term acts."""
    act = np.asarray(active_rows, int)
    Ch = np.hstack([lqa.C, lqa.D])[act]
    X, U, _ = L.unpack(y)
    R = np.hstack([X[:L.N], U]) @ Ch.T
    R[0, act < 2 * L.nx] = 0.0  # no state-bound rows at k = 0
    return float(np.abs(R).max()) if R.size else 0.0


def lq_solution(qp, y, mult, ok, status, msg, dt, it) -> OCPSolution:
    """The LQ-OCP's primal-dual solution in absolute coordinates from the QP's ``y`` and multipliers.

    Notes
    -----
    Both QP solvers use the Lagrangian ``+ multᵀ(A y - b)``.  The adjoints of
    the rotated QP map back by :math:`\\lambda_k = \\tilde\\lambda_k - P\\Delta x_k`
    (:mod:`lqempc.lq.qp.solver`), and the cost is that of the unrotated LQ-OCP.
    """
    lqa, N, P, L = qp.lqa, qp.N, qp.convexification.P, qp.layout
    nx = L.nx
    dX, dU, duN = L.unpack(y)
    lam_t = np.vstack([-mult[:nx], mult[nx:nx + N * nx].reshape(N, nx)])
    lam = unrotate_adjoints(lam_t, dX, P)
    mu = np.zeros((N + 1, lqa.C.shape[0]))
    mu[qp.row_map] = np.maximum(mult[qp.n_equalities:], 0.0)
    nu_t = mult[nx + N * nx:qp.n_equalities].copy() if L.terminal_equality else None
    cost = lq_cost(*qp.cost_data, dX, dU)
    return OCPSolution(
        x=dX + lqa.x_bar, u=dU + lqa.u_bar, lam=lam, mu=mu, cost=cost, success=ok,
        status=status, message=msg, solver=qp.solver, solve_time=dt, scheme=qp.scheme,
        terminal_multiplier=nu_t, u_terminal=None if duN is None else duN + lqa.u_bar, iterations=it,
    )
