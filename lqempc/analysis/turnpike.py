"""λ̄ without the SOP: the adjoint in the middle of a long-horizon OCP (turnpike)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .._compat import keyword_only
from ..lq.dissipativity import storage_for
from ..lq.approximation import linearize
from ..ocp.solver import ocp_solver
from ..options import OCPOptions
from ..model.problem import EconomicOCP, check_state
from ..core.results import Result
from ..steady.sop import SteadyState, default_steady_state

__all__ = ["MultiplierEstimate", "estimate_multiplier"]


@dataclass(frozen=True)
class MultiplierEstimate(Result):
    """Estimates of ``λ̄`` (and ``x̄``, ``ū``) from open-loop predictions.

    Attributes
    ----------
    N : ndarray
        Horizons.
    lam : ndarray, shape (len(N), nx)
        ``λ_{N/2}`` of scheme (ii) (which needs neither ``x̄`` nor ``λ̄``).
    x, u : ndarray
        ``x_{N/2}``, ``u_{N/2}``.
    lam_error : ndarray
        ``|λ_{N/2} - λ̄|`` against the SOP's ``λ̄`` (max norm); NaN on failed solves.
    success : ndarray of bool

    Examples
    --------
    >>> import lqempc as lq
    >>> est = lq.estimate_multiplier(lq.models.cstr(), [0.3, 0.6], horizons=(20, 80))
    >>> est.N.tolist(), est.success.tolist()
    ([20, 80], [True, True])
    """

    N: np.ndarray
    lam: np.ndarray
    x: np.ndarray
    u: np.ndarray
    lam_error: np.ndarray
    success: np.ndarray


@keyword_only("steady_state")
def estimate_multiplier(prob: EconomicOCP, x0, horizons: Sequence[int] = (10, 20, 40, 80), *,
                        steady_state: Optional[SteadyState] = None) -> MultiplierEstimate:
    r"""Estimate ``λ̄`` as the adjoint in the middle of the turnpike of scheme (ii).

    Parameters
    ----------
    prob : EconomicOCP
    x0 : array_like
        Initial state of the open-loop predictions.
    horizons : sequence of int
    steady_state : SteadyState, optional
        Only used to report the error; solved when omitted.

    Notes
    -----
    Strict dissipativity implies the turnpike property: for long horizons the
    optimal primal-dual trajectory stays near :math:`(\bar x, \bar u, \bar\lambda)`
    in the middle of the horizon, with a distance decaying exponentially in
    :math:`N` (paper, Summary and Outlook).  Scheme (ii) needs neither
    :math:`\bar x` nor :math:`\bar\lambda`, so :math:`\lambda_{N/2}` is an
    estimate of :math:`\bar\lambda` obtained without the SOP.  (The OCP
    solver object is still given the SOP's steady state, but scheme (ii)
    uses it only for the initial guess.)

    Examples
    --------
    The middle of a long scheme-(ii) horizon approaches ``λ̄ = [-100, -200]``
    without the steady-state problem:

    >>> import numpy as np
    >>> import lqempc as lq
    >>> est = lq.estimate_multiplier(lq.models.cstr(), [0.3, 0.6], horizons=(10, 40, 80))
    >>> print(np.round(est.lam[-1], 1))
    [ -98.9 -198.9]
    >>> bool(np.all(np.diff(est.lam_error) < 0))
    True
    """
    x0 = check_state(prob, x0)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    Ns = np.asarray(list(horizons), int)
    lam = np.full((Ns.size, prob.nx), np.nan)
    xs = np.full((Ns.size, prob.nx), np.nan)
    us = np.full((Ns.size, prob.nu), np.nan)
    ok = np.zeros(Ns.size, bool)
    storage = storage_for(linearize(prob, ss))  # one SDP for all horizons
    for i, N in enumerate(Ns):
        sol = ocp_solver(prob, int(N), "ii", steady_state=ss, options=OCPOptions(storage=storage)).solve(x0)
        ok[i] = sol.success
        if sol.success:
            m = int(N) // 2
            lam[i], xs[i], us[i] = sol.lam[m], sol.x[m], sol.u[m]
    err = np.max(np.abs(lam - ss.lam), axis=1)
    return MultiplierEstimate(N=Ns, lam=lam, x=xs, u=us, lam_error=err, success=ok)
