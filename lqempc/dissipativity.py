"""Local strict dissipativity via a quadratic storage function (an SDP).

A symmetric ``P`` rotates the LQ stage cost by the storage ``½ΔxᵀPΔx``:

.. math::

    \\tilde W(P) = W + \\begin{bmatrix} P - AᵀPA & -AᵀPB \\\\ -BᵀPA & -BᵀPB \\end{bmatrix}.

``W̃(P) ≻ 0`` is the quadratic (local) form of the strict dissipation
inequality eq. (DI_str) with storage ``λ̄ᵀx + ½ΔxᵀPΔx`` (Zanon, Gros & Diehl
2016); with ``P ⪰ 0`` as well, the rotated LQ-OCP is a convex QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lq import LQApproximation

__all__ = ["QuadraticStorage", "rotation_hessian", "quadratic_storage"]


@dataclass(frozen=True)
class QuadraticStorage:
    """Result of the storage SDP.

    Attributes
    ----------
    P : ndarray or None
        Storage matrix (``None`` when the SDP failed).
    margin : float
        Smallest eigenvalue of ``W̃(P)`` (recomputed with numpy, not the SDP's
        own value); ``> 0`` certifies local strict dissipativity.
    terminal_margin : float
        Smallest eigenvalue of ``P`` (terminal Hessian of the rotated QP).
    success : bool
        The SDP solver reported an optimal solution.
    status, solver : str
    """

    P: "np.ndarray | None"
    margin: float
    terminal_margin: float
    success: bool
    status: str
    solver: str = "CLARABEL"

    @property
    def strictly_dissipative(self) -> bool:
        return bool(self.success and self.margin > 0)

    @property
    def convexifies(self) -> bool:
        """``W̃(P) ⪰ 0`` and ``P ⪰ 0`` (up to 1e-9): the rotated LQ-OCP is convex."""
        return bool(self.success and self.margin > -1e-9 and self.terminal_margin > -1e-9)

    def to_dict(self) -> dict:
        return {"P": None if self.P is None else self.P.tolist(), "margin": self.margin,
                "terminal_margin": self.terminal_margin, "success": self.success,
                "status": self.status, "solver": self.solver}


def rotation_hessian(lqa: LQApproximation, P: np.ndarray) -> np.ndarray:
    """``W̃(P)``, the stage Hessian after rotation by ``½ΔxᵀPΔx``."""
    A, B = lqa.A, lqa.B
    M = np.block([[P - A.T @ P @ A, -A.T @ P @ B], [-B.T @ P @ A, -B.T @ P @ B]])
    W = lqa.W + M
    return 0.5 * (W + W.T)


def quadratic_storage(lqa: LQApproximation, *, psd: bool = True, p_bound: float = 1e4) -> QuadraticStorage:
    """Find ``P`` maximising the margin ``t`` with ``W̃(P) ⪰ t I`` (and ``P ⪰ 0``).

    Parameters
    ----------
    lqa : LQApproximation
    psd : bool
        Require ``P ⪰ 0``, which the rotated QP needs (its terminal Hessian is
        ``P``).  Local strict dissipativity itself needs only a symmetric
        ``P``: use ``psd=False`` to test it.
    p_bound : float
        Bound on the entries' size, ``-p_bound·I ⪯ P ⪯ p_bound·I`` keeps the SDP
        bounded; the margin is scale-free only up to it.

    Returns
    -------
    QuadraticStorage

    Notes
    -----
    Solved with cvxpy and Clarabel.  The margin is normalised by ``t <= 1``
    so that a strictly feasible ``P`` is not pushed to huge norms; the
    reported margin is the smallest eigenvalue of ``W̃(P)`` recomputed in
    numpy at the returned ``P``.
    """
    import cvxpy as cp

    nx = lqa.nx
    P = cp.Variable((nx, nx), symmetric=True)
    t = cp.Variable()
    A, B = lqa.A, lqa.B
    M = cp.bmat([[P - A.T @ P @ A, -A.T @ P @ B], [-B.T @ P @ A, -B.T @ P @ B]])
    Wt = lqa.W + M
    Wt = 0.5 * (Wt + Wt.T)
    n = Wt.shape[0]
    cons = [Wt >> t * np.eye(n), P << p_bound * np.eye(nx), P >> -p_bound * np.eye(nx), t <= 1.0]
    if psd:
        cons.append(P >> 0)
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return QuadraticStorage(None, float("nan"), float("nan"), False, f"solver error: {exc}")
    status = str(prob.status)
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or P.value is None:
        return QuadraticStorage(None, float("nan"), float("nan"), False, status)
    Pv = 0.5 * (P.value + P.value.T)
    margin = float(np.linalg.eigvalsh(rotation_hessian(lqa, Pv)).min())
    tmargin = float(np.linalg.eigvalsh(Pv).min())
    return QuadraticStorage(Pv, margin, tmargin, status == cp.OPTIMAL, status)
