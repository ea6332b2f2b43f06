"""The one place where solver multipliers are mapped to lqempc's convention.

lqempc's Lagrangian (the paper's eq. (6); README, "Multiplier convention") is ``ℓ + λ_{k+1}ᵀ(f - x_{k+1}) +
λ_0ᵀ(x̂ - x_0) + μᵀ g`` with the stacked ``g`` of :class:`EconomicOCP`.
CasADi's is ``f + lam_gᵀ g + lam_xᵀ x`` with ``lam_x > 0`` at an active
upper bound and ``< 0`` at an active lower bound; OSQP's is
``½xᵀPx + qᵀx + yᵀAx`` with the same sign rule; Clarabel's is
``½xᵀPx + qᵀx + zᵀ(Ax - b)`` with ``z >= 0`` on the non-negative cone.
"""

from __future__ import annotations

import numpy as np

__all__ = ["bound_multipliers", "split_two_sided", "merge_two_sided", "unrotate_adjoints", "rotate_adjoints"]


def split_two_sided(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split a two-sided multiplier (``> 0`` upper active, ``< 0`` lower) into ``(μ_ub, μ_lb) >= 0``."""
    y = np.asarray(y, dtype=float)
    return np.maximum(y, 0.0), np.maximum(-y, 0.0)


def merge_two_sided(mu_ub: np.ndarray, mu_lb: np.ndarray) -> np.ndarray:
    """Inverse of :func:`split_two_sided`: ``y = μ_ub - μ_lb``."""
    return np.asarray(mu_ub, float) - np.asarray(mu_lb, float)


def bound_multipliers(lam_x: np.ndarray, lam_u: np.ndarray) -> np.ndarray:
    """Rows ``[x<=ub, x>=lb, u<=ub, u>=lb]`` of ``μ`` from two-sided bound multipliers."""
    xu, xl = split_two_sided(lam_x)
    uu, ul = split_two_sided(lam_u)
    return np.concatenate([xu, xl, uu, ul])


def unrotate_adjoints(lam_rot: np.ndarray, dX: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Adjoints of the original problem from those of the storage-rotated one.

    A rotation by ``½ΔxᵀPΔx`` (see :mod:`lqempc.lq.qp.solver` and :class:`lqempc.OCPSolver`)
    shifts the adjoints by the storage gradient: ``λ_k = λ̃_k - P Δx_k``,
    ``k = 0..N``; ``μ`` and ``ν`` are unchanged.
    """
    return np.asarray(lam_rot, float) - np.asarray(dX, float) @ np.asarray(P, float).T


def rotate_adjoints(lam: np.ndarray, dX: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Inverse of :func:`unrotate_adjoints`: ``λ̃_k = λ_k + P Δx_k``."""
    return np.asarray(lam, float) + np.asarray(dX, float) @ np.asarray(P, float).T
