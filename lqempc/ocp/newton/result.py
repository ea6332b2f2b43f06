"""The outcome of a Newton–Riccati solve (a module of its own: the fused iterations return it too)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = ["NewtonResult"]


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of :meth:`RiccatiNewton.solve`, stage by stage.

    Attributes
    ----------
    success : bool
        A KKT point of the full OCP was found (working-set multipliers
        non-negative, every other row satisfied) and its reduced Hessian on
        the face is positive definite (a strict local minimiser).
    status : str
        ``"converged"``, or why the fast path gave up.
    X, U : ndarray
        States ``(N+1, nx)`` and inputs ``(N, nu)``.
    lam : ndarray, shape (N+1, nx)
        Adjoints in lqempc's convention (``λ_0`` of ``x̂ - x_0``).
    cost : float
    iterations : int
        Newton steps, over every working set tried.
    nu : ndarray or None
        Multiplier of ``x_N = x̄`` (scheme i).
    uN : ndarray or None
        The auxiliary ``u_N`` at which ``h(x_N, u_N) <= 0`` holds (models with ``h``).
    mu : ndarray or None
        ``μ_k >= 0`` for the rows of ``g`` (order of :meth:`EconomicOCP.g_names`).
    active : ndarray of bool or None
        The final working set, ``(N+1, ng)``.
    """

    success: bool
    status: str
    X: np.ndarray
    U: np.ndarray
    lam: np.ndarray
    cost: float
    iterations: int
    nu: Optional[np.ndarray] = None
    uN: Optional[np.ndarray] = None
    mu: Optional[np.ndarray] = None
    active: Optional[np.ndarray] = None
