"""The LQ approximation along a periodic orbit: ``A_k, B_k, W_k``, k = 0..P-1."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.problem import EconomicOCP
from ..core.results import Result
from .orbit import PeriodicOrbit
from .stage import stage_derivatives

__all__ = ["PeriodicLQ", "linearize_orbit"]


@dataclass(frozen=True)
class PeriodicLQ(Result):
    r"""The periodic LQ data of an orbit, stage by stage (leading axis ``k = 0..P-1``).

    Attributes
    ----------
    A, B : ndarray, shapes (P, nx, nx), (P, nx, nu)
        ``f_x``, ``f_u`` at ``(x̄_k, ū_k)``.
    C, D : ndarray, shapes (P, ng, nx), (P, ng, nu)
        ``g_x``, ``g_u``.
    W : ndarray, shape (P, nz, nz)
        ``∇²_zz L_k``, the Hessian of the stage Lagrangian with ``λ̄_{k+1}``, ``μ̄_k``.
    w : ndarray, shape (P, nz)
        ``∇ℓ`` at ``(x̄_k, ū_k)``.
    g : ndarray, shape (P, ng)
        ``g(x̄_k, ū_k)``.
    x, u, lam, mu : ndarray
        The orbit.
    name : str

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> plq = lq.linearize_orbit(prob, lq.solve_periodic_orbit(prob, 1, steady_state=ss))
    >>> lqa = lq.linearize(prob, ss)
    >>> bool(np.allclose(plq.A[0], lqa.A) and np.allclose(plq.W[0], lqa.W))
    True
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    W: np.ndarray
    w: np.ndarray
    g: np.ndarray
    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    name: str = "model"

    @property
    def period(self) -> int:
        return self.A.shape[0]

    @property
    def nx(self) -> int:
        return self.A.shape[1]

    @property
    def nu(self) -> int:
        return self.B.shape[2]


def linearize_orbit(prob: EconomicOCP, orbit: PeriodicOrbit) -> PeriodicLQ:
    r"""Jacobians and stage Lagrangian Hessians along ``orbit`` (the periodic LQ approximation).

    Notes
    -----
    As :func:`lqempc.linearize` at a steady state, with the stage Lagrangian of
    the periodic problem,

    .. math:: L_k(z) = \ell(z) + \bar\lambda_{k+1}^\top (f(z) - x^+) + \bar\mu_k^\top g(z), \qquad
              A_k = f_x,\; B_k = f_u,\; W_k = \nabla^2_{zz} L_k(\bar z_k),

    all at :math:`\bar z_k = (\bar x_k, \bar u_k)`; :math:`-\bar\lambda_{k+1}^\top x^+`
    is linear and leaves no trace in :math:`W_k`.  For :math:`P = 1` these
    are the steady state's LQ data.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> plq = lq.linearize_orbit(prob, lq.solve_periodic_orbit(prob, 2))
    >>> plq.period, plq.A.ravel().tolist(), plq.W[0].round(9).tolist()
    (2, [0.5, 0.5], [[2.0, 0.0], [0.0, -6.0]])
    """
    from .schemes import check_orbit

    check_orbit(prob, orbit)
    nx = prob.nx
    d = stage_derivatives(prob).evaluate(orbit.x, orbit.u, np.roll(orbit.lam, -1, axis=0), orbit.mu)
    H = 0.5 * (d["H"] + d["H"].transpose(0, 2, 1))
    return PeriodicLQ(A=d["fz"][:, :, :nx].copy(), B=d["fz"][:, :, nx:].copy(), C=d["gz"][:, :, :nx].copy(),
                      D=d["gz"][:, :, nx:].copy(), W=H, w=d["lz"].copy(), g=d["g"].copy(), x=orbit.x.copy(),
                      u=orbit.u.copy(), lam=orbit.lam.copy(), mu=orbit.mu.copy(), name=prob.name)
