"""Small models whose answers are known in closed form (used in tests and docs)."""

from __future__ import annotations

import numpy as np

from ..problem import EconomicOCP

__all__ = ["lq_example", "bound_active", "LQ_EXAMPLE_DATA"]

#: Data of :func:`lq_example`: ``x+ = A x + B u``, ``ℓ = ½ zᵀ H z + hᵀ z``.
LQ_EXAMPLE_DATA = {
    "A": np.array([[0.9, 0.2], [0.0, 0.8]]),
    "B": np.array([[0.0], [1.0]]),
    "H": np.array([[0.5, 0.0, 0.3], [0.0, -0.1, 0.1], [0.3, 0.1, 1.0]]),
    "h": np.array([-1.0, 0.5, 0.2]),
}


def lq_example(bound: float = 10.0) -> EconomicOCP:
    """A linear-quadratic economic OCP with an indefinite cost Hessian.

    Parameters
    ----------
    bound : float
        Symmetric box ``[-bound, bound]`` on states and input (inactive at
        the optimum for the default).

    Notes
    -----
    ``x_{k+1} = A x_k + B u_k`` and ``ℓ(z) = ½ zᵀ H z + hᵀ z`` with
    ``z = [x; u]`` and the data in :data:`LQ_EXAMPLE_DATA`.  ``H`` has a
    negative eigenvalue, so the problem is not convex in ``z``; it is
    strictly dissipative (a quadratic storage rotates ``H`` to a positive
    definite matrix) and the steady-state problem is strictly convex on the
    steady-state manifold.  The steady state solves the linear KKT system

    .. math::

        H z + h + [A - I, B]^T λ = 0, \\qquad (A - I) x + B u = 0,

    and the LQ approximation is the model itself:
    ``A, B`` and ``W = H``, ``w = H z̄ + h``.
    """
    d = LQ_EXAMPLE_DATA
    A, B, H, hv = d["A"], d["B"], d["H"], d["h"]

    def dynamics(x, u):
        return A @ x + B @ u

    def stage_cost(x, u):
        import casadi as ca

        z = ca.vertcat(x, u)
        return 0.5 * ca.mtimes([z.T, H, z]) + ca.mtimes(hv.reshape(1, -1), z)

    box = ([-bound] * 2, [bound] * 2)
    return EconomicOCP(dynamics, stage_cost, nx=2, nu=1, x_bounds=box,
                       u_bounds=([-bound], [bound]), name="lq-example")


def bound_active(u_max: float = 0.5) -> EconomicOCP:
    """A scalar model whose optimal steady state sits on the input bound.

    Notes
    -----
    ``x_{k+1} = 0.5 x_k + u_k``, ``ℓ = (x - 2)^2 + u^2``, ``u ≤ u_max``.
    Without the bound the steady state ``x = 2u`` minimises
    ``(2u - 2)^2 + u^2`` at ``u = 0.8``; for ``u_max < 0.8`` the bound is
    active: ``ū = u_max``, ``x̄ = 2 u_max`` and, from stationarity
    (``λ = f_x λ + ℓ_x``, ``0 = ℓ_u + f_u λ + μ``),
    ``λ̄ = 4 (x̄ - 2)`` and ``μ̄ = -2 ū - λ̄`` (3 for ``u_max = 0.5``).
    """

    def dynamics(x, u):
        return 0.5 * x + u

    def stage_cost(x, u):
        return (x[0] - 2) ** 2 + u[0] ** 2

    return EconomicOCP(dynamics, stage_cost, nx=1, nu=1, x_bounds=([-10.0], [10.0]),
                       u_bounds=([-10.0], [u_max]), name="bound-active")
