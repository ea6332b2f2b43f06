"""Convexity of the LQ-OCP per (scheme, N): the exact test.

The LQ-OCP (the paper's eq. (8)) has a unique solution iff its Hessian is positive
definite on the null space of its equality constraints (initial state,
dynamics and, in scheme (i), ``Δx_N = 0``): the *reduced Hessian*.  This
depends on the scheme and on ``N``, not on the model alone, and is decided
exactly (in ``O(N)`` work) by the inertia of the stage pivots of
:func:`lqempc.lq.riccati.riccati_recursion`.  A quadratic storage with
``W̃(P) ⪰ 0`` is only a sufficient condition.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import scipy.sparse as sp

from .approximation import LQApproximation
from ..model.problem import Scheme, as_scheme, check_horizon
from ..core.results import Result
from ..core.wording import plural
from .riccati.nullspace import recursion_for

__all__ = ["Convexity", "lq_ocp_convexity", "equality_qp_data", "dense_reduced_hessian", "DENSE_LIMIT"]

#: the evidence eigenvalue is computed densely up to this many variables
DENSE_LIMIT = 800


@dataclass(frozen=True)
class Convexity(Result):
    """Verdict on the convexity of one LQ-OCP.

    Attributes
    ----------
    scheme : Scheme
    N : int
    strictly_convex : bool
        Reduced Hessian positive definite (exact, from the Riccati pivots).
    convex : bool
        Reduced Hessian positive semidefinite (no negative pivot).
    n_negative, n_zero, dim : int
        Negative and zero eigenvalues of the reduced Hessian, and its size.
    min_pivot : float
        Smallest Riccati pivot eigenvalue (same sign as the smallest
        reduced-Hessian eigenvalue).
    min_eigenvalue : float or None
        Smallest eigenvalue of ``ZᵀHZ`` with ``Z`` an orthonormal null-space
        basis, computed densely for problems of up to :data:`DENSE_LIMIT`
        variables (``None`` above).
    feasible_everywhere : bool
        Scheme (i): ``x_N = x̄`` reachable to first order from every ``x̂``.
    n_coupled : int
        Zero pivots coupled to the earlier stages (a singular OCP, ``R = 0``):
        each is one negative and one positive eigenvalue of the reduced
        Hessian although no pivot is negative
        (:class:`lqempc.lq.riccati.RiccatiResult`).
    inertia : str
        What decided the counts: ``"Riccati pivots"``, or ``"dense eigenvalues"`` where the
        problem is small enough for the dense, backward-stable test and the pivots disagreed with
        it (a nearly uncontrollable terminal constraint makes the null-space recursion lose digits).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.indefinite_storage()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> lq.lq_ocp_convexity(lqa, 6, "i").strictly_convex, lq.lq_ocp_convexity(lqa, 6, "ii").strictly_convex
    (True, False)
    """

    scheme: Scheme
    N: int
    strictly_convex: bool
    convex: bool
    n_negative: int
    n_zero: int
    dim: int
    min_pivot: float
    min_eigenvalue: Optional[float]
    feasible_everywhere: bool = True
    n_coupled: int = 0
    inertia: str = "Riccati pivots"

    def evidence(self) -> str:
        """``"reduced Hessian eigenvalue -0.31"`` (or the Riccati pivot when not computed)."""
        if self.min_eigenvalue is not None:
            dense = ("; inertia from the dense eigenvalues, the Riccati pivots having lost digits"
                     if self.inertia == "dense eigenvalues" else "")
            if self.convex and self.min_eigenvalue < 0:  # round-off of a zero eigenvalue, counted as zero
                return f"reduced Hessian eigenvalue {self.min_eigenvalue:.1g}, zero to round-off{dense}"
            return f"reduced Hessian eigenvalue {self.min_eigenvalue:.3g}{dense}"
        coupled = (f"; {plural(self.n_coupled, 'zero pivot')} coupled to the earlier stages, each a negative "
                   "and a positive eigenvalue" if self.n_coupled else "")
        return f"Riccati pivot {self.min_pivot:.3g}, {plural(self.n_negative, 'negative eigenvalue')}{coupled}"

    def describe(self) -> str:
        word = ("strictly convex" if self.strictly_convex else
                "convex but not strictly" if self.convex else "not convex")
        return f"the LQ-OCP of scheme ({self.scheme.value}) with N = {self.N} is {word} ({self.evidence()})"


def lq_ocp_convexity(lqa: LQApproximation, N: int, scheme, *, eigenvalue: bool = True) -> Convexity:
    r"""Decide whether the LQ-OCP of ``(scheme, N)`` is strictly convex on its equality set.

    Parameters
    ----------
    lqa : LQApproximation
    N : int
    scheme : Scheme or str
    eigenvalue : bool
        Also compute the smallest reduced-Hessian eigenvalue densely (small
        problems only) as evidence for messages.

    Returns
    -------
    Convexity

    Notes
    -----
    The LQ-OCP has a unique solution iff its Hessian is positive definite on
    the null space :math:`\mathcal N` of its equality constraints (initial
    state, dynamics and, in scheme (i), :math:`x_N = \bar x`):
    :math:`Z^\top H Z \succ 0` for a basis :math:`Z` of :math:`\mathcal N`.
    The verdict is the inertia of the block :math:`LDL^\top` factorisation of
    this reduced Hessian that the Riccati recursion performs stage by stage
    (:func:`lqempc.riccati_recursion`), in :math:`O(N(n_x+n_u)^3)`, counted
    exactly also through singular pivots (Gould's theorem, see there).  It
    runs on the scaled data (:meth:`LQApproximation.scaled`): a diagonal
    change of units is a congruence of the reduced Hessian, which keeps its
    inertia, so the verdict does not depend on units while its zero
    tolerance is relative to a units-free ``‖W‖``.  ``min_eigenvalue`` is in
    the units of ``lqa``.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> print(lq.lq_ocp_convexity(lqa, 10, "ii").describe())
    the LQ-OCP of scheme (ii) with N = 10 is strictly convex (reduced Hessian eigenvalue 0.194)
    """
    N = check_horizon(N)
    s = as_scheme(scheme)
    rr = recursion_for(lqa.scaled(), N, s)  # inertia is invariant under the scaling's congruence
    n_var = (N + 1) * lqa.nx + N * lqa.nu
    ev = None
    counts, how = (rr.n_negative, rr.n_zero, rr.dim), "Riccati pivots"
    if eigenvalue and n_var <= DENSE_LIMIT:
        red = dense_reduced_hessian(lqa, N, s)
        ev = float(np.linalg.eigvalsh(red).min()) if red.size else float("inf")
        dense = _dense_inertia(lqa.scaled(), N, s, rr.tolerance)
        if dense != counts:  # the recursion lost digits (K0 = -(DB)⁺DA with DB nearly rank-deficient)
            counts, how = dense, "dense eigenvalues"
    n_neg, n_zero, dim = counts
    return Convexity(scheme=s, N=N, strictly_convex=n_neg == 0 and n_zero == 0, convex=n_neg == 0,
                     n_negative=n_neg, n_zero=n_zero, dim=dim, min_pivot=rr.min_pivot,
                     min_eigenvalue=ev, feasible_everywhere=rr.feasible_everywhere, n_coupled=rr.n_coupled,
                     inertia=how)


def _dense_inertia(lqs: LQApproximation, N: int, s: Scheme, tol: float) -> tuple:
    """``(n_negative, n_zero, dim)`` of ``ZᵀHZ`` on the scaled data, with the recursion's zero tolerance.

    An orthonormal null-space basis and a symmetric eigensolver are backward stable: the
    eigenvalues are those of a matrix within round-off of the reduced Hessian, whatever the
    conditioning of the dynamics, which the null-space recursion is not.
    """
    red = dense_reduced_hessian(lqs, N, s)
    w = np.linalg.eigvalsh(red) if red.size else np.zeros(0)
    return int((w < -tol).sum()), int((np.abs(w) <= tol).sum()), int(w.size)


def equality_qp_data(lqa: LQApproximation, N: int, scheme) -> tuple:
    """Hessian ``H`` and equality Jacobian ``E`` of the LQ-OCP in ``y = [Δx_0..Δx_N, Δu_0..Δu_{N-1}]``.

    Returns
    -------
    H : scipy.sparse.csr_matrix
        Block diagonal: ``W`` for every stage, ``V_f,xx = 0`` at the end.
    E : scipy.sparse.csr_matrix
        Rows ``Δx_0``, ``AΔx_k + BΔu_k - Δx_{k+1}`` and, in scheme (i), ``Δx_N``.
    """
    s = as_scheme(scheme)
    nx, nu = lqa.nx, lqa.nu
    nX = (N + 1) * nx
    perm = stage_permutation(nx, nu, N)  # stage order -> [X; U] order
    blocks = [lqa.W] * N + [lqa.terminal_cost(s)[0]]
    Hs = repeated_block_diag(blocks)
    Pm = sp.csr_matrix((np.ones(perm.size), (perm, np.arange(perm.size))), shape=(perm.size, perm.size))
    H = (Pm @ Hs @ Pm.T).tocsr()
    rows = [sp.hstack([sp.eye(nx), sp.csr_matrix((nx, nX - nx + N * nu))])]
    Ax = sp.kron(sp.eye(N), lqa.A)
    Ax = sp.hstack([Ax, sp.csr_matrix((N * nx, nx))]) - sp.hstack([sp.csr_matrix((N * nx, nx)), sp.eye(N * nx)])
    rows.append(sp.hstack([Ax, sp.kron(sp.eye(N), lqa.B)]))
    if s is Scheme.TERMINAL_EQUALITY:
        rows.append(sp.hstack([sp.csr_matrix((nx, N * nx)), sp.eye(nx), sp.csr_matrix((nx, N * nu))]))
    return H, sp.vstack(rows).tocsr()


def stage_permutation(nx: int, nu: int, N: int) -> np.ndarray:
    """Index map from the stage order ``[x_0, u_0, x_1, …, u_{N-1}, x_N]`` to ``[X; U]``."""
    nX = (N + 1) * nx
    k = np.arange(N)[:, None]
    stages = np.hstack([k * nx + np.arange(nx), nX + k * nu + np.arange(nu)])
    return np.concatenate([stages.ravel(), np.arange(N * nx, nX)])


def repeated_block_diag(blocks: list) -> "sp.csr_matrix":
    """``scipy.sparse.block_diag`` for a list in which most blocks are the same matrix.

    Runs of one (identical) block become a Kronecker product with an identity,
    so the assembly is vectorised (at N = 400 ``block_diag`` took 7 ms).
    """
    runs, i = [], 0
    while i < len(blocks):
        j = i + 1
        while j < len(blocks) and blocks[j] is blocks[i]:
            j += 1
        runs.append(sp.kron(sp.eye(j - i), blocks[i]) if j - i > 1 else sp.csr_matrix(blocks[i]))
        i = j
    return sp.block_diag(runs, format="csr")


def dense_reduced_hessian(lqa: LQApproximation, N: int, scheme) -> np.ndarray:
    """``ZᵀHZ`` with ``Z`` an orthonormal basis of ``ker E`` (dense; small problems only)."""
    from scipy.linalg import null_space

    from .riccati.nullspace import rank_rtol

    H, E = equality_qp_data(lqa, N, scheme)
    Z = null_space(E.toarray(), rcond=rank_rtol(lqa))
    red = Z.T @ H.toarray() @ Z
    return 0.5 * (red + red.T)
