"""Invariance of x̄ under the EMPC feedback and the adjoint's boundary condition (eq. invarianceEMPC)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .dissipativity import storage_for
from .lq import linearize
from .ocp import ocp_solver
from .problem import EconomicOCP, Scheme, check_horizon
from .steady_state import SteadyState, default_steady_state
from .systems import canonical_adjoint, observable_mismatch, unobservable_subspace

__all__ = ["InvarianceResult", "adjoint_invariance"]


@dataclass(frozen=True)
class InvarianceResult:
    """Outcome of solving one scheme from ``x̂ = x̄``.

    Attributes
    ----------
    u0, lam0 : ndarray
        First input ``κ(x̄)`` and adjoint ``λ_0``.
    u0_error, lam0_error : float
        ``|u_0 - ū|`` and ``|λ_0 - λ̄|`` (max norms).
    invariant : bool
        ``u_0 = ū`` to ``tol``, i.e. ``f(x̄, κ(x̄)) = x̄`` (eq. invarianceEMPC).
    scheme : Scheme
    u, lam : ndarray
        Whole trajectories.
    lam0_error_observable : float
        Part of ``λ_0 - λ̄`` outside the unobservable subspace of ``(Aᵀ, Bᵀ)``
        (the part that is unique and that moves ``u``).
    terminal_mismatch : ndarray
        ``δ = λ_N - λ̄`` implied by the boundary condition (eq. NCO_bnd):
        ``-λ̄`` in (ii), ``0`` in (iii); in (i) the solver's ``λ_N - λ̄``.
    observable_mismatch : float
        ``max_j |Bᵀ(Aᵀ)^j δ|``: zero iff the LQ conditions allow ``u ≡ ū``.
    predicted_invariant : bool
        The LQ necessary conditions' verdict: (ii), (iii) by the observable
        mismatch, (i) by the primal terminal constraint ``x_N = x̄``.
    agrees : bool
        Numerics and prediction agree.
    success : bool
    status : str
    lam_canonical : ndarray
        ``λ`` with its component in the unobservable subspace replaced by
        ``λ̄``'s (:func:`lqempc.systems.canonical_adjoint`): the solver's
        ``λ`` in schemes (ii)/(iii), where it is unique; in scheme (i) the
        representative that the figure shows.
    lam0_error_canonical : float
        ``|λ_0,can - λ̄|``.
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

    def to_dict(self) -> dict:
        return {"u0": self.u0.tolist(), "lam0": self.lam0.tolist(), "u0_error": self.u0_error,
                "lam0_error": self.lam0_error, "invariant": self.invariant,
                "lam0_error_observable": self.lam0_error_observable,
                "observable_mismatch": self.observable_mismatch,
                "predicted_invariant": self.predicted_invariant, "agrees": self.agrees,
                "success": self.success, "status": self.status,
                "lam0_canonical": None if self.lam_canonical is None else self.lam_canonical[0].tolist(),
                "lam0_error_canonical": self.lam0_error_canonical}


def adjoint_invariance(prob: EconomicOCP, N: int, steady_state: Optional[SteadyState] = None, *,
                       tol: float = 1e-6) -> dict:
    """Solve schemes (i)–(iii) from ``x̂ = x̄`` and compare with the LQ prediction.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
    steady_state : SteadyState, optional
    tol : float
        Relative tolerance: invariant when ``|u_0 - ū| <= tol (1 + |ū|)``;
        the LQ prediction uses ``tol (1 + |λ̄|)`` on the observable mismatch.

    Returns
    -------
    dict
        ``{Scheme: InvarianceResult}``.

    Notes
    -----
    At ``x ≡ x̄`` the LQ necessary conditions (eq. LQNCO) read
    ``λ_k = Aᵀλ_{k+1} + q`` and ``Bᵀλ_{k+1} + r = 0``.  Writing
    ``λ_k = λ̄ + (Aᵀ)^{N-k} δ`` with ``δ = λ_N - λ̄``, ``u ≡ ū`` is possible iff
    ``Bᵀ(Aᵀ)^j δ = 0`` for ``j = 0..N-1``, i.e. iff ``δ`` lies in the
    unobservable subspace of ``(Aᵀ, Bᵀ)`` (for ``N >= n_x``).  In (iii)
    ``δ = 0``; in (ii) ``δ = -λ̄``, so ``x̄`` is invariant only if ``λ̄`` is
    unobservable; in (i) ``x_N = x̄`` enforces invariance and ``δ`` is free.
    """
    N = check_horizon(N)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    lqa = linearize(prob, ss)
    V = unobservable_subspace(lqa.A, lqa.B)
    proj = np.eye(prob.nx) - V @ V.T
    storage = storage_for(lqa, psd=True)
    out = {}
    for s in Scheme:
        sol = ocp_solver(prob, N, s, ss, storage=storage).solve(ss.x)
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
        if s is Scheme.TERMINAL_EQUALITY:
            predicted = True
        else:
            predicted = bool(om <= tol * (1 + np.max(np.abs(ss.lam))))
        out[s] = InvarianceResult(
            u0=u0, lam0=lam0, u0_error=u0_err, lam0_error=lam0_err, invariant=invariant, scheme=s,
            u=sol.u.copy(), lam=sol.lam.copy(),
            lam0_error_observable=float(np.max(np.abs(proj @ (lam0 - ss.lam)))),
            terminal_mismatch=delta, observable_mismatch=om, predicted_invariant=predicted,
            agrees=bool(sol.success and predicted == invariant), success=sol.success, status=sol.status,
            lam_canonical=lam_can, lam0_error_canonical=float(np.max(np.abs(lam_can[0] - ss.lam))),
        )
    return out
