"""Initial states of scheme (i) on its reachable set: x̄ plus the controllable subspace, projected.

Scheme (i) needs ``x_N = x̄``.  Where ``(A, B)`` is not controllable (a
conservation law, like the paper's reactor where ``x_A + x_B = 1`` is
invariant), ``x̄`` is reachable in ``N`` steps only from a lower-dimensional
set, and points sampled over the state box miss it almost surely.  The
sampler here draws points in ``x̄ + span Z`` (``Z`` the first-order
reachable subspace, in scaled coordinates) and projects each onto the
``N``-step reachable set with a small NLP.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import casadi as ca
import numpy as np

from ..core.cache import cached, make_key
from ..exceptions import ModelError
from ..noise import quiet
from ..model.problem import EconomicOCP, Scheme, check_horizon
from ..core.results import Result
from ..steady.sop import SteadyState, default_steady_state

__all__ = ["ReachableSample", "reachable_states", "reachable_basis"]


@dataclass(frozen=True)
class ReachableSample(Result):
    """States from which ``x_N = x̄`` is reachable in ``N`` steps, and how they were found.

    Attributes
    ----------
    states : ndarray, shape (k, nx)
        The projected states (those whose projection succeeded).
    sampled : int
        Points drawn.
    subspace_dim : int
        Dimension of the first-order reachable subspace ``Z``.
    N : int
    moved : ndarray, shape (k,)
        Scaled distance ``max_i |x_proj,i − x_lin,i| / s_i`` from each point on
        ``x̄ + span Z`` to its projection (the nonlinear correction).
    note : str
        One sentence for a report.

    Examples
    --------
    >>> import lqempc as lq
    >>> rs = lq.reachable_states(lq.models.cstr(), 4, 10)
    >>> rs.sampled, rs.kept, rs.states.shape
    (4, 4, (4, 2))
    >>> print(rs.note)
    x̄ + the 1-dimensional reachable subspace, 4 of 4 points projected onto the 10-step reachable set
    """

    states: np.ndarray
    sampled: int
    subspace_dim: int
    N: int
    moved: np.ndarray
    note: str = ""

    @property
    def kept(self) -> int:
        return int(len(self.states))


def reachable_basis(prob: EconomicOCP, lqa, N: int) -> np.ndarray:
    r"""Orthonormal basis, in scaled coordinates, of the states from which the LQ-OCP of scheme (i) reaches x̄.

    The Riccati recursion's reachability subspace (:meth:`lqempc.lq.riccati.RiccatiResult.reachable_basis`)
    decides ranks at round-off; where the model's Jacobians are less accurate (an adaptive integrator inside
    the dynamics), it is intersected with the controllable subspace decided at their accuracy, the test of the
    check ``controllable``, so that the two never disagree.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lq.reachable_basis(prob, lq.linearize(prob, lq.solve_steady_state(prob)), 10).shape
    (2, 1)
    """
    from ..analysis.checks import rank_tolerance
    from ..lq.riccati import recursion_for
    from ..core.systems import controllability_staircase

    lqs = lqa.scaled()
    Z = recursion_for(lqs, N, Scheme.TERMINAL_EQUALITY).reachable_basis()
    st = controllability_staircase(lqs.A, lqs.B, rank_tolerance(prob))
    if st["dim"] >= Z.shape[1]:
        return Z
    C = st["basis"]
    U, cos, _ = np.linalg.svd(C.T @ Z, full_matrices=False)  # principal angles between the two subspaces
    return C @ U[:, :int((cos > 1.0 - 1e-6).sum())]


def reachable_states(prob: EconomicOCP, n: int, N: int, *, steady_state: Optional[SteadyState] = None,
                     seed: int = 0, lb=None, ub=None, tol: float = 1e-9) -> ReachableSample:
    r"""``n`` initial states on the ``N``-step reachable set of ``x̄``.

    Parameters
    ----------
    prob : EconomicOCP
    n : int
        Points to draw (scrambled Sobol).
    N : int
        Steps allowed to reach ``x̄``.
    steady_state : SteadyState, optional
    seed : int
    lb, ub : array_like, optional
        The state box (default: :meth:`EconomicOCP.finite_box`).
    tol : float
        ``|x_N − x̄|∞`` allowed in the projection.

    Returns
    -------
    ReachableSample

    Notes
    -----
    With :math:`Z` an orthonormal basis of :math:`\{\Delta\hat x : D_0\Delta\hat x = 0\}`
    (the initial states from which the LQ-OCP of scheme (i) is feasible, in
    scaled coordinates :math:`\Delta\hat x = S^{-1}(\hat x - \bar x)`), each Sobol
    point :math:`p` of the box becomes :math:`p_Z = \bar x + S Z Z^\top S^{-1}(p - \bar x)`,
    clipped to the box, and then

    .. math:: \min_{x_0, u}\; \|S^{-1}(x_0 - p_Z)\|^2 \quad\text{s.t.}\quad
        x_{k+1} = f(x_k, u_k),\; h(x_k, u_k) \le 0,\; |x_N - \bar x| \le \mathrm{tol},\;
        x_0 \in \text{box},

    whose solution :math:`x_0` is kept when Ipopt succeeds.

    Examples
    --------
    The paper's reactor conserves ``x_A + x_B = 1`` near x̄: every projected
    state lies on that line.

    >>> import numpy as np
    >>> import lqempc as lq
    >>> rs = lq.reachable_states(lq.models.cstr(), 6, 10)
    >>> rs.subspace_dim, rs.kept
    (1, 6)
    >>> bool(np.allclose(rs.states.sum(axis=1), 1.0, atol=1e-6))
    True
    """
    from ..lq.approximation import linearize
    from .sweep import sobol_states

    N = check_horizon(N)
    if int(n) < 1:
        raise ModelError(f"n must be a positive integer, got {n!r}")
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    lqa = linearize(prob, ss)
    s = lqa.scaling.x
    Z = reachable_basis(prob, lqa, N)
    blo, bhi = prob.finite_box()
    lo = np.asarray(blo[:prob.nx] if lb is None else lb, float)
    hi = np.asarray(bhi[:prob.nx] if ub is None else ub, float)
    P = sobol_states(prob, int(n), seed=seed, lb=lo, ub=hi)
    P = np.clip(ss.x + ((P - ss.x) / s) @ Z @ Z.T * s, lo, hi)
    if prob.evaluation == "compose":
        # the projection NLP is written in SX over the whole horizon, which a composed model exists to avoid
        # (82 states: minutes to build): its points stay on the linear reachable subspace, and the min-time
        # problems decide which of them reach x̄
        note = (f"x̄ + the {Z.shape[1]}-dimensional reachable subspace, {len(P)} points on it (a composed model: "
                f"not projected onto the {N}-step reachable set of the nonlinear model)")
        return ReachableSample(states=P.reshape(-1, prob.nx), sampled=len(P), subspace_dim=Z.shape[1], N=N,
                               moved=np.zeros(len(P)), note=note)
    S, lbx, ubx, lbg, ubg = cached(prob, make_key("ReachProjection", N=N, steady_state=ss, extra=(lo, hi, tol)),
                                   lambda: _projection_nlp(prob, ss, N, lo, hi, s, tol), "ReachProjection")
    kept, moved = [], []
    for p in P:
        x0 = _project(S, lbx, ubx, lbg, ubg, p, ss, N)
        if x0 is not None:  # Ipopt ends up to its bound relaxation (1e-8) outside a bound: back inside
            x0 = np.clip(x0, prob.x_lb, prob.x_ub)
            kept.append(x0)
            moved.append(float(np.max(np.abs(x0 - p) / s)))
    note = (f"x̄ + the {Z.shape[1]}-dimensional reachable subspace, {len(kept)} of {len(P)} points projected "
            f"onto the {N}-step reachable set")
    return ReachableSample(states=np.array(kept).reshape(-1, prob.nx), sampled=len(P), subspace_dim=Z.shape[1],
                           N=N, moved=np.array(moved), note=note)


def _projection_nlp(prob: EconomicOCP, ss: SteadyState, N: int, lo, hi, s, tol: float):
    nx, nu, nh = prob.nx, prob.nu, prob.nh
    X, U, p = ca.SX.sym("X", nx, N + 1), ca.SX.sym("U", nu, N), ca.SX.sym("p", nx)
    g = [prob.f(X[:, k], U[:, k]) - X[:, k + 1] for k in range(N)]
    g += [prob.h(X[:, k], U[:, k]) for k in range(N)] + [X[:, N] - ss.x]
    J = ca.sumsqr((X[:, 0] - p) / s)
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "p": p, "f": J, "g": ca.vertcat(*g)}
    S = ca.nlpsol("reach_projection", "ipopt", nlp, {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10,
                                                               "max_iter": 500}, "print_time": False,
                                                     "error_on_fail": False})
    lbg = np.concatenate([np.zeros(N * nx), np.full(N * nh, -np.inf), np.full(nx, -tol)])
    ubg = np.concatenate([np.zeros(N * nx), np.zeros(N * nh), np.full(nx, tol)])
    xl = np.column_stack([np.maximum(lo, prob.x_lb)] + [prob.x_lb] * N).T.reshape(-1)
    xu = np.column_stack([np.minimum(hi, prob.x_ub)] + [prob.x_ub] * N).T.reshape(-1)
    lbx = np.concatenate([xl, np.tile(prob.u_lb, N)])
    ubx = np.concatenate([xu, np.tile(prob.u_ub, N)])
    return S, lbx, ubx, lbg, ubg


def _project(S, lbx, ubx, lbg, ubg, p: np.ndarray, ss: SteadyState, N: int) -> Optional[np.ndarray]:
    nx = ss.x.size
    w0 = np.concatenate([np.linspace(p, ss.x, N + 1).reshape(-1), np.tile(ss.u, N)])
    with quiet():
        res = S(x0=np.clip(w0, lbx, ubx), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    if not S.stats()["success"]:
        return None
    x0 = np.asarray(res["x"]).reshape(-1)[:nx]
    return x0 if np.all(np.isfinite(x0)) else None
