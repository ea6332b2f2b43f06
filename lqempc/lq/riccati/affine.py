r"""The LQ-OCP's solution without active inequalities as an affine map of the initial state (schemes (ii), (iii)).

Where no inequality is active, the solution of the LQ-OCP is affine in
:math:`\Delta\hat x`: the stage gains of one Riccati recursion give
:math:`\Delta x_k, \Delta u_k` and the Euler–Lagrange equations the adjoints.
:class:`AffineLQLaw` runs that recursion once per ``(lqa, N, scheme)``, on
the zero state and on the ``n_x`` unit states, and stacks the result as
matrices; a re-solve is then three matrix-vector products and one product for
the inequality rows, instead of ``2N`` Python-level stage updates
(measured on the paper's reactor, N = 20: 176 µs for the loops, the whole
:func:`lqempc.riccati_solution` 300 µs before, about 40 µs after, by
``python analysis/bench.py --section lq``).
"""

from __future__ import annotations

import numpy as np

from ..approximation import LQApproximation
from ...model.problem import Scheme
from .nullspace import recursion_for

__all__ = ["AffineLQLaw", "affine_law", "riccati_trajectory", "lq_cost", "inequality_rows"]


def riccati_trajectory(lqa: LQApproximation, dx0: np.ndarray, N: int, s: Scheme) -> tuple:
    """Schemes (ii), (iii): the trajectory from the stage gains, the adjoints from the Euler–Lagrange equations.

    Returns ``(dX, dU, lam)``; the caller has checked that the recursion is strictly convex.
    """
    rr = recursion_for(lqa, N, s)
    nx, nu = lqa.nx, lqa.nu
    dX, dU = np.zeros((N + 1, nx)), np.zeros((N, nu))
    dX[0] = dx0
    for k, (K, kk) in enumerate(rr.gains):
        dU[k] = K @ dX[k] + kk
        dX[k + 1] = lqa.A @ dX[k] + lqa.B @ dU[k]
    PN, pN = lqa.terminal_cost(s)
    lam = np.zeros((N + 1, nx))
    lam[N] = PN @ dX[N] + pN
    for k in range(N - 1, -1, -1):
        lam[k] = lqa.A.T @ lam[k + 1] + lqa.Q @ dX[k] + lqa.S @ dU[k] + lqa.q
    return dX, dU, lam


class AffineLQLaw:
    """``(ΔX, ΔU, λ)`` and the inequality rows of the LQ-OCP as affine maps of ``Δx̂`` (no row active).

    Parameters
    ----------
    lqa : LQApproximation
    N : int
    scheme : Scheme
        (ii) or (iii); the recursion must be strictly convex.
    """

    def __init__(self, lqa: LQApproximation, N: int, scheme: Scheme):
        nx = lqa.nx
        self.lqa, self.N, self.scheme = lqa, N, scheme
        self.strictly_convex = recursion_for(lqa, N, scheme).strictly_convex
        self.W, self.w = lqa.W, lqa.w
        self.PN, self.pN = lqa.terminal_cost(scheme)
        if not self.strictly_convex:  # no minimiser to map: riccati_solution refuses
            return
        runs = [riccati_trajectory(lqa, d, N, scheme) for d in np.vstack([np.zeros(nx), np.eye(nx)])]
        self._maps = []
        for part in range(3):  # dX, dU, lam: constant and the unit columns minus it
            c = runs[0][part].reshape(-1)
            M = np.column_stack([r[part].reshape(-1) - c for r in runs[1:]])
            self._maps.append((M, c, runs[0][part].shape))
        self._rows = self._row_map(runs)

    def _row_map(self, runs) -> tuple:
        """The finite inequality rows at every stage (``x_0`` fixed, no ``u_N``) as ``G Δx̂ + g``, and their scale."""
        g, scale = inequality_rows(self.lqa, runs[0][0], runs[0][1])
        cols = [inequality_rows(self.lqa, r[0], r[1])[0] - g for r in runs[1:]]
        return (np.column_stack(cols) if g.size else np.zeros((0, self.lqa.nx))), g, scale

    def __call__(self, dx0: np.ndarray) -> tuple:
        """``(ΔX, ΔU, λ)`` from ``Δx̂``."""
        return tuple((M @ dx0 + c).reshape(shape) for M, c, shape in self._maps)

    def cost(self, dX: np.ndarray, dU: np.ndarray) -> float:
        """The LQ-OCP's objective in deviation coordinates."""
        return lq_cost(self.W, self.w, self.PN, self.pN, dX, dU)

    def inactive(self, dx0: np.ndarray, dX: np.ndarray, dU: np.ndarray, tol: float) -> bool:
        """Every finite row strictly satisfied, with slack ``> tol·max(1, |bound|)``, and the result finite."""
        M, g, scale = self._rows
        worst = float(np.max(M @ dx0 + g + tol * scale, initial=-np.inf))
        return bool(worst < 0 and np.all(np.isfinite(dX)) and np.all(np.isfinite(dU)))


def inequality_rows(lqa: LQApproximation, dX: np.ndarray, dU: np.ndarray) -> tuple:
    """The LQ-OCP's finite inequality rows ``C Δx_k + D Δu_k + ḡ`` at every stage, stacked, and each row's scale
    ``max(1, |bound|)``; ``x_0`` is fixed (no state rows at ``k = 0``) and there is no ``u_N``."""
    nxr = 2 * lqa.nx
    finite = np.isfinite(lqa.g_bar)
    keep = np.tile(finite, (dU.shape[0], 1))
    keep[0, :nxr] = False
    G = dX[:-1] @ lqa.C.T + dU @ lqa.D.T + lqa.g_bar
    GN = dX[-1] @ lqa.C[:nxr].T + lqa.g_bar[:nxr]
    zs = np.maximum(1.0, np.abs(np.concatenate([lqa.x_bar, lqa.x_bar, lqa.u_bar, lqa.u_bar, np.zeros(lqa.h_rows)])))
    return (np.concatenate([G[keep], GN[finite[:nxr]]]),
            np.concatenate([np.tile(zs, (dU.shape[0], 1))[keep], zs[:nxr][finite[:nxr]]]))


def lq_cost(W, w, PN, pN, dX: np.ndarray, dU: np.ndarray) -> float:
    """``Σ ½Δzᵀ W Δz + wᵀΔz + ½Δx_Nᵀ P_N Δx_N + p_Nᵀ Δx_N``: the LQ-OCP's objective in deviation coordinates."""
    dZ = np.hstack([dX[:-1], dU])
    return float(0.5 * np.einsum("ki,ij,kj->", dZ, W, dZ) + (dZ @ w).sum() + 0.5 * dX[-1] @ PN @ dX[-1]
                 + pN @ dX[-1])


def affine_law(lqa: LQApproximation, N: int, scheme: Scheme) -> AffineLQLaw:
    """The :class:`AffineLQLaw` of ``(lqa, N, scheme)``, built once (:mod:`lqempc.core.cache`)."""
    from ...core.cache import cached, make_key

    return cached(lqa, make_key("AffineLQLaw", N=N, scheme=scheme), lambda: AffineLQLaw(lqa, N, scheme),
                  "AffineLQLaw")
