r"""The P-step (lifted) model: a P-periodic orbit of a model is a steady state of its lift.

:func:`lift_model` builds it (``EconomicOCP.lift`` is its deprecated shim); :func:`lifted_steady_state`
writes an orbit as the lifted model's steady state with its multipliers, so
that the steady-state machinery (LQ data, storage certificate) applies to it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..model.problem import EconomicOCP
from ..status import Status

__all__ = ["lift_model", "lifted_steady_state", "lifted_state_rows"]


def lifted_state_rows(prob: EconomicOCP) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the finite upper and lower state bounds: the rows the lift writes for ``x_1..x_{P-1}``."""
    return np.nonzero(np.isfinite(prob.x_ub))[0], np.nonzero(np.isfinite(prob.x_lb))[0]


def lift_model(prob: EconomicOCP, P: int) -> EconomicOCP:
    r"""The ``P``-step model of ``prob`` (:meth:`lqempc.EconomicOCP.lift`).

    Notes
    -----
    State :math:`x = x_0`, input :math:`U = (u_0, \ldots, u_{P-1})`,

    .. math:: F(x, U) = x_P, \qquad L(x, U) = \sum_{k=0}^{P-1} \ell(x_k, u_k), \qquad
              x_{k+1} = f(x_k, u_k),

    the state bounds on :math:`x_0`, the input bounds on every :math:`u_k`, and
    the path constraints :math:`H(x, U) = (h(x_0, u_0), \ldots, h(x_{P-1}, u_{P-1}),
    \text{finite state bounds of } x_1, \ldots, x_{P-1}) \le 0`, in this order
    (the upper bounds of :math:`x_k`, then its lower bounds, for each
    :math:`k`).
    """
    from .orbit import check_period

    P = check_period(P)
    nx, nu = prob.nx, prob.nu
    iu, il = lifted_state_rows(prob)
    xub, xlb = prob.x_ub, prob.x_lb

    def states(x, U):
        xs = [x]
        for k in range(P - 1):
            xs.append(prob.f(xs[-1], U[k * nu:(k + 1) * nu]))
        return xs

    def dynamics(x, U):
        xs = states(x, U)
        return prob.f(xs[-1], U[(P - 1) * nu:])

    def cost(x, U):
        return sum(prob.ell(xk, U[k * nu:(k + 1) * nu]) for k, xk in enumerate(states(x, U)))

    def constraints(x, U):
        xs = states(x, U)
        rows = [prob.h(xk, U[k * nu:(k + 1) * nu]) for k, xk in enumerate(xs)]
        for xk in xs[1:]:
            rows += [xk[iu.tolist()] - xub[iu], xlb[il] - xk[il.tolist()]]
        return ca.vertcat(*rows)

    has_h = prob.nh > 0 or (P > 1 and (iu.size + il.size) > 0)
    blo, bhi = prob._box
    side = lambda b: [None if not np.isfinite(v) else float(v) for v in np.concatenate([b[:nx], np.tile(b[nx:], P)])]
    return EconomicOCP(dynamics, cost, nx, P * nu, x_bounds=(prob.x_lb, prob.x_ub),
                       u_bounds=(np.tile(prob.u_lb, P), np.tile(prob.u_ub, P)),
                       constraints=constraints if has_h else None, name=f"{prob.name}-lift{P}",
                       x_names=prob.x_names, u_names=[f"{n}@{k}" for k in range(P) for n in prob.u_names],
                       sample_box=(side(blo), side(bhi)), jacobian_rtol=prob.jacobian_rtol)


def lifted_steady_state(prob: EconomicOCP, lifted: EconomicOCP, orbit, phase: int = 0):
    r"""The orbit started at ``phase`` as a :class:`lqempc.SteadyState` of ``lifted = lift_model(prob, P)``.

    Notes
    -----
    The lifted Lagrangian :math:`L + \lambda^\top (F - x) + \mu^\top G` is the
    periodic one with the intermediate states eliminated, so its
    :math:`\bar\lambda` is the orbit's :math:`\bar\lambda_{\text{phase}}` and its
    :math:`\bar\mu` collects the orbit's :math:`\bar\mu_k` row by row (state
    bounds of :math:`x_0`, input bounds of every :math:`u_k`, :math:`h` of every
    stage, state bounds of :math:`x_1..x_{P-1}`).
    """
    from ..steady.sop import SteadyState

    o = orbit.shifted(phase)
    P, nx, nu = o.period, prob.nx, prob.nu
    iu, il = lifted_state_rows(prob)
    mu = o.mu
    h_rows = [mu[k, 2 * nx + 2 * nu:] for k in range(P)]
    for k in range(1, P):
        h_rows += [mu[k, iu], mu[k, nx + il]]
    mu_l = np.concatenate([mu[0, :nx], mu[0, nx:2 * nx], mu[:, 2 * nx:2 * nx + nu].ravel(),
                           mu[:, 2 * nx + nu:2 * nx + 2 * nu].ravel()] + h_rows)
    if mu_l.size != lifted.ng:
        from ..exceptions import ModelError

        raise ModelError(f"the lifted model has {lifted.ng} rows of g, the orbit gives {mu_l.size}: "
                         "not the lift of this orbit's model")
    return SteadyState(x=o.x[0].copy(), u=o.u.reshape(-1).copy(), lam=o.lam[0].copy(), mu=mu_l,
                       cost=float(o.average_cost * P), success=True, status=Status.SOLVED,
                       message=f"the period-{P} orbit of {prob.name} from phase {phase}, as a steady state of its lift")
