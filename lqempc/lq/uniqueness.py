"""Is the LQ-OCP's solution unique?  Its primal and its multipliers, decided at a solution.

A convex LQ-OCP that is not strictly convex (a linear cost, ``W = 0``: an LP at
every horizon; a singular input) can have a whole face of optimal points, and
then two correct solvers return different ones.  Comparing their trajectories
measures nothing; :func:`lqempc.compare_lq_nl` asks this module first, and
measures the distance of the nonlinear point from optimality in the LQ-OCP
instead (:func:`lq_kkt_error`), which is defined whatever the uniqueness.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .convexity import equality_qp_data
from .approximation import LQApproximation
from ..model.problem import Scheme, as_scheme
from ..core.results import Result

__all__ = ["Uniqueness", "lq_uniqueness", "lq_kkt_error", "UNIQUENESS_LIMIT"]

#: the dense test runs up to this many variables ((N+1)·nx + N·nu); above, uniqueness is not decided
UNIQUENESS_LIMIT = 600
#: a scaled row is active within this of its bound; a scaled multiplier above it is strongly active
ACTIVE_TOL = 1e-6


@dataclass(frozen=True)
class Uniqueness(Result):
    """Whether an LQ-OCP's solution and its multipliers are unique.

    Attributes
    ----------
    primal, dual : bool or None
        Unique primal solution; unique multipliers ``(λ, μ)``.  None where
        not decided (more than :data:`UNIQUENESS_LIMIT` variables).
    primal_directions, dual_directions : int
        Dimension of the subspace part of the cone of optimal directions (a
        lower bound of the solution set's dimension; 0 where unique).
    detail : str
    """

    primal: Optional[bool]
    dual: Optional[bool]
    primal_directions: int = 0
    dual_directions: int = 0
    detail: str = ""


def _null(M: np.ndarray, n: int, rtol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis of ``ker M`` (``M`` with ``n`` columns), rank relative to ``max(1, ‖M‖)``."""
    if M.shape[0] == 0:
        return np.eye(n)
    _, sv, vt = np.linalg.svd(M, full_matrices=True)
    rank = int((sv > rtol * max(1.0, sv.max() if sv.size else 0.0)).sum())
    return vt[rank:].T


def _orth(M: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis of the range of ``M``."""
    if M.size == 0:
        return np.zeros((M.shape[0], 0))
    u, sv, _ = np.linalg.svd(M, full_matrices=False)
    return u[:, :int((sv > rtol * max(1.0, sv.max())).sum())]


def _cone_trivial(M: np.ndarray, K: np.ndarray) -> bool:
    """``{v : M K v <= 0} = {0}``: no nonzero direction of ``span K`` keeps the rows ``M`` non-positive.

    By Stiemke's lemma the cone is ``{0}`` iff ``G = M K`` has full column rank and some ``y > 0`` has
    ``Gᵀy = 0``; the LP ``max t`` s.t. ``Gᵀy = 0``, ``y >= t``, ``Σy = 1`` decides the second part
    (SciPy's HiGHS).
    """
    from scipy.optimize import linprog

    G = M @ K
    if K.shape[1] == 0:
        return True
    if G.shape[0] == 0 or np.linalg.matrix_rank(G) < K.shape[1]:
        return False
    m = G.shape[0]
    c = np.zeros(m + 1)
    c[-1] = -1.0  # maximise t
    A_eq = np.vstack([np.hstack([G.T, np.zeros((G.shape[1], 1))]), np.hstack([np.ones((1, m)), [[0.0]]])])
    b_eq = np.concatenate([np.zeros(G.shape[1]), [1.0]])
    A_ub = np.hstack([-np.eye(m), np.ones((m, 1))])  # t - y_i <= 0
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(m), A_eq=A_eq, b_eq=b_eq,
                  bounds=[(0, None)] * m + [(None, None)], method="highs")
    return bool(res.status == 0 and -res.fun > 1e-9)


def _stage_rows(lqs: LQApproximation, N: int) -> tuple:
    """The inequality rows in ``y = [Δx_0..Δx_N, Δu_0..Δu_{N-1}]``: ``(G, (k, j) per row)``.

    Stage 0 has no state-bound rows (``x_0`` is fixed); stage ``N`` has the state-bound rows only (the
    path rows there hold an auxiliary ``u_N`` that is not a variable of the LQ-OCP).
    """
    nx, nu = lqs.nx, lqs.nu
    ng = lqs.C.shape[0]
    nX = (N + 1) * nx
    rows, idx = [], []
    for k in range(N + 1):
        for j in range(ng):
            if (k == 0 and j < 2 * nx) or (k == N and j >= 2 * nx):
                continue
            r = np.zeros(nX + N * nu)
            r[k * nx:(k + 1) * nx] = lqs.C[j]
            if k < N:
                r[nX + k * nu: nX + (k + 1) * nu] = lqs.D[j]
            rows.append(r)
            idx.append((k, j))
    n = nX + N * nu
    return (np.array(rows) if rows else np.zeros((0, n))), idx


@dataclass(frozen=True)
class _Faces:
    """What every uniqueness test of one ``(lqa, N, scheme)`` shares, in scaled coordinates: the rows
    ``G`` (stage, row index, ``ḡ``), a basis ``Z`` of ``ker E`` and the reduced Hessian ``ZᵀHZ``."""

    G: np.ndarray
    stage: np.ndarray
    row: np.ndarray
    g_bar: np.ndarray
    Z: np.ndarray
    Hr: np.ndarray


def _faces(lqa: LQApproximation, N: int, s: Scheme) -> _Faces:
    from ..core.cache import cached, make_key

    def build():
        lqs = lqa.scaled()
        H, E = (M.toarray() for M in equality_qp_data(lqs, N, s))
        G, idx = _stage_rows(lqs, N)
        Z = _null(E, H.shape[0])
        stage = np.array([k for k, _ in idx], int)
        row = np.array([j for _, j in idx], int)
        return _Faces(G, stage, row, lqs.g_bar[row], Z, Z.T @ H @ Z)

    return cached(lqa, make_key("UniquenessFaces", N=N, scheme=s), build, "UniquenessFaces")


def lq_uniqueness(lqa: LQApproximation, sol, scheme) -> Uniqueness:
    r"""Decide whether the LQ-OCP's solution ``sol`` and its multipliers are the only ones.

    Parameters
    ----------
    lqa : LQApproximation
    sol : OCPSolution
        A solution of the LQ-OCP (any solver), with its multipliers.
    scheme : Scheme or str

    Returns
    -------
    Uniqueness

    Notes
    -----
    For the convex QP :math:`\min \tfrac12 y^\top H y + c^\top y` s.t.
    :math:`Ey = e`, :math:`Gy \le h` at a KKT point :math:`y^*`, the optimal
    set is convex, and it contains another point iff the cone

    .. math:: \{d : Ed = 0,\; Z^\top H d = 0,\; G_s d = 0,\; G_w d \le 0\}

    is not :math:`\{0\}` (:math:`Z` a basis of :math:`\ker E`, :math:`G_s`
    the rows with a positive multiplier, :math:`G_w` the active rows without):
    along such a ``d`` the cost stays constant and the constraints hold.
    Dually, the multipliers are unique iff no
    :math:`(d\lambda, d\mu_s, d\mu_w)` with :math:`d\mu \ne 0`,
    :math:`d\mu_w \ge 0` has
    :math:`E^\top d\lambda + G_s^\top d\mu_s + G_w^\top d\mu_w = 0` (a
    :math:`d\lambda \in \ker E^\top` alone is the equality rows' own
    freedom: in scheme (i) the unobservable subspace of :math:`(A^\top,
    B^\top)`, modulo which the adjoints are compared).  Both
    cones are tested exactly (a null space, then an LP by Stiemke's
    lemma), in the scaled coordinates of :mod:`lqempc.model.scaling`.

    Examples
    --------
    >>> import lqempc as lq
    >>> from lqempc.lq.uniqueness import lq_uniqueness
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> u = lq_uniqueness(lqa, lq.solve_lq_ocp(lqa, [0.45, 0.55], 10, "iii"), "iii")
    >>> u.primal, u.dual
    (True, True)
    """
    s = as_scheme(scheme)
    N, nx, nu = sol.u.shape[0], lqa.nx, lqa.nu
    n = (N + 1) * nx + N * nu
    if n > UNIQUENESS_LIMIT:
        return Uniqueness(None, None, detail=f"not decided: {n} variables, above the dense limit "
                                              f"{UNIQUENESS_LIMIT}")
    data = _faces(lqa, N, s)
    sc = lqa.scaling
    sx = sc.x if sc is not None else np.ones(nx)
    su = sc.u if sc is not None else np.ones(nu)
    rs = sc.rows if sc is not None else np.ones(lqa.C.shape[0])
    c = sc.cost if sc is not None else 1.0
    y = np.concatenate([((sol.x - lqa.x_bar) / sx).ravel(), ((sol.u - lqa.u_bar) / su).ravel()])
    g = data.g_bar + data.G @ y
    mu = sol.mu[data.stage, data.row] * rs[data.row] / c
    with np.errstate(invalid="ignore"):
        active = np.isfinite(g) & (g >= -ACTIVE_TOL)
    strong = active & (mu > ACTIVE_TOL)
    weak = active & ~strong
    GZ = data.G @ data.Z  # the rows on ker E
    Gw = GZ[weak]
    K = _null(np.vstack([data.Hr, GZ[strong]]), data.Z.shape[1])
    primal = _cone_trivial(Gw, K) if Gw.shape[0] else K.shape[1] == 0
    # dual: dμ = (dμ_s, dμ_w) != 0 with dμ_w >= 0 and G_actᵀdμ in the range of Eᵀ (= (ker E)^⊥), i.e.
    # Zᵀ G_actᵀ dμ = 0; the dλ that goes with it is then unique modulo ker Eᵀ, the equality rows' own
    # freedom (scheme (i)'s unobservable subspace), which the comparison projects out
    Bm = _orth(_null(np.vstack([GZ[strong], Gw]).T, int(strong.sum() + weak.sum())))
    nw = Gw.shape[0]
    if Bm.shape[1] == 0:
        dual = True
    else:
        dual = bool(nw) and _cone_trivial(-Bm[Bm.shape[0] - nw:], np.eye(Bm.shape[1]))
    word = {True: "unique", False: "not unique"}
    detail = (f"primal {word[primal]} ({K.shape[1]} zero-curvature directions on the face of "
              f"{int(strong.sum())} strongly and {int(weak.sum())} weakly active rows), "
              f"multipliers {word[dual]}")
    return Uniqueness(bool(primal), bool(dual), int(K.shape[1]) if not primal else 0,
                      int(Bm.shape[1]) if not dual else 0, detail)


def lq_kkt_error(lqa: LQApproximation, sol, scheme, x0, *, prob=None) -> float:
    """Largest scaled KKT residual of ``sol`` (any primal-dual point) in the LQ-OCP of ``lqa``.

    Zero, to solver accuracy, iff ``sol`` is a primal-dual solution of the LQ-OCP, whether or not that
    solution is unique; for the nonlinear OCP's solution near ``x̄`` it is ``O(|x̂ - x̄|²)`` where the LQ
    data are the second-order expansion (:func:`lqempc.compare_lq_nl`).  Each residual is measured in the
    scaled coordinates of :mod:`lqempc.model.scaling` (dynamics over the states' scales, stationarity over the
    cost scale, rows over their scales, complementarity over the cost scale).

    In scheme (i) with ``prob`` (the model ``sol`` solves), the adjoints are first moved along the
    directions in which that model's own multipliers are not unique (``x_N = x̄`` rank-deficient:
    ``dλ_k = f_xᵀdλ_{k+1}``, ``f_uᵀdλ_{k+1} = 0`` along the trajectory), to the point of least
    residual: a representative far from ``λ̄`` there would otherwise add ``O(|x̂ - x̄|)``.
    """
    from dataclasses import replace

    s = as_scheme(scheme)
    resid = _residual_vector(lqa, s, x0)
    r0 = resid(sol)
    if s is Scheme.TERMINAL_EQUALITY and prob is not None:
        dirs = _adjoint_freedom(prob, sol)
        if dirs:
            nu0 = sol.terminal_multiplier if sol.terminal_multiplier is not None else np.zeros(lqa.nx)
            R = np.column_stack([resid(replace(sol, lam=sol.lam + d, terminal_multiplier=nu0 + d[-1])) - r0
                                 for d in dirs])
            c = np.linalg.lstsq(R, -r0, rcond=None)[0]
            r0 = r0 + R @ c
    return float(np.max(np.abs(r0))) if r0.size else 0.0


def _residual_vector(lqa: LQApproximation, s: Scheme, x0):
    """``sol ↦`` its scaled LQ-KKT residuals as one vector (:func:`lqempc.euler_lagrange_residuals`)."""
    from .euler_lagrange import euler_lagrange_residuals
    from .approximation import lq_model

    sc = lqa.scaling
    nx, nu = lqa.nx, lqa.nu
    sx = sc.x if sc is not None else np.ones(nx)
    su = sc.u if sc is not None else np.ones(nu)
    rs = sc.rows if sc is not None else np.ones(lqa.C.shape[0])
    c = sc.cost if sc is not None else 1.0
    per = {"initial": 1 / sx, "dynamics": 1 / sx, "terminal_state": 1 / sx, "adjoint": sx / c,
           "terminal_adjoint": sx / c, "stationarity_u": su / c, "primal_infeasibility": 1 / rs,
           "dual_infeasibility": rs / c, "complementarity": 1 / c}
    model = _cached_lq_model(lqa, lq_model)

    def resid(sol) -> np.ndarray:
        res = euler_lagrange_residuals(model, sol, s, x0, x_bar=lqa.x_bar, lam_bar=lqa.lam_bar)
        return np.concatenate([(np.asarray(v, float) * per[k]).ravel() for k, v in sorted(res.items())])

    return resid


def _adjoint_freedom(prob, sol, rtol: float = 1e-7) -> list:
    """Directions ``(dλ_0..dλ_N)`` (with ``dν = dλ_N``) in which scheme (i)'s multipliers of ``prob`` at
    ``sol`` are not unique: ``dλ_k = f_x(z_k)ᵀdλ_{k+1}`` and ``f_u(z_k)ᵀdλ_{k+1} = 0`` for every stage."""
    from .euler_lagrange import _derivative_function

    fun = _derivative_function(prob)
    N, nx = sol.u.shape[0], prob.nx
    T, conds, maps = np.eye(nx), [], [np.eye(nx)]  # T maps dλ_N to dλ_{k+1}
    for k in range(N - 1, -1, -1):
        _, fx, fu, *_ = (np.array(v, float) for v in fun(sol.x[k], sol.u[k]))
        conds.append(fu.T @ T)
        T = fx.T @ T
        maps.append(T)
    M = np.vstack(conds)
    _, sv, vt = np.linalg.svd(M, full_matrices=True)
    rank = int((sv > rtol * max(1.0, sv.max() if sv.size else 0.0)).sum())
    maps = maps[::-1]  # dλ_0 .. dλ_N
    return [np.array([Tk @ v for Tk in maps]) for v in vt[rank:]]


def _cached_lq_model(lqa: LQApproximation, make):
    from ..core.cache import cached

    return cached(lqa, "LQModel", lambda: make(lqa), "LQModel")
