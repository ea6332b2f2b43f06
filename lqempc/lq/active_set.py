r"""The LQ-OCP with active constraints, solved exactly by the active-set Newton–Riccati recursion.

Economic optima usually lie on constraints.  Near such a steady state the
LQ-OCP's solution keeps (most of) the steady state's active set, and it
solves the equality-constrained QP in which those rows hold with equality
at every stage.  That QP is convex on its feasible set as soon as its reduced
Hessian on the face is positive definite, even where the LQ-OCP with its
inequalities is not convex on the whole space, so that no convexification
hands it to OSQP or Clarabel (an active state bound is the common case).

:func:`active_set_solution` runs :class:`lqempc.ocp.newton.method.RiccatiNewton` on the
LQ model itself (:func:`lqempc.lq_model`): each Newton step is exact for a
quadratic problem, and its active-set loop (rows with negative multipliers
leave the working set, violated rows join it) ends at the LQ-OCP's local
solution with its multipliers, certified by their signs, the other rows'
slack and the second-order test on the face.
"""

from __future__ import annotations

import time

import numpy as np

from .approximation import LQApproximation
from ..model.problem import as_scheme, check_horizon
from .riccati.affine import lq_cost
from ..model.solution import OCPSolution
from ..status import Status

__all__ = ["active_set_solution"]


def active_set_solution(lqa: LQApproximation, x0, N: int, scheme) -> OCPSolution:
    """The LQ-OCP's solution by the active-set Newton–Riccati recursion, from the steady state's active set.

    Parameters
    ----------
    lqa : LQApproximation
    x0 : array_like
    N : int
    scheme : Scheme or str

    Returns
    -------
    OCPSolution
        ``solver="active-set"``; ``success`` only when certified (a KKT point
        of the LQ-OCP with its inequalities, reduced Hessian positive definite
        on the face of the active rows); ``status=DECLINED`` otherwise.

    Examples
    --------
    Williams–Otto's optimum lies on two state bounds, where every
    convexification of its LQ-OCP fails; the active-set recursion solves it,
    with the bounds' multipliers:

    >>> import numpy as np
    >>> import lqempc as lq
    >>> from lqempc.lq.active_set import active_set_solution
    >>> prob = lq.models.williams_otto()
    >>> ss = lq.solve_steady_state(prob)
    >>> lqa = lq.linearize(prob, ss)
    >>> sol = active_set_solution(lqa, ss.x - 1e-3, 5, "iii")
    >>> sol.success, bool(sol.mu.max() > 0)
    (True, True)
    """
    from .riccati import _lq_newton

    s = as_scheme(scheme)
    N = check_horizon(N)
    x0 = np.asarray(x0, float).reshape(-1)
    t0 = time.perf_counter()
    nw = _lq_newton(lqa, N, s)
    r = nw.solve(x0, np.tile(lqa.x_bar, (N + 1, 1)), np.tile(lqa.u_bar, (N, 1)), None)
    dt = time.perf_counter() - t0
    ng = lqa.C.shape[0]
    if not r.success:
        status = Status.INFEASIBLE if "not reachable" in r.status else Status.DECLINED
        return OCPSolution(x=r.X, u=r.U, lam=r.lam, mu=np.zeros((N + 1, ng)), cost=float("nan"), success=False,
                           status=status, message=f"active-set: {r.status}", solver="active-set", solve_time=dt,
                           scheme=s, terminal_multiplier=r.nu)
    n_act = int(r.active.sum())
    cost = lq_cost(lqa.W, lqa.w, *lqa.terminal_cost(s), r.X - lqa.x_bar, r.U - lqa.u_bar)
    return OCPSolution(x=r.X, u=r.U, lam=r.lam, mu=r.mu, cost=cost, success=True, status=Status.SOLVED,
                       message=f"active-set: solved with {n_act} rows active", solver="active-set", solve_time=dt,
                       scheme=s, terminal_multiplier=r.nu, u_terminal=r.uN, iterations=r.iterations)
