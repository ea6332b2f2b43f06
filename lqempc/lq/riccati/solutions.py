"""The LQ-OCP's solution and receding-horizon feedback from the stage recursions.

:func:`riccati_solution` is exact where no inequality is active (schemes (ii),
(iii) by the null-space recursion's gains; scheme (i) by one Newton–Riccati
step with the multiplier of ``x_N = x̄``); :func:`lq_feedback` is the affine
map ``x̂ ↦ u_0`` of the LQ-OCP without inequalities.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ...exceptions import ModelError
from ..approximation import LQApproximation
from ...model.problem import Scheme, as_scheme, check_horizon
from ...core.results import Result
from ...model.solution import OCPSolution
from ...status import Status
from .affine import affine_law, inequality_rows, lq_cost
from .nullspace import recursion_for

__all__ = ["LQFeedback", "lq_feedback", "riccati_solution"]


@dataclass(frozen=True)
class LQFeedback(Result):
    """Receding-horizon feedback of the LQ-OCP without inequalities (:func:`lq_feedback`).

    Attributes
    ----------
    K, k : ndarray
        ``u_0 = ū + K Δx̂ + k``.
    spectral_radius : float
        Of the closed loop ``A + BK``.
    fixed_point : ndarray or None
        ``Δx̃`` with ``Δx̃ = (A + BK)Δx̃ + Bk`` (None when ``I - A - BK`` is singular).
    reduced_hessian_min_eig : float
        The smallest Riccati pivot (same sign as the reduced Hessian's smallest eigenvalue).
    convex : bool
        Reduced Hessian positive definite.
    feasible : bool
        Scheme (i): ``x_N = x̄`` reachable from every ``x̂``.
    stabilizing : bool
        Feasible, convex and spectral radius below 1.
    reason : str

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> fb = lq.lq_feedback(lq.linearize(prob, lq.solve_steady_state(prob)), 10, "iii")
    >>> fb.stabilizing, round(fb.spectral_radius, 3)
    (True, 0.88)
    """

    K: np.ndarray
    k: np.ndarray
    spectral_radius: float
    fixed_point: Optional[np.ndarray]
    reduced_hessian_min_eig: float
    convex: bool
    feasible: bool
    stabilizing: bool
    reason: str

    def __getitem__(self, name: str):
        """``fb["K"]``: the dictionary access of earlier releases (deprecated)."""
        from ..._compat import warn_renamed

        warn_renamed(f"lq_feedback(...)[{name!r}]", f"lq_feedback(...).{name}")
        return getattr(self, name)


def lq_feedback(lqa: LQApproximation, N: int, scheme) -> LQFeedback:
    """Receding-horizon feedback of the LQ-OCP without inequality constraints.

    ``u_0 = ū + K Δx̂ + k``, the closed loop ``Δx⁺ = (A + BK)Δx + Bk`` and
    its fixed point, from one backward Riccati recursion
    (:func:`riccati_recursion`, ``O(N(n_x+n_u)³)``).

    Returns
    -------
    LQFeedback

    Notes
    -----
    The map from ``Δx̂`` to ``u_0`` is affine, and the recursion gives it
    exactly; it is the LQ-OCP's minimiser only when the reduced Hessian is
    positive definite, which the same recursion decides.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> fb = lq.lq_feedback(lq.linearize(prob, lq.solve_steady_state(prob)), 10, "ii")
    >>> fb.convex, fb.stabilizing, fb.fixed_point.shape
    (True, True, (2,))
    """
    N = check_horizon(N)
    rr = recursion_for(lqa, N, scheme)
    K, kff = rr.K, rr.k
    Acl = lqa.A + lqa.B @ K
    rho = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    try:
        fp = np.linalg.solve(np.eye(lqa.nx) - Acl, lqa.B @ kff)
    except np.linalg.LinAlgError:
        fp = None
    feasible, convex = rr.feasible_everywhere, rr.strictly_convex
    if not convex:
        reason = (f"the LQ-OCP is not strictly convex ({rr.n_negative} negative, {rr.n_zero} zero "
                  f"reduced-Hessian eigenvalues): it has no unique minimiser, so no feedback")
    elif not feasible:
        reason = (f"x_N = x̄ is reachable only from a {lqa.nx - rr.reach_constraints.shape[0]}-dimensional "
                  f"subspace of initial states; on it the closed-loop spectral radius is {rho:.4g}")
    elif rho < 1:
        reason = f"strictly convex, closed-loop spectral radius {rho:.4g} < 1"
    else:
        reason = f"strictly convex, but the closed-loop spectral radius is {rho:.4g} >= 1"
    return LQFeedback(K=K, k=kff, spectral_radius=rho, fixed_point=fp, reduced_hessian_min_eig=rr.min_pivot,
                      convex=convex, feasible=feasible, stabilizing=bool(feasible and convex and rho < 1),
                      reason=reason)


def riccati_solution(lqa: LQApproximation, x0, N: int, scheme, *, tol: float = 1e-9) -> OCPSolution:
    """The LQ-OCP's solution by the Riccati recursion, exact when no inequality is active.

    Schemes (ii) and (iii): the primal trajectory follows the stage gains of
    :func:`riccati_recursion`, the adjoints (unique) the Euler–Lagrange
    equations ``λ_N = p_N``, ``λ_k = Aᵀλ_{k+1} + QΔx_k + SΔu_k + q``.
    Scheme (i): one Newton–Riccati step (:class:`lqempc.ocp.newton.method.RiccatiNewton`)
    with the multiplier ``ν`` of ``x_N = x̄``; where ``(A, B)`` has
    uncontrollable modes the adjoints are not unique and these are the ones of
    the least-squares ``ν``; ``status=INFEASIBLE`` when ``x0`` is off the
    reachable set.  Inactivity is certified: every inequality row must hold
    with slack ``> tol·max(1, |bound|)``; otherwise ``status=DECLINED`` with
    "inequality active" in the message (solve with OSQP or Clarabel instead),
    and so for any model with path constraints ``h``.  Not convex:
    :class:`~lqempc.exceptions.NotConvexError`, as for the QP solvers.
    """
    s = as_scheme(scheme)
    N = check_horizon(N)
    x0 = np.asarray(x0, float).reshape(-1)
    if x0.shape != (lqa.nx,) or not np.all(np.isfinite(x0)):
        raise ModelError(f"x0 must be a finite vector of length {lqa.nx}, got {x0!r}")
    t0 = time.perf_counter()
    nu_t = None
    if s is Scheme.TERMINAL_EQUALITY:
        none = np.zeros((N + 1, lqa.C.shape[0]), bool)  # no inequality in the working set: certified below
        r = _lq_newton(lqa, N).solve(x0, np.tile(lqa.x_bar, (N + 1, 1)), np.tile(lqa.u_bar, (N, 1)), None,
                                     active=none)
        if not r.success:
            status = Status.INFEASIBLE if "not reachable" in r.status else Status.DECLINED
            return OCPSolution(x=r.X, u=r.U, lam=r.lam, mu=np.zeros((N + 1, lqa.C.shape[0])), cost=np.nan,
                               success=False, status=status, message=f"riccati: {r.status}", solver="riccati",
                               solve_time=time.perf_counter() - t0, scheme=s)
        dX, dU, lam, nu_t = r.X - lqa.x_bar, r.U - lqa.u_bar, r.lam, r.nu
        ok = _inactive(lqa, dX, dU, tol) and lqa.h_rows == 0
        cost = lq_cost(lqa.W, lqa.w, *lqa.terminal_cost(s), dX, dU)
    else:
        law = affine_law(lqa, N, s)
        if not law.strictly_convex:
            _not_convex(lqa, N, s)
        dx0 = x0 - lqa.x_bar
        dX, dU, lam = law(dx0)
        ok = lqa.h_rows == 0 and law.inactive(dx0, dX, dU, tol)
        cost = law.cost(dX, dU)
    msg = ("riccati: solved, no inequality active" if ok else
           "riccati: an inequality is active (or the model has h); use method='osqp' or 'clarabel'")
    return OCPSolution(x=dX + lqa.x_bar, u=dU + lqa.u_bar, lam=lam, mu=np.zeros((N + 1, lqa.C.shape[0])),
                       cost=cost, success=ok, status=Status.SOLVED if ok else Status.DECLINED, message=msg,
                       solver="riccati", solve_time=time.perf_counter() - t0, scheme=s, terminal_multiplier=nu_t)


def _inactive(lqa: LQApproximation, dX: np.ndarray, dU: np.ndarray, tol: float) -> bool:
    """Every finite row of ``g`` strictly satisfied at every stage (``x_0`` fixed, no ``u_N``)."""
    vals, scale = inequality_rows(lqa, dX, dU)
    with np.errstate(invalid="ignore"):
        worst = float(np.max(vals + tol * scale, initial=-np.inf))
    return bool(worst < 0 and np.all(np.isfinite(dX)) and np.all(np.isfinite(dU)))


def _not_convex(lqa: LQApproximation, N: int, s: Scheme) -> None:
    """Raise :class:`~lqempc.exceptions.NotConvexError` with the exact convexity verdict."""
    from ..convexity import lq_ocp_convexity
    from ...exceptions import NotConvexError

    raise NotConvexError(f"{lq_ocp_convexity(lqa, N, s).describe()}: no Riccati solution", Status.NOT_CONVEX)


def _lq_newton(lqa: LQApproximation, N: int, scheme=Scheme.TERMINAL_EQUALITY):
    """:class:`lqempc.ocp.newton.method.RiccatiNewton` on :func:`lqempc.lq_model`, once per ``(lqa, N, scheme)``.

    One Newton step is exact for the quadratic problem, and a second
    evaluation confirms it; in scheme (i) its recursion carries the
    multiplier of ``x_N = x̄``, least squares where ``(A, B)`` has
    uncontrollable modes.  Its working set starts at the steady state's
    active rows (:mod:`lqempc.lq.active_set`).
    """
    from ...core.cache import cached, make_key
    from ...core.hooks import provided
    from ..approximation import lq_model
    from ...steady.sop import SteadyState

    def build():
        ss = SteadyState(x=lqa.x_bar, u=lqa.u_bar, lam=lqa.lam_bar, mu=lqa.mu_bar, cost=0.0, success=True,
                         status="LQ", message="the LQ-OCP's steady state")
        return provided("ocp.RiccatiNewton")(lq_model(lqa), N, s, ss, max_iter=3, max_changes=4 * N)

    s = as_scheme(scheme)
    return cached(lqa, make_key("LQNewton", N=N, scheme=s), build, "LQNewton")
