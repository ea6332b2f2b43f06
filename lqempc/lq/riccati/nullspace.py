"""The stage-wise (Riccati) recursion of the LQ-OCP on its equality set.

One backward pass over the horizon gives, in ``O(N (n_x + n_u)³)`` work,

- the inertia of the reduced Hessian of the LQ-OCP (its Hessian on the
  null space of the equality constraints ``Δx_0 = 0``, dynamics and, in
  scheme (i), ``Δx_N = 0``): the LQ-OCP is strictly convex on its feasible
  set iff every stage pivot is positive definite;
- the set of initial states from which ``Δx_N = 0`` is reachable in ``N``
  steps (scheme (i));
- the receding-horizon feedback ``Δu_0 = K Δx̂ + k`` of the LQ-OCP without
  inequality constraints.

Written by hand because no library offers it: SciPy has no sparse LDLᵀ with
inertia, and python-control's Riccati solvers (``dlqr``, ``dare``) solve the
infinite-horizon equation with a definite input weight, not the
finite-horizon recursion with an indefinite stage Hessian and a terminal
equality constraint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..approximation import LQApproximation
from ...model.problem import Scheme, as_scheme, check_horizon

__all__ = ["RiccatiResult", "riccati_recursion", "recursion_for", "PIVOT_RTOL", "RANK_RTOL"]

#: a pivot eigenvalue counts as zero when |e| <= PIVOT_RTOL·max(1, ‖W‖₂)
PIVOT_RTOL = 1e-9
#: relative rank tolerance of the terminal-constraint propagation
RANK_RTOL = 1e-10


@dataclass(frozen=True)
class RiccatiResult:
    """Outcome of :func:`riccati_recursion`.

    Attributes
    ----------
    scheme : Scheme
    N : int
    pivot_eigenvalues : tuple of ndarray
        Eigenvalues of the stage pivots, stage ``0`` first (empty arrays where
        the terminal constraint leaves no free input at that stage).
    n_negative, n_zero : int
        Negative and zero eigenvalues of the reduced Hessian, counted exactly
        also where a pivot is singular (see ``n_coupled``).
    dim : int
        Dimension of the null space of the equality constraints.
    reach_constraints : ndarray, shape (m, nx)
        Orthonormal rows ``D₀``: ``Δx_N = 0`` is reachable from ``Δx̂`` iff
        ``D₀ Δx̂ = 0`` (``m = 0``: from every ``x̂``; schemes ii/iii: always 0).
    K, k : ndarray
        Stage-0 feedback ``Δu_0 = K Δx̂ + k`` (the stationary point; a
        minimiser only when ``strictly_convex``).
    tolerance : float
        Absolute threshold used for zero pivots.
    gains : tuple of (ndarray, ndarray)
        ``(K_k, k_k)`` of every stage, ``k = 0..N-1``: ``Δu_k = K_k Δx_k + k_k``.
    n_coupled : int
        Zero pivot directions coupled to the earlier stages: each makes one
        negative and one positive eigenvalue of the reduced Hessian (a
        hyperbolic pair), so that ``n_negative`` counts them although no pivot
        eigenvalue is negative.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> rr = lq.riccati_recursion(lqa, 10, "i")
    >>> rr.strictly_convex, rr.feasible_everywhere, rr.dim
    (True, False, 9)
    >>> rr.reachable_basis().shape       # x_N = x̄ is reachable from a line only
    (2, 1)
    """

    scheme: Scheme
    N: int
    pivot_eigenvalues: tuple
    n_negative: int
    n_zero: int
    dim: int
    reach_constraints: np.ndarray
    K: np.ndarray
    k: np.ndarray
    tolerance: float
    gains: tuple = ()
    n_coupled: int = 0

    @property
    def strictly_convex(self) -> bool:
        """The reduced Hessian is positive definite."""
        return self.n_negative == 0 and self.n_zero == 0

    @property
    def min_pivot(self) -> float:
        vals = [float(e.min()) for e in self.pivot_eigenvalues if e.size]
        return min(vals) if vals else float("inf")

    @property
    def feasible_everywhere(self) -> bool:
        """Scheme (i): ``x_N = x̄`` is reachable (to first order) from every ``x̂``."""
        return self.reach_constraints.shape[0] == 0

    def reachable_basis(self) -> np.ndarray:
        """Orthonormal basis (columns) of ``{Δx̂ : D₀ Δx̂ = 0}``."""
        D = self.reach_constraints
        nx = D.shape[1]
        if D.shape[0] == 0:
            return np.eye(nx)
        _, sv, vt = np.linalg.svd(D)
        return vt[D.shape[0]:].T


def _split_range(G: np.ndarray, rtol: float):
    """SVD split of ``G`` (r × nu): range/left-null bases and right range/null bases."""
    U, sv, Vt = np.linalg.svd(G, full_matrices=True)
    rank = int((sv > rtol * max(1.0, sv.max() if sv.size else 0.0)).sum())
    return U[:, :rank], U[:, rank:], Vt[:rank].T, Vt[rank:].T, sv[:rank]


def _orthonormal_rows(M: np.ndarray, rtol: float) -> np.ndarray:
    if M.shape[0] == 0:
        return M
    _, sv, Vt = np.linalg.svd(M, full_matrices=False)
    rank = int((sv > rtol * max(1.0, sv.max())).sum())
    return Vt[:rank]


def _add_rows(D: np.ndarray, M: np.ndarray, atol: float) -> np.ndarray:
    """Orthonormal rows spanning ``D`` (orthonormal) and the part of ``M`` outside its row space.

    A row of ``M`` counts where it exceeds ``atol`` off the row space of ``D``: the coupling of a zero
    pivot to the state then makes an eigenvalue of the reduced Hessian of size about ``‖m‖²/‖W‖`` of
    either sign, and ``atol = √(tol·‖W‖)`` is where that exceeds the pivots' zero tolerance.
    """
    if M.shape[0] == 0:
        return D
    Mp = M - (M @ D.T) @ D if D.shape[0] else M
    _, sv, Vt = np.linalg.svd(Mp, full_matrices=False)
    new = Vt[:int((sv > atol).sum())]
    return np.vstack([D, new]) if new.shape[0] else D


@dataclass(frozen=True)
class _Stage:
    """One stage of the null-space recursion: ``u = K0 x + T v``, the pivot ``Hvv`` and its neighbours."""

    K0: np.ndarray
    T: np.ndarray
    D_next: np.ndarray
    Hvv: np.ndarray
    Hvx: np.ndarray
    Hxx: np.ndarray
    gv: np.ndarray
    gx: np.ndarray

    def eigen(self) -> tuple:
        """Eigenvalues and eigenvectors of the pivot (a 1×1 pivot without LAPACK)."""
        m = self.T.shape[1]
        if m == 1:
            return self.Hvv.reshape(1).copy(), np.ones((1, 1))
        if m == 0:
            return np.zeros(0), np.zeros((0, 0))
        return np.linalg.eigh(0.5 * (self.Hvv + self.Hvv.T))


def rank_rtol(lqa: LQApproximation) -> float:
    """The relative rank tolerance for ``lqa``: :data:`RANK_RTOL`, or ten times the accuracy of its
    derivatives where that is larger (an adaptive integrator's Jacobians: a singular value at their
    noise level is no rank)."""
    return max(RANK_RTOL, 10.0 * float(getattr(lqa, "derivative_rtol", 0.0)))


def _stage(lqa: LQApproximation, D: np.ndarray, P: np.ndarray, p: np.ndarray) -> _Stage:
    """The stage problem in ``(x, v)`` given the cost-to-go ``(P, p)`` valid on ``{D x⁺ = 0}``."""
    A, B, W, w, nx, nu = lqa.A, lqa.B, lqa.W, lqa.w, lqa.nx, lqa.nu
    if D.shape[0]:
        rt = rank_rtol(lqa)
        U1, U2, V1, T, sv = _split_range(D @ B, rt)
        K0 = -V1 @ ((U1.T @ D @ A) / sv[:, None])
        D_next = _orthonormal_rows(U2.T @ D @ A, rt)
        Ex = np.vstack([np.eye(nx), K0])
        Ev = np.vstack([np.zeros((nx, T.shape[1])), T])
        Ax, Bv = A + B @ K0, B @ T
        return _Stage(K0, T, D_next, Ev.T @ W @ Ev + Bv.T @ P @ Bv, Ev.T @ W @ Ex + Bv.T @ P @ Ax,
                      Ex.T @ W @ Ex + Ax.T @ P @ Ax, Ev.T @ w + Bv.T @ p, Ex.T @ w + Ax.T @ p)
    # no constraint left to propagate: K0 = 0, T = I, the textbook recursion
    Q, S, R, q, r = W[:nx, :nx], W[nx:, :nx], W[nx:, nx:], w[:nx], w[nx:]
    PA, PB = P @ A, P @ B
    return _Stage(np.zeros((nu, nx)), np.eye(nu), D, R + B.T @ PB, S + B.T @ PA, Q + A.T @ PA,
                  r + B.T @ p, q + A.T @ p)


def recursion_for(lqa: LQApproximation, N: int, scheme) -> RiccatiResult:
    """:func:`riccati_recursion`, computed once per ``(lqa, N, scheme)`` (:mod:`lqempc.core.cache`)."""
    from ...core.cache import cached, make_key

    N, s = check_horizon(N), as_scheme(scheme)
    return cached(lqa, make_key("RiccatiRecursion", N=N, scheme=s), lambda: riccati_recursion(lqa, N, s),
                  "RiccatiRecursion")


def riccati_recursion(lqa: LQApproximation, N: int, scheme) -> RiccatiResult:
    r"""Backward recursion of the LQ-OCP (the paper's equation (8)) without inequalities.

    Parameters
    ----------
    lqa : LQApproximation
    N : int
    scheme : Scheme or {"i", "ii", "iii"}

    Returns
    -------
    RiccatiResult

    Notes
    -----
    The cost-to-go :math:`V_{k+1}(x) = \tfrac12 x^\top P_{k+1} x + p_{k+1}^\top x`
    is valid on the subspace :math:`\{D_{k+1} x = 0\}` of states from which
    the remaining constraints can be met (:math:`D_N = I` in scheme (i), empty
    otherwise).  At stage :math:`k`, the SVD
    :math:`D_{k+1}B = U_1 \Sigma V_1^\top` splits the requirement
    :math:`D_{k+1}(Ax + Bu) = 0` into

    .. math:: u = K_0 x + T v, \qquad K_0 = -V_1 \Sigma^{-1} U_1^\top D_{k+1} A,

    with :math:`T` an orthonormal basis of :math:`\ker D_{k+1}B` and a free
    :math:`v`, plus the new state constraint :math:`U_2^\top D_{k+1} A x = 0`
    (rows of :math:`D_k`).  With :math:`z = E_x x + E_v v` and
    :math:`x^+ = A_x x + B_v v` the stage problem has the pivot

    .. math:: H_{vv} = E_v^\top W E_v + B_v^\top P_{k+1} B_v, \qquad
              P_k = H_{xx} - H_{vx}^\top H_{vv}^{-1} H_{vx}.

    The parametrisation by :math:`(v_0, \dots, v_{N-1})` is one-to-one onto
    the null space of the equality constraints, and eliminating :math:`v`
    stage by stage is a congruence (block :math:`LDL^\top`), so the reduced
    Hessian is positive definite iff every :math:`H_{vv}` is, and its inertia
    is the sum of the pivots' inertias as long as no pivot is singular.

    A singular pivot (a singular OCP: the input enters ``f`` and ``ℓ``
    linearly, ``R = 0``) is not the end of the count.  In the eigenbasis of
    :math:`H_{vv}` its zero directions :math:`b` enter the stage problem only
    as :math:`b^\top M x` with :math:`M = V_0^\top H_{vx}`.  With the earlier
    variables :math:`y` and :math:`x_k = L y`, the reduced Hessian is congruent
    to :math:`\begin{bmatrix} G & (ML)^\top \\ ML & 0 \end{bmatrix}` plus the
    regular pivots, and by Gould's theorem its inertia is
    :math:`\operatorname{In}(Z^\top G Z) + (r, r, z - r)` with :math:`z` the
    zero directions, :math:`r = \operatorname{rank}(ML)` and :math:`Z` a basis
    of :math:`\ker ML`.  So the rows :math:`M x = 0` join :math:`D` as a
    constraint on the earlier stages (a row counts where its part outside the
    rows of :math:`D` exceeds :math:`\sqrt{\mathrm{tol}\,\|W\|}`, where the
    pair's eigenvalue :math:`\approx -\|m\|^2/\|W\|` exceeds the zero
    tolerance), the recursion continues on the rest, and :math:`\sum r` is the
    number of variables the added rows remove: every coupled zero direction is
    one negative and one positive eigenvalue, an uncoupled one a zero.
    Example: at ``N = 2`` with ``nx = nu = 1`` and ``R = 0`` the reduced Hessian
    of scheme (ii) is ``[[Q B², S B], [S B, 0]]``, indefinite iff ``S B ≠ 0``.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> rr = lq.riccati_recursion(lqa, 10, "iii")
    >>> rr.strictly_convex, rr.n_negative, round(rr.min_pivot, 4)
    (True, 0, 0.1997)
    """
    N = check_horizon(N)
    s = as_scheme(scheme)
    nx, nu = lqa.nx, lqa.nu
    scale = max(1.0, float(np.linalg.norm(lqa.W, 2)))
    tol = PIVOT_RTOL * scale
    P, p = (a.astype(float) for a in lqa.terminal_cost(s))
    D = np.eye(nx) if s is Scheme.TERMINAL_EQUALITY else np.zeros((0, nx))
    D_reach, dim = D, 0  # the terminal constraint alone: reachability and the reduced Hessian's size
    pivots, n_neg, n_nonzero, n_null = [], 0, 0, 0
    K, kff = np.zeros((nu, nx)), np.zeros(nu)
    gains = []
    for _ in range(N):
        if D_reach.shape[0]:
            _, U2r, _, Tr, _ = _split_range(D_reach @ lqa.B, rank_rtol(lqa))
            D_reach = _orthonormal_rows(U2r.T @ D_reach @ lqa.A, rank_rtol(lqa))
            dim += Tr.shape[1]
        else:
            dim += nu
        st = _stage(lqa, D, P, p)
        e, V = st.eigen()
        pivots.append(e)
        zero = np.abs(e) <= tol
        n_neg += int((e < -tol).sum())
        n_nonzero += int((~zero).sum())
        n_null += int(zero.sum())
        # zero pivot directions b couple to the state only linearly, b^T M x: M x = 0 is then a constraint
        # on the earlier stages (Gould's inertia theorem below), propagated like the terminal constraint
        M = V[:, zero].T @ st.Hvx
        D_next = _add_rows(st.D_next, M, np.sqrt(tol * scale))
        inv = np.where(zero, 0.0, 1.0 / np.where(zero, 1.0, e))
        sol = (V * inv) @ (V.T @ np.hstack([st.Hvx, st.gv[:, None]])) if e.size else np.zeros((0, nx + 1))
        Kv, kv = -sol[:, :nx], -sol[:, nx]
        P = st.Hxx + st.Hvx.T @ Kv
        P = 0.5 * (P + P.T)
        p = st.gx + st.Hvx.T @ kv
        K, kff = st.K0 + st.T @ Kv, st.T @ kv
        gains.append((K, kff))
        D = D_next
    # Gould's theorem, stage by stage: In(reduced Hessian) = In(pivots) + (r, r, z - r), with z the zero
    # pivots and r the rank their coupling rows impose on the earlier variables; Σr is what the added
    # rows removed from the parametrisation
    r = min(max(dim - n_nonzero - n_null, 0), n_null)
    return RiccatiResult(scheme=s, N=N, pivot_eigenvalues=tuple(reversed(pivots)), n_negative=n_neg + r,
                         n_zero=n_null - r, dim=dim, reach_constraints=D_reach, K=K, k=kff, tolerance=tol,
                         gains=tuple(reversed(gains)), n_coupled=r)
