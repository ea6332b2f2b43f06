"""Small models whose answers are known in closed form (used in tests and docs)."""

from __future__ import annotations

import numpy as np

from ..model.problem import EconomicOCP

__all__ = ["lq_example", "bound_active", "indefinite_storage", "active_indefinite", "rotation_matrix",
           "LQ_EXAMPLE_DATA", "INDEFINITE_STORAGE_DATA"]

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

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.lq_example()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> bool(np.linalg.eigvalsh(lqa.W).min() < 0)      # the cost Hessian is indefinite
    True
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

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.bound_active()
    >>> ss = lq.solve_steady_state(prob)
    >>> print(ss.x, ss.u, ss.mu[prob.g_names().index("u[0] <= ub")])
    [1.] [0.5] 3.0
    >>> [prob.g_names()[i] for i in lq.linearize(prob, ss).active_rows()]
    ['u[0] <= ub']
    """

    def dynamics(x, u):
        return 0.5 * x + u

    def stage_cost(x, u):
        return (x[0] - 2) ** 2 + u[0] ** 2

    return EconomicOCP(dynamics, stage_cost, nx=1, nu=1, x_bounds=([-10.0], [10.0]),
                       u_bounds=([-10.0], [u_max]), name="bound-active")


#: Data of :func:`indefinite_storage`: ``x+ = A x + B u``, ``ℓ = ½zᵀ(M - rot(P))z + hᵀz``.
INDEFINITE_STORAGE_DATA = {
    "A": np.array([[0.9, 0.3], [0.0, 0.7]]),
    "B": np.array([[0.0], [1.0]]),
    "M": np.array([[1.0, 0.2, 0.0], [0.2, 0.8, 0.1], [0.0, 0.1, 0.5]]),
    "P": np.diag([2.0, -3.0]),
    "h": np.array([-1.0, 0.5, 0.2]),
}


def rotation_matrix(A: np.ndarray, B: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``rot(P) = [[P - AᵀPA, -AᵀPB], [-BᵀPA, -BᵀPB]]``: ``zᵀrot(P)z = xᵀPx - x⁺ᵀPx⁺``."""
    return np.block([[P - A.T @ P @ A, -A.T @ P @ B], [-B.T @ P @ A, -B.T @ P @ B]])


def indefinite_storage(bound: float = 10.0) -> EconomicOCP:
    """A linear-quadratic model that is strictly dissipative only with an indefinite storage.

    Parameters
    ----------
    bound : float
        Box ``[-bound, bound]`` on states and input (inactive at the optimum).

    Notes
    -----
    ``x⁺ = Ax + Bu`` and ``ℓ(z) = ½zᵀ(M - rot(P))z + hᵀz`` with ``M ≻ 0``, the
    indefinite ``P`` of :data:`INDEFINITE_STORAGE_DATA` and
    ``rot(P)`` of :func:`rotation_matrix`.  The storage ``½xᵀPx`` rotates the
    Hessian ``W = M - rot(P)`` to ``W̃(P) = M ≻ 0``: strictly dissipative,
    with an indefinite storage.  On the steady-state manifold
    ``zᵀrot(P)z = 0``, so the SOP is ``min ½zᵀMz + hᵀz`` s.t. ``x = Ax + Bu``,
    strictly convex.  Scheme (i) fixes ``x_N``, so its rotated LQ-OCP is
    convex for every ``N``; in schemes (ii)/(iii) the terminal term
    ``-½x_NᵀPx_N`` left over by the rotation makes it non-convex (for this
    data at every ``N``, ``N = 1`` included), and no storage ``P ⪰ 0`` exists.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.indefinite_storage()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> round(lq.quadratic_storage(lqa, psd=False).margin, 3)       # scaled: box [-10, 10], ‖W̃‖ = 1
    0.141
    >>> round(lq.quadratic_storage(lqa, psd=False, scaled=False).margin, 3)   # in the model's units
    0.477
    """
    d = INDEFINITE_STORAGE_DATA
    A, B, hv = d["A"], d["B"], d["h"]
    H = d["M"] - rotation_matrix(A, B, d["P"])

    def dynamics(x, u):
        return A @ x + B @ u

    def stage_cost(x, u):
        import casadi as ca

        z = ca.vertcat(x, u)
        return 0.5 * ca.mtimes([z.T, H, z]) + ca.mtimes(hv.reshape(1, -1), z)

    return EconomicOCP(dynamics, stage_cost, nx=2, nu=1, x_bounds=([-bound] * 2, [bound] * 2),
                       u_bounds=([-bound], [bound]), name="indefinite-storage")


def active_indefinite(u2_max: float = 1.0) -> EconomicOCP:
    """An optimum on an input bound, with ``W`` indefinite everywhere but positive definite on the critical cone.

    Notes
    -----
    ``x⁺ = 0.5x + u_1``, ``ℓ = (x - 2)² + u_1² - ½u_2² - u_2``, ``|u_i| <= 1``
    (``u_2 <= u2_max``).  The steady state ``x = 2u_1`` gives
    ``x̄ = 1.6``, ``ū_1 = 0.8`` as in :func:`bound_active` without the bound,
    and ``ℓ`` in ``u_2`` is concave, minimal on ``[-1, u2_max]`` at the upper
    bound: ``ū_2 = u2_max`` with ``μ̄ = u2_max + 1 > 0`` (strict
    complementarity).  ``λ̄ = 4(x̄ - 2) = -1.6``.  ``W = diag(2, 2, -1)``:
    ``u_2`` does not enter the dynamics, so no storage changes its ``-1`` and
    ``W̃(P)`` is indefinite for every ``P``; on the critical cone
    ``Δu_2 = 0`` the rotated Hessian is ``diag(2, 2) + rot(P)`` restricted,
    positive definite for ``P = 0``.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.active_indefinite()
    >>> ss = lq.solve_steady_state(prob)
    >>> print(ss.x, ss.u)
    [1.6] [0.8 1. ]
    """

    def dynamics(x, u):
        return 0.5 * x + u[0]

    def stage_cost(x, u):
        return (x[0] - 2) ** 2 + u[0] ** 2 - 0.5 * u[1] ** 2 - u[1]

    return EconomicOCP(dynamics, stage_cost, nx=1, nu=2, x_bounds=([-10.0], [10.0]),
                       u_bounds=([-1.0, -1.0], [1.0, u2_max]), name="active-indefinite")
