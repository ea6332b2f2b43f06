"""An equivalent convex QP for every LQ-OCP that is convex on its feasible set.

OSQP and Clarabel accept only convex QPs, and the LQ-OCP's Hessian ``W`` is
indefinite for economic costs.  :func:`convexify` picks, in this order, the
first of three exact reformulations that applies, and verifies it:

1. **storage rotation** — add ``½Δx_kᵀPΔx_k - ½Δx_{k+1}ᵀPΔx_{k+1}`` to every
   stage (written in ``(Δx_k, Δu_k)``) and ``½Δx_NᵀPΔx_N`` at the end; the
   sum telescopes to the constant ``½Δx_0ᵀPΔx_0``.  Needs ``W̃(P) ⪰ 0`` and,
   in schemes (ii)/(iii), ``P ⪰ 0``; in scheme (i) ``Δx_N = 0`` is fixed and
   any symmetric ``P`` will do.  Adjoints map back as ``λ_k = λ̃_k - PΔx_k``.
2. **augmented Lagrangian (Finsler)** — add ``½ρ‖c(y)‖²`` for every equality
   constraint ``c(y) = 0`` (``Δx_0 - Δx̂``, ``AΔx_k + BΔu_k - Δx_{k+1}``,
   ``Δx_N`` in (i)).  By Finsler's lemma ``H + ρEᵀE ≻ 0`` for some ``ρ`` iff
   the reduced Hessian is positive definite; ``ρ`` is increased until a
   banded Cholesky factorisation succeeds.  The added term and its gradient
   ``ρEᵀc`` vanish on the feasible set, so primal and dual solutions are
   unchanged (identity map).
3. **critical cone** — when constraints are active at the optimal steady
   state with strict complementarity and ``W̃(P)`` is positive definite only
   on their critical cone, add ``½f‖Ĉ Δz_k‖²`` for those rows (and
   ``½ρ₀‖Δx_0 - Δx̂‖²``).  Both terms and their gradients vanish while the
   rows stay active, so the solution is the LQ-OCP's exactly when they are
   active at every stage of it; :class:`lqempc.lq.qp.solver.LQOCPSolver` checks this
   after each solve and reports ``success=False`` otherwise.

A positive semidefinite ``W`` (a convex cost, or a linear one: an LP at every
horizon) needs none of them: it is the rotation with ``P = 0``.  Only LQ-OCPs
that none of these convexify are refused, with the reduced Hessian eigenvalue
as evidence.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .convexity import Convexity, equality_qp_data, lq_ocp_convexity, stage_permutation
from .dissipativity import QuadraticStorage, rotation_hessian, storage_for
from ..exceptions import NotConvexError, SolverError
from ..status import Status
from .approximation import LQApproximation
from ..model.problem import Scheme, as_scheme, check_horizon
from ..core.results import Result

__all__ = ["Convexification", "convexify", "stage_hessians", "KINDS"]

KINDS = ("rotation", "augmented-lagrangian", "critical-cone")
#: PSD tolerance on the verified Hessian blocks, relative to max(1, ‖W‖₂)
PSD_RTOL = 1e-9


@dataclass(frozen=True)
class Convexification(Result):
    """How an LQ-OCP is handed to a convex QP solver.

    Attributes
    ----------
    kind : {"rotation", "augmented-lagrangian", "critical-cone"}
    P : ndarray
        Storage of the rotation (zero for the augmented Lagrangian).
    rho : float
        Weight of ``½ρ‖c(y)‖²`` on the equality constraints (kind 2).
    rho0 : float
        Weight of ``½ρ₀‖Δx_0 - Δx̂‖²`` (kind 3).
    f : float
        Weight of ``½f‖Ĉ Δz_k‖²`` on the active rows (kind 3).
    active_rows : tuple of int
        Rows of ``g`` used by kind 3.
    convexity : Convexity
        The exact verdict on the LQ-OCP itself.
    storage : QuadraticStorage or None
    note : str

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> cv = lq.convexify(lqa, 10, "ii")
    >>> cv.kind, cv.exact_always
    ('rotation', True)
    """

    kind: str
    P: np.ndarray
    rho: float
    rho0: float
    f: float
    active_rows: tuple
    convexity: Convexity
    storage: Optional[QuadraticStorage]
    note: str

    @property
    def exact_always(self) -> bool:
        """Kinds 1 and 2 are exact for every ``x̂``; kind 3 while the rows stay active."""
        return self.kind != "critical-cone"


def _scale(lqa: LQApproximation) -> float:
    return max(1.0, float(np.linalg.norm(lqa.W, 2)))


def _psd(M: np.ndarray, tol: float) -> bool:
    return M.size == 0 or float(np.linalg.eigvalsh(0.5 * (M + M.T)).min()) >= -tol


def _rotation(lqa, scheme, storage) -> Optional[Convexification]:
    te = scheme is Scheme.TERMINAL_EQUALITY
    st = storage if storage is not None else storage_for(lqa, psd=not te)
    if not st.success or st.P is None or st.active_rows:
        return None
    tol = PSD_RTOL * _scale(lqa)
    if not _psd(rotation_hessian(lqa, st.P), tol) or (not te and not _psd(st.P, tol)):
        return None
    return st


def _pd_banded(H_stage: sp.spmatrix, bw: int) -> bool:
    """Positive definiteness of a banded symmetric matrix by Cholesky (``O(n bw²)``)."""
    n = H_stage.shape[0]
    H = sp.triu(H_stage.tocsr()).tocoo()
    ab = np.zeros((bw + 1, n))
    ab[bw + H.row - H.col, H.col] = H.data
    try:
        sla.cholesky_banded(ab, lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        return False
    return True


def _finsler_rho(lqa, N, scheme) -> Optional[float]:
    """Smallest tried ``ρ = s·10^j`` with ``H + ρEᵀE ≻ 0`` (verified by banded Cholesky)."""
    H, E = equality_qp_data(lqa, N, scheme)
    perm = stage_permutation(lqa.nx, lqa.nu, N)
    EtE = (E.T @ E).tocsr()
    Hs, Gs = H[perm][:, perm], EtE[perm][:, perm]
    bw = 2 * lqa.nx + lqa.nu
    s = _scale(lqa)
    for j in range(13):
        rho = s * 10.0 ** j
        if _pd_banded(Hs + rho * Gs, bw):
            return rho
    return None


def stage_hessians(lqa: LQApproximation, P: np.ndarray, f: float = 0.0, rho0: float = 0.0,
                   active=()) -> tuple[np.ndarray, np.ndarray]:
    """Stage Hessians ``(W_0, W_k)`` of the rotated QP, with the critical-cone terms when ``f > 0``.

    ``W_k = W̃(P) + f ĈᵀĈ`` (``Ĉ`` the active rows of ``[C D]``); stage 0 has
    no state-bound rows (``x_0`` is fixed) and gets ``ρ₀`` on its ``x``
    block instead.  The one place where these blocks are built, for their
    verification here and for the assembly in :class:`lqempc.lq.qp.solver.LQOCPSolver`.
    """
    nx = lqa.nx
    Wk = rotation_hessian(lqa, P)
    W0 = Wk.copy()
    if f:
        act = np.asarray(active, int)
        Ch = np.hstack([lqa.C, lqa.D])[act]
        Ch0 = Ch[act >= 2 * nx]  # x_0 is fixed: no state-bound rows at k = 0
        Wk = Wk + f * Ch.T @ Ch
        W0 = W0 + f * Ch0.T @ Ch0
        W0[:nx, :nx] += rho0 * np.eye(nx)
    return W0, Wk


def _critical_cone(lqa, N, scheme) -> Optional[tuple]:
    """``(storage, f, ρ₀)`` making every stage block of the cone-augmented rotation PSD."""
    act = lqa.active_rows()
    if act.size == 0 or not lqa.strictly_complementary(act):
        return None
    te = scheme is Scheme.TERMINAL_EQUALITY
    st = storage_for(lqa, psd=not te, active=act)
    if not st.success or st.P is None or st.margin <= 0:
        return None
    tol = PSD_RTOL * _scale(lqa)
    s = _scale(lqa)
    for j in range(13):
        f = s * 10.0 ** j
        if not _psd(stage_hessians(lqa, st.P, f, 0.0, act)[1], tol):
            continue
        for i in range(13):
            rho0 = s * 10.0 ** i
            if _psd(stage_hessians(lqa, st.P, f, rho0, act)[0], tol):
                return st, f, rho0
        return None
    return None


def convexify(lqa: LQApproximation, N: int, scheme: "Scheme | str",
              storage: Optional[QuadraticStorage] = None) -> Convexification:
    """Choose and verify an exact convex reformulation of the LQ-OCP (module docstring).

    Raises
    ------
    SolverError
        When the LQ-OCP is not convex on its feasible set and no critical-cone
        reformulation applies; the message names the scheme, ``N`` and the
        smallest reduced-Hessian eigenvalue.

    Examples
    --------
    Scheme (i) of a model without a positive semidefinite storage is made
    convex by an indefinite rotation (its ``x_N`` is fixed):

    >>> import lqempc as lq
    >>> prob = lq.models.indefinite_storage()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> print(lq.convexify(lqa, 6, "i").note)
    storage rotation (margin 0.141)
    """
    N, scheme = check_horizon(N), as_scheme(scheme)
    conv = lq_ocp_convexity(lqa, N, scheme, eigenvalue=False)  # the evidence only when it is needed
    zero = np.zeros((lqa.nx, lqa.nx))
    if _psd(lqa.W, PSD_RTOL * _scale(lqa)):  # a linear cost (an LP), or a convex one: nothing to rotate
        return Convexification("rotation", zero, 0.0, 0.0, 0.0, (), conv, None,
                               "W is positive semidefinite: a convex QP as it stands (P = 0)")
    st = _rotation(lqa, scheme, storage)
    if st is not None:
        return Convexification("rotation", st.P, 0.0, 0.0, 0.0, (), conv, st,
                               f"storage rotation (margin {st.margin:.3g})")
    if conv.strictly_convex:
        rho = _finsler_rho(lqa, N, scheme)
        if rho is not None:
            return Convexification("augmented-lagrangian", zero, rho, 0.0, 0.0, (), conv, None,
                                   f"no convexifying storage; augmented Lagrangian with ρ = {rho:.3g}")
    conv = lq_ocp_convexity(lqa, N, scheme)
    cc = _critical_cone(lqa, N, scheme)
    if cc is not None:
        st, f, rho0 = cc
        return Convexification("critical-cone", st.P, 0.0, rho0, f, tuple(int(i) for i in st.active_rows),
                               conv, st, f"{conv.describe()}; convexified on the critical cone of the "
                               f"active rows {list(st.active_rows)} (margin {st.margin:.3g}), exact while "
                               "they stay active")
    if conv.strictly_convex:
        raise SolverError(f"{conv.describe()}, but no augmented-Lagrangian weight up to 1e12 made its "
                          "Hessian numerically positive definite", Status.FAILED)
    raise NotConvexError(f"{conv.describe()}: OSQP and Clarabel accept only convex QPs", Status.NOT_CONVEX)
