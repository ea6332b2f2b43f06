"""Invariance of x̄ under the EMPC feedback (the paper's equation (11)) and the adjoint's boundary condition."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .._compat import keyword_only
from ..lq.dissipativity import storage_for
from ..exceptions import ModelError, SolverError
from ..lq.approximation import linearize
from ..ocp.solver import ocp_solver
from ..options import OCPOptions
from ..model.problem import EconomicOCP, Scheme, check_horizon
from ..core.results import Result
from ..steady.sop import SteadyState, default_steady_state
from ..core.systems import canonical_adjoint, observable_mismatch, unobservable_subspace

__all__ = ["InvarianceResult", "adjoint_invariance"]


@dataclass(frozen=True)
class InvarianceResult(Result):
    """Outcome of solving one scheme from ``x̂ = x̄``.

    Attributes
    ----------
    u0, lam0 : ndarray
        First input ``κ(x̄)`` and adjoint ``λ_0``.
    u0_error, lam0_error : float
        ``|u_0 - ū|`` and ``|λ_0 - λ̄|`` (max norms).
    invariant : bool
        ``u_0 = ū`` to ``tol``, i.e. ``f(x̄, κ(x̄)) = x̄`` (the paper's eq. (11)).
    scheme : Scheme
    u, lam : ndarray
        Whole trajectories.
    lam0_error_observable : float
        Part of ``λ_0 - λ̄`` outside the unobservable subspace of ``(Aᵀ, Bᵀ)``
        (the part that is unique and that moves ``u``).
    terminal_mismatch : ndarray
        ``δ = λ_N - λ̄`` implied by the boundary condition (the paper's eq. (9d)):
        ``-λ̄`` in (ii), ``0`` in (iii); in (i) the solver's ``λ_N - λ̄``.
    observable_mismatch : float
        ``max_j |Bᵀ(Aᵀ)^j δ|``: zero iff the LQ conditions allow ``u ≡ ū``.
    predicted_invariant : bool
        The LQ approximation's verdict: the LQ-OCP (its linearized constraints
        included) solved from ``x̂ = x̄`` has ``Δu_0 = 0``.  Where the LQ-OCP
        cannot be solved (not convex), the unconstrained LQ conditions decide:
        (ii), (iii) by the observable mismatch, (i) by ``x_N = x̄``.
    prediction : str
        Which of the two decided: ``"LQ-OCP"`` or ``"observable mismatch"``.
    agrees : bool
        Numerics and prediction agree.
    success : bool
    status : str
    lam_canonical : ndarray
        ``λ`` with its component in the unobservable subspace replaced by
        ``λ̄``'s (:func:`lqempc.core.systems.canonical_adjoint`): the solver's
        ``λ`` in schemes (ii)/(iii), where it is unique; in scheme (i) the
        representative that the figure shows.
    lam0_error_canonical : float
        ``|λ_0,can - λ̄|``.

    Examples
    --------
    >>> import lqempc as lq
    >>> res = lq.adjoint_invariance(lq.models.cstr(), 10)
    >>> r = res[lq.Scheme.FREE]
    >>> r.invariant, r.predicted_invariant, r.agrees
    (False, False, True)
    >>> print(r.terminal_mismatch)        # δ = λ_N - λ̄ = -λ̄ in scheme (ii)
    [100. 200.]
    """

    u0: np.ndarray
    lam0: np.ndarray
    u0_error: float
    lam0_error: float
    invariant: bool
    scheme: Scheme = Scheme.FREE
    u: Optional[np.ndarray] = None
    lam: Optional[np.ndarray] = None
    lam0_error_observable: float = float("nan")
    terminal_mismatch: Optional[np.ndarray] = None
    observable_mismatch: float = float("nan")
    predicted_invariant: Optional[bool] = None
    agrees: Optional[bool] = None
    success: bool = True
    status: str = ""
    lam_canonical: Optional[np.ndarray] = None
    lam0_error_canonical: float = float("nan")
    prediction: str = "LQ-OCP"

    def _extra_dict(self) -> dict:
        return {"lam0_canonical": None if self.lam_canonical is None else self.lam_canonical[0]}


@keyword_only("steady_state")
def adjoint_invariance(prob: EconomicOCP, N: int, *, steady_state: Optional[SteadyState] = None,
                       tol: float = 1e-6, method: str = "sqp") -> dict:
    r"""Solve schemes (i)–(iii) from ``x̂ = x̄`` and compare with the LQ prediction.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
    steady_state : SteadyState, optional
    tol : float
        Relative tolerance: invariant when ``|u_0 - ū| <= tol (1 + |ū|)``;
        the LQ prediction uses ``tol (1 + |λ̄|)`` on the observable mismatch.
    method : {"sqp", "ipopt"}
        The :class:`OCPSolver` method.  Where scheme (i)'s adjoint is unique
        only modulo the unobservable subspace, the raw ``λ_0`` is the
        solver's choice: the default (Newton–Riccati from ``λ̄``) returns
        ``λ̄``, Ipopt another representative; the canonical one is the same.

    Returns
    -------
    dict
        ``{Scheme: InvarianceResult}``.

    Notes
    -----
    At :math:`x \equiv \bar x` the LQ necessary conditions (the paper's eq. (12)) read
    :math:`\lambda_k = A^\top\lambda_{k+1} + q` and
    :math:`B^\top\lambda_{k+1} + r = 0`.  Writing

    .. math:: \lambda_k = \bar\lambda + (A^\top)^{N-k} \delta, \qquad \delta = \lambda_N - \bar\lambda,

    :math:`u \equiv \bar u` is possible iff :math:`B^\top (A^\top)^j \delta = 0`
    for :math:`j = 0..N-1`, i.e. iff :math:`\delta` lies in the unobservable
    subspace of :math:`(A^\top, B^\top)` (for :math:`N \ge n_x`).  In (iii)
    :math:`\delta = 0`; in (ii) :math:`\delta = -\bar\lambda`, so :math:`\bar x`
    is invariant only if :math:`\bar\lambda` is unobservable; in (i)
    :math:`x_N = \bar x` enforces invariance and :math:`\delta` is free.
    Active constraints change this: where a bound with :math:`\bar\mu > 0`
    pins :math:`u`, the mismatch is absorbed by :math:`\mu` and :math:`\bar x`
    stays invariant.  The prediction therefore solves the LQ-OCP, linearized
    constraints included, from :math:`\Delta x_0 = 0` and tests
    :math:`\Delta u_0 = 0`; the mismatch :math:`\delta` is kept as the
    explanation of the unconstrained case.

    Examples
    --------
    Started at ``x̄``, schemes (i) and (iii) stay there, scheme (ii) does not,
    as the LQ conditions predict:

    >>> import lqempc as lq
    >>> res = lq.adjoint_invariance(lq.models.cstr(), 10)
    >>> for s, r in res.items():
    ...     print(s, r.invariant, r.predicted_invariant, round(r.u0_error, 3))
    i True True 0.0
    ii False False 0.142
    iii True True 0.0
    """
    N = check_horizon(N)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    lqa = linearize(prob, ss)
    V = unobservable_subspace(lqa.A, lqa.B)
    proj = np.eye(prob.nx) - V @ V.T
    storage = storage_for(lqa, psd=True)
    out = {}
    for s in Scheme:
        sol = ocp_solver(prob, N, s, steady_state=ss, options=OCPOptions(method=method, storage=storage)).solve(ss.x)
        lam_can = canonical_adjoint(sol.lam, V, ss.lam) if s is Scheme.TERMINAL_EQUALITY else sol.lam.copy()
        u0, lam0 = sol.u[0].copy(), sol.lam[0].copy()
        u0_err = float(np.max(np.abs(u0 - ss.u)))
        lam0_err = float(np.max(np.abs(lam0 - ss.lam)))
        invariant = bool(sol.success and u0_err <= tol * (1 + np.max(np.abs(ss.u))))
        if s is Scheme.FREE:
            delta = -ss.lam
        elif s is Scheme.LINEAR_PENALTY:
            delta = np.zeros(prob.nx)
        else:
            delta = sol.lam[-1] - ss.lam
        om = observable_mismatch(lqa.A, lqa.B, delta, N)
        predicted, how = _lq_prediction(lqa, N, s, tol)
        if predicted is None:
            predicted = True if s is Scheme.TERMINAL_EQUALITY else bool(om <= tol * (1 + np.max(np.abs(ss.lam))))
        out[s] = InvarianceResult(
            u0=u0, lam0=lam0, u0_error=u0_err, lam0_error=lam0_err, invariant=invariant, scheme=s,
            u=sol.u.copy(), lam=sol.lam.copy(),
            lam0_error_observable=float(np.max(np.abs(proj @ (lam0 - ss.lam)))),
            terminal_mismatch=delta, observable_mismatch=om, predicted_invariant=predicted,
            agrees=bool(sol.success and predicted == invariant), success=sol.success, status=sol.status,
            lam_canonical=lam_can, lam0_error_canonical=float(np.max(np.abs(lam_can[0] - ss.lam))),
            prediction=how,
        )
    return out


def _lq_prediction(lqa, N: int, scheme: Scheme, tol: float) -> tuple:
    """``(Δu_0 = 0 for the LQ-OCP from x̄, "LQ-OCP")``, or ``(None, "observable mismatch")``
    where the LQ-OCP has no solution (not convex, or its solvers fail)."""
    from ..lq.qp.solver import solve_lq_ocp

    try:
        sol = solve_lq_ocp(lqa, lqa.x_bar, N, scheme, method="auto")
    except (SolverError, ModelError):
        return None, "observable mismatch"
    if not sol.success:
        return None, "observable mismatch"
    du0 = float(np.max(np.abs(sol.u[0] - lqa.u_bar)))
    return bool(du0 <= tol * (1 + np.max(np.abs(lqa.u_bar)))), "LQ-OCP"
