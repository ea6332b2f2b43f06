"""The LQ approximation of the OCP at the SOP optimum: the paper's LQ-OCP, equation (8).

:func:`linearize` (cached) and :func:`lq_model`; the data class :class:`LQApproximation` is the model's
expansion at the steady state (:mod:`lqempc.model.expansion`), named here too.
"""

from __future__ import annotations

import casadi as ca

from ..exceptions import ModelError
from ..model.expansion import LQApproximation, expand
from ..model.problem import EconomicOCP
from ..steady.sop import SteadyState

__all__ = ["LQApproximation", "linearize", "lq_model"]


def linearize(prob: EconomicOCP, steady_state: SteadyState) -> LQApproximation:
    r"""Jacobians and Lagrangian Hessian at the SOP optimum, by CasADi's AD.

    Parameters
    ----------
    prob : EconomicOCP
    steady_state : SteadyState
        Must be a successful solve.

    Returns
    -------
    LQApproximation
        The same object for repeated calls with the same model and steady
        state (:mod:`lqempc.core.cache`), so that storages computed for it are reused.

    Notes
    -----
    With :math:`z = [x; u]` and
    :math:`\bar L(z, \lambda, \mu) = \ell(z) + \lambda^\top (f(z) - x) + \mu^\top g(z)`
    (the paper's eq. (7)), the data of the LQ-OCP, eq. (8), are at :math:`\bar z`:

    .. math:: A = f_x,\quad B = f_u,\quad C = g_x,\quad D = g_u,\quad
              W = \nabla^2_{zz} \bar L(\bar z, \bar\lambda, \bar\mu),\quad
              q = \ell_x,\quad r = \ell_u.

    The bound rows of :math:`g` are linear, so only :math:`\ell`, :math:`f`
    and :math:`h` contribute to :math:`W`.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> print(np.round(lqa.A, 4))
    [[0.76 0.  ]
     [0.12 0.88]]
    >>> print(np.round(lqa.B, 4))
    [[ 0.005]
     [-0.005]]
    """
    if not steady_state.success:
        raise ModelError(
            f"cannot linearize at a failed steady-state solve ({steady_state.status})"
        )
    from ..core.cache import cached, make_key

    return cached(prob, make_key("LQApproximation", steady_state=steady_state),
                  lambda: expand(prob, steady_state), "LQApproximation")


def lq_model(lqa: LQApproximation) -> EconomicOCP:
    r"""The LQ-OCP's model as an :class:`EconomicOCP` in absolute coordinates.

    Notes
    -----
    In absolute coordinates, with :math:`\Delta z = z - \bar z`,

    .. math:: f(x,u) = \bar x + A\Delta x + B\Delta u, \qquad
              \ell(x,u) = \tfrac12 \Delta z^\top W \Delta z + w^\top \Delta z, \qquad
              h(x,u) = \bar g_h + C_h \Delta x + D_h \Delta u

    for the user-constraint rows; the box bounds are those of the original
    model (the bound rows of :math:`g` are linear already).  Its
    Euler–Lagrange equations are those of the LQ-OCP, so
    :func:`lqempc.euler_lagrange_residuals` checks LQ solutions too, and
    :func:`lqempc.solve_ocp` on it gives an independent (Ipopt) solution of
    the LQ-OCP.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> lqa = lq.linearize(prob, ss)
    >>> m = lq.lq_model(lqa)
    >>> m.name
    'LQ(cstr)'

    Ipopt on this model solves the LQ-OCP independently of OSQP:

    >>> a = lq.solve_ocp(m, [0.3, 0.6], 10, "iii", steady_state=ss, method="ipopt")
    >>> b = lq.solve_lq_ocp(lqa, [0.3, 0.6], 10, "iii", method="clarabel")
    >>> bool(np.max(np.abs(a.u - b.u)) < 1e-6)
    True
    """
    nx, nu, nh = lqa.nx, lqa.nu, lqa.h_rows
    A, B, W, w = lqa.A, lqa.B, lqa.W, lqa.w
    xb, ub = lqa.x_bar, lqa.u_bar
    Ch, Dh, gh = lqa.C[lqa.C.shape[0] - nh:], lqa.D[lqa.D.shape[0] - nh:], lqa.g_bar[lqa.g_bar.size - nh:]
    ng_b = 2 * nx + 2 * nu
    # recover the bounds from the bound rows: row x<=ub reads Δx + (x̄ - ub) <= 0
    xub = xb - lqa.g_bar[:nx]
    xlb = xb + lqa.g_bar[nx:2 * nx]
    uub = ub - lqa.g_bar[2 * nx:2 * nx + nu]
    ulb = ub + lqa.g_bar[2 * nx + nu:ng_b]

    def dynamics(x, u):
        return xb + ca.mtimes(A, x - xb) + ca.mtimes(B, u - ub)

    def stage_cost(x, u):
        dz = ca.vertcat(x - xb, u - ub)
        return 0.5 * ca.mtimes([dz.T, W, dz]) + ca.mtimes(w.reshape(1, -1), dz)

    def cons(x, u):
        return gh + ca.mtimes(Ch, x - xb) + ca.mtimes(Dh, u - ub)

    return EconomicOCP(dynamics, stage_cost, nx, nu, x_bounds=(xlb, xub), u_bounds=(ulb, uub),
                       constraints=cons if nh else None, name=f"LQ({lqa.name})")
