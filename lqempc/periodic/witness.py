"""The check ``optimal_steady_state_operation``: a periodic orbit as a witness against optimal steady-state operation.

Registered in :mod:`lqempc.analysis.checks` (with ``compare=True``: it solves periodic
problems, so it is not part of the fast set of ``check_assumptions(compare=False)``).
"""

from __future__ import annotations

from typing import Optional

import casadi as ca
import numpy as np

from ..analysis.checks import CheckContext, check
from ..model.problem import EconomicOCP
from ..steady.sop import SteadyState
from .search import PeriodicSearch, best_periodic_operation

__all__ = ["steady_state_witness", "CHECK_PERIODS", "exact_lq"]

#: periods searched by the check unless it is given others: a few solves of small NLPs per period
CHECK_PERIODS = tuple(range(2, 13))
#: the check's budget of starts (Ipopt solves) over all its periods; P = 2..12 takes 45
CHECK_MAX_STARTS = 48
#: the budget for models whose stages are composed (lqempc.model.evaluation), with one sinusoid per period
CHECK_MAX_STARTS_LARGE = 10


def exact_lq(prob: EconomicOCP) -> bool:
    """The model is its own LQ approximation: ``f`` and ``h`` linear, ``ℓ`` quadratic in ``(x, u)``."""
    x, u = ca.SX.sym("x", prob.nx), ca.SX.sym("u", prob.nu)
    z = ca.vertcat(x, u)
    try:
        return bool(ca.is_linear(prob.f(x, u), z) and ca.is_quadratic(prob.ell(x, u), z)
                    and (prob.nh == 0 or ca.is_linear(prob.h(x, u), z)))
    except RuntimeError:  # a call node CasADi cannot inspect: not known to be LQ
        return False


def _global_certificate(prob: EconomicOCP, lqa) -> Optional[str]:
    r"""Why the quadratic storage proves optimal steady-state operation globally, or ``None``.

    For an exact LQ model the rotated cost is
    :math:`\tfrac12 \Delta z^\top \tilde W(P) \Delta z - \bar\mu^\top G \Delta z \ge
    \tfrac12 \Delta z^\top \tilde W(P) \Delta z` on the feasible set, so
    :math:`\tilde W(P) \succ 0` on all of :math:`\mathbb R^{n_x+n_u}` is strict
    dissipativity on all of Z, with a storage bounded on X when X is bounded or
    :math:`P \succeq 0`.
    """
    from ..lq.dissipativity import storage_for

    if not exact_lq(prob):
        return None
    st = storage_for(lqa, psd=False)
    bounded = bool(np.all(np.isfinite(prob.x_lb)) and np.all(np.isfinite(prob.x_ub)))
    if st.success and st.margin > 1e-9 and (bounded or st.terminal_margin >= -1e-12):
        return (f"the model is linear-quadratic, so the quadratic storage (margin {st.margin:.3g}, scaled, on all of "
                "R^(nx+nu)) proves strict dissipativity on all of Z, hence optimal steady-state operation")
    return None


def steady_state_witness(prob: EconomicOCP, ss: SteadyState, lqa, *, periods=None,
                         local_margin: Optional[float] = None) -> tuple:
    """``(holds, detail, data)`` of the check (:func:`lqempc.analysis.checks.check` protocol).

    Parameters
    ----------
    prob, ss, lqa
        Model, its optimal steady state and LQ data.
    periods : iterable of int or PeriodicSearch, optional
        Periods to search (default :data:`CHECK_PERIODS`), or a search already done.
    local_margin : float, optional
        The margin of the local storage certificate (the ``local_strict_dissipativity`` check).

    Returns
    -------
    tuple
        ``False`` when an orbit is cheaper than ``ℓ(x̄, ū)`` beyond the search's
        tolerance (the witness, with its period, gain and the orbit in ``data``);
        ``True`` only when a certificate proves optimal steady-state operation
        globally; ``None`` otherwise, with what was searched.  The search
        stops at its first witness (the periods after it are named as not
        searched) and within :data:`CHECK_MAX_STARTS` solves.

    Examples
    --------
    >>> import lqempc as lq
    >>> from lqempc.periodic.witness import steady_state_witness
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> holds, detail, data = steady_state_witness(prob, ss, lq.linearize(prob, ss))
    >>> holds, data["periods"], data["successes"]
    (None, [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12], 45)
    """
    large = prob.evaluation == "compose"  # a real plant's size: one NLP of P·nx states per start
    search = periods if isinstance(periods, PeriodicSearch) else best_periodic_operation(
        prob, periods if periods is not None else CHECK_PERIODS, steady_state=ss, n_phases=1 if large else 2,
        max_starts=CHECK_MAX_STARTS_LARGE if large else CHECK_MAX_STARTS, stop_at_witness=True)
    data = {"searched": search.searched(), "periods": list(search.periods), "records": list(search.records),
            "starts": search.starts, "successes": search.successes, "tol": search.tol}
    if search.beats:
        o = search.orbit
        data.update(period=o.period, gain=o.gain, orbit=o.to_dict())
        first = "; the search stopped at this first witness, a longer period may be cheaper still" if \
            search.stopped else ""
        return False, (f"a period-{o.period} orbit is cheaper by {100 * o.gain:.3g} %{first}: the steady state is "
                       "not the optimal operating point, so no strict dissipativity at it (searched "
                       f"{search.searched()}; the orbit closes by simulation to {o.verification['closure']:.1e} "
                       f"and its KKT residual is {o.verification['kkt']:.1e})."), data
    if not search.success:
        return None, f"the periodic search failed: {search.message}; inconclusive ({search.searched()}).", data
    why = _global_certificate(prob, lqa)
    if why is not None:
        return True, f"{why}; no orbit was cheaper either ({search.searched()}).", data
    how = ("the critical cone {0} of the active rows" if local_margin == float("inf") else
           f"the quadratic storage (margin {local_margin:.3g})" if local_margin is not None else "")
    local = (f"; {how} proves only that the steady state is locally optimal"
             if local_margin is not None and local_margin > 0 else "")
    return None, (f"no periodic orbit is cheaper than ℓ(x̄, ū) ({search.searched()}){local}; a longer period or "
                  "another start may still be, so optimal steady-state operation is not proven."), data


@check("optimal_steady_state_operation", "1 (optimal operation)", compare=True)
def optimal_steady_state_operation(ctx: CheckContext):
    """A periodic orbit cheaper than ``ℓ(x̄, ū)`` refutes optimal steady-state operation, hence Assumption 1
    (:func:`steady_state_witness`); in the slow set, as it solves periodic problems.  Registered here, a layer
    above the other checks, so it runs after them."""
    applies = not (ctx.active.size and not ctx.strictly_complementary)  # as local_strict_dissipativity
    st = ctx.storage if applies else None
    return steady_state_witness(ctx.prob, ctx.ss, ctx.lqa, periods=ctx.periods,
                                local_margin=st.margin if st is not None and st.success else None)
