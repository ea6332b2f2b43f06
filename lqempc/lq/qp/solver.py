"""The LQ-OCP (the paper's equation (8)) as a convex QP, solved with OSQP or Clarabel.

The LQ-OCP's Hessian ``W`` is indefinite in general (it is for the paper's
reactor), and both solvers accept only convex QPs.  lqempc hands them an
equivalent convex problem (:mod:`lqempc.lq.convexify`), most often the
*rotated* one: with a storage matrix ``P`` from
:func:`lqempc.lq.dissipativity.quadratic_storage`, each stage gets
``½ΔxᵀPΔx - ½(AΔx+BΔu)ᵀP(AΔx+BΔu)`` and the end ``½Δx_NᵀPΔx_N``.  On the
feasible set these sum to the constant ``½Δx_0ᵀPΔx_0``, so the primal
solution is that of the original LQ-OCP.

Multipliers of the rotated problem (``λ̃``) and of the original (``λ``)
differ: with ``e_k = AΔx_k + BΔu_k - Δx_{k+1}`` the rotation equals
``½Δx_0ᵀPΔx_0 - Σ_k ½ e_kᵀP(Δx_{k+1} + AΔx_k + BΔu_k)``, whose gradient on
the feasible set is ``∇(½Δx_0ᵀPΔx_0) - Σ_k ∇e_kᵀ P Δx_{k+1}``.  Matching
the two stationarity conditions gives

.. math:: λ_k = \\tilde λ_k - P Δx_k, \\qquad k = 0..N,

with ``μ`` and ``ν`` unchanged.  Tests check the map by the KKT residuals of
the *unrotated* LQ-OCP.
"""

from __future__ import annotations

import time
from typing import Optional

import numpy as np
import scipy.sparse as sp

from ..._compat import keyword_only, renamed, warn_renamed
from ..convexify import convexify
from ..dissipativity import QuadraticStorage
from ...exceptions import ModelError, NotConvexError, SolverError
from ...model.layout import OCPLayout
from ..approximation import LQApproximation
from ...options import LQ_METHODS, LQOptions
from ...model.problem import Scheme, as_scheme, check_horizon
from .assembly import cone_violation, lq_solution, qp_equalities, qp_hessian, qp_linear_term
from .backends import CLARABEL_SETTINGS, OSQP_SETTINGS, QP_BACKENDS
from ..riccati import LQFeedback, lq_feedback, recursion_for, riccati_solution
from ..riccati.affine import affine_law
from ...model.solution import OCPSolution
from ...status import Status

__all__ = ["LQOCPSolver", "solve_lq_ocp", "lq_solver", "lq_feedback", "riccati_solution", "SOLVERS",
           "lq_options", "LQFeedback", "OSQP_SETTINGS", "CLARABEL_SETTINGS", "stage_rows"]

SOLVERS = tuple(QP_BACKENDS)


class LQOCPSolver:
    """An equivalent convex QP of one (LQ data, N, scheme, QP solver), set up once.

    Parameters
    ----------
    lqa : LQApproximation
    N : int
    scheme : Scheme or str
    method : {"auto", "osqp", "clarabel", "riccati"}
        ``"auto"`` (default): the exact recursion's affine law where no
        inequality is active, then the active-set recursion, then Clarabel
        on the QP (set up on first need, or at once where the LQ-OCP is not
        strictly convex, so that a non-convex one is refused here).  It is
        the fastest of the methods that are equally right: on the reactor
        (N = 10) it solves in a small fraction of OSQP's time, with the same
        solution to OSQP's accuracy (``python analysis/bench.py --section
        lq``).  ``"osqp"``, ``"clarabel"``: that QP solver alone;
        ``"riccati"``: the affine law alone, certified only where no
        inequality is active (``status=DECLINED`` otherwise, no QP set up).
    storage : QuadraticStorage, optional
        Storage for the rotation; by default the one computed for ``lqa``
        (:func:`lqempc.lq.dissipativity.storage_for`).
    settings : dict, optional
        Solver settings merged over lqempc's tight defaults.

    Attributes
    ----------
    convexification : Convexification or None
        How the QP was made convex (:mod:`lqempc.lq.convexify`) and the exact
        convexity verdict of the LQ-OCP; None until a QP is set up
        (``"riccati"``, and ``"auto"`` before the recursions first decline).
    layout : OCPLayout
        The variable order ``[X; U; (u_N)]``, the same as the nonlinear OCP's.

    Raises
    ------
    NotConvexError
        When the LQ-OCP is not convex on its feasible set (and no
        critical-cone reformulation applies): the message gives the scheme,
        ``N`` and the smallest reduced-Hessian eigenvalue.  lqempc never hands
        a solver a non-convex QP.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> qp = lq.LQOCPSolver(lqa, 10, "ii", method="clarabel")
    >>> qp.convexification.kind
    'rotation'
    >>> qp.solve([0.45, 0.55]).success
    True

    A non-convex LQ-OCP is refused, with the evidence:

    >>> bad = lq.models.indefinite_storage()
    >>> lqb = lq.linearize(bad, lq.solve_steady_state(bad))
    >>> lq.LQOCPSolver(lqb, 6, "ii")
    Traceback (most recent call last):
        ...
    lqempc.exceptions.NotConvexError: the LQ-OCP of scheme (ii) with N = 6 is not convex (reduced Hessian eigenvalue -1.4)...
    """

    @renamed(solver="method")
    @keyword_only("method")
    def __init__(self, lqa: LQApproximation, N: int, scheme, *, method: str = "auto",
                 storage: Optional[QuadraticStorage] = None, settings: Optional[dict] = None):
        if not isinstance(lqa, LQApproximation):
            raise ModelError(f"lqa must be an LQApproximation, got {type(lqa).__name__}")
        if method not in LQ_METHODS:
            raise ModelError(f"unknown method {method!r}: expected one of {LQ_METHODS}")
        self.lqa, self.N, self.scheme, self.method = lqa, check_horizon(N), as_scheme(scheme), method
        self.layout = OCPLayout(lqa.nx, lqa.nu, lqa.h_rows, self.N, self.scheme is Scheme.TERMINAL_EQUALITY)
        self.convexification, self.storage, self._qp = None, storage, None
        self._settings = dict(settings or {})
        if method in SOLVERS or (method == "auto" and not recursion_for(lqa, self.N, self.scheme).strictly_convex):
            self._build()  # a QP is (or may be) needed: set up now, so that a non-convex LQ-OCP is refused here

    @property
    def solver(self) -> str:
        """The QP solver's name (``osqp`` or ``clarabel``; Clarabel behind ``auto``, none behind ``riccati``)."""
        return self.method if self.method in SOLVERS else ("clarabel" if self.method == "auto" else "riccati")

    def _build(self) -> None:
        lqa, N, L = self.lqa, self.N, self.layout
        self.convexification = cv = convexify(lqa, N, self.scheme, self.storage)
        self.storage = cv.storage
        PN, pN = lqa.terminal_cost(self.scheme)
        # kinds 2 and 3 add ½ρ‖Δx_0 - Δx̂‖²: the linear term gets -ρΔx̂ on x_0 at each solve
        self._x0_weight = cv.rho + cv.rho0
        Eq = qp_equalities(lqa, N, self.scheme, L)
        self.n_equalities = Eq.shape[0]
        Ai, b_in, self.row_map = stage_rows(lqa, L)
        self._A = sp.vstack([Eq, Ai]).tocsc()
        self.cost_data = (lqa.W, lqa.w, PN, pN)  # for the unrotated objective, built once
        self._c = qp_linear_term(lqa, N, self.scheme, L)
        H = sp.triu(qp_hessian(lqa, N, self.scheme, cv, L, Eq).tocsc()).tocsc()
        self._qp = QP_BACKENDS[self.solver](H, self._c, self._A, np.zeros(self.n_equalities), b_in,
                                            self._settings)

    def solve(self, x0, *, raise_on_failure: bool = False) -> OCPSolution:
        """Solve from ``x̂ = x0`` (absolute coordinates); only vectors are updated."""
        lqa, L = self.lqa, self.layout
        x0 = np.asarray(x0, float).reshape(-1)
        if x0.shape != (L.nx,) or not np.all(np.isfinite(x0)):
            raise ModelError(f"x0 must be a finite vector of length {L.nx}, got {x0!r}")
        if self.method not in SOLVERS:
            sol = explicit_solution(lqa, x0, self.N, self.scheme, self.method, raise_on_failure)
            if sol is not None:
                return sol
            if self._qp is None:
                self._build()
        dx0 = x0 - lqa.x_bar
        c = None
        if self._x0_weight:
            c = self._c.copy()
            c[:L.nx] -= self._x0_weight * dx0
        t0 = time.perf_counter()
        y, mult, status, text, it = self._qp.solve(dx0, c)
        dt = time.perf_counter() - t0
        y = np.asarray(y, float) if y is not None else np.full(L.nw, np.nan)
        mult = np.asarray(mult, float) if mult is not None else np.full(self._A.shape[0], np.nan)
        if status is Status.SOLVED and not np.all(np.isfinite(y)):
            status = Status.FAILED
        ok = status is Status.SOLVED
        msg = f"{self.solver}: {text} after {it} iterations" if ok else f"{self.solver} failed: {text}"
        if ok and not self.convexification.exact_always:
            ok, status, msg = self._check_cone(y, ok, status, msg)
        if not ok and raise_on_failure:
            raise SolverError(f"LQ-OCP (N={self.N}, scheme {self.scheme.value}) of {lqa.name}: {msg}", status)
        return lq_solution(self, y, mult, ok, status, msg, dt, it)

    def _check_cone(self, y: np.ndarray, ok: bool, status: Status, msg: str):
        """A critical-cone convexification is exact only where its rows stay on their bounds."""
        viol = cone_violation(self.lqa, self.layout, self.convexification.active_rows, y)
        if viol > 1e-6 * max(1.0, float(np.abs(y).max())):
            return False, Status.INEXACT, (
                f"{self.solver} solved the critical-cone convexification, but the rows "
                f"{list(self.convexification.active_rows)} left their bounds (by {viol:.3g}): "
                "the result is not the LQ-OCP's solution")
        return ok, status, msg


def stage_rows(lqa: LQApproximation, L: OCPLayout, rows=None):
    """Rows ``C Δx_k + D Δu_k <= -ḡ`` at ``k = 0..N`` (finite rows only, or only ``rows``), vectorised.

    ``x_0`` is fixed (no state-bound rows at ``k = 0``); at ``k = N`` the input
    rows refer to the auxiliary ``u_N`` and exist only with ``h``.  Returns
    the sparse matrix over the layout, the right-hand side and the
    ``(stage, row)`` index of every line.
    """
    N, nx, nu = L.N, L.nx, L.nu
    ng = lqa.C.shape[0]
    j = np.arange(ng)
    keep0 = np.isfinite(lqa.g_bar)
    if rows is not None:
        keep0 &= np.isin(j, np.asarray(rows, int))
    is_x, is_u = j < 2 * nx, (j >= 2 * nx) & (j < 2 * nx + 2 * nu)
    ks, js = [], []
    for k in range(N + 1):
        keep = keep0.copy()
        if k == 0:
            keep &= ~is_x
        if k == N and not L.aux:
            keep &= ~is_u & ~np.any(lqa.D != 0, axis=1)
        ks.append(np.full(int(keep.sum()), k)); js.append(j[keep])
    K, J = np.concatenate(ks), np.concatenate(js)
    m = K.size
    xcol = K[:, None] * nx + np.arange(nx)
    ubase = np.where(K < N, L.nX + K * nu, L.nX + L.nU)
    ucol = ubase[:, None] + np.arange(nu)
    r = np.repeat(np.arange(m)[:, None], nx + nu, axis=1)
    cols = np.hstack([xcol, ucol])
    vals = np.hstack([lqa.C[J], lqa.D[J]])
    nz = vals != 0
    Ai = sp.csr_matrix((vals[nz], (r[nz], cols[nz])), shape=(m, L.nw))
    return Ai, -lqa.g_bar[J].astype(float), (K, J)


def lq_options(options: Optional[LQOptions] = None, method: Optional[str] = None, *, solver=None,
               storage=None, settings: Optional[dict] = None) -> LQOptions:
    """One :class:`LQOptions` from ``options``, the shorthand ``method=`` and the old keywords.

    ``solver="osqp"`` (a name), ``storage=`` and loose solver settings are the
    spellings before :class:`LQOptions`; they work for one release, with a
    ``DeprecationWarning``.
    """
    if options is not None and not isinstance(options, LQOptions):
        raise ModelError(f"options must be an lqempc.LQOptions, got {type(options).__name__}")
    opts = options if options is not None else LQOptions()
    changes = {}
    if solver is not None:
        if not isinstance(solver, str):
            raise ModelError(f"solver must be a prebuilt LQOCPSolver here, got {type(solver).__name__}")
        warn_renamed("solver='<name>'", "method='<name>'", stacklevel=5)
        changes["method"] = solver
    if method is not None:
        changes["method"] = method
    if storage is not None:
        warn_renamed("storage=", "options=lq.LQOptions(storage=...)", stacklevel=5)
        changes["storage"] = storage
    if settings:
        warn_renamed("solver settings as keywords", "options=lq.LQOptions(settings={...})", stacklevel=5)
        changes["settings"] = {**opts.settings, **settings}
    return opts.replace(**changes) if changes else opts


@keyword_only("method")
def solve_lq_ocp(lqa: LQApproximation, x0, N: int, scheme, *, method: Optional[str] = None,
                 options: Optional[LQOptions] = None, raise_on_failure: bool = False, solver=None,
                 storage: Optional[QuadraticStorage] = None, **settings) -> OCPSolution:
    r"""Solve the LQ-OCP, the paper's equation (8).

    Parameters
    ----------
    lqa : LQApproximation
    x0 : array_like
        Initial state ``x̂`` in absolute coordinates.
    N : int
    scheme : Scheme or {"i", "ii", "iii"}
        Terminal data ``P_N = V_f,xx = 0``; ``p_N = V_f,x`` is ``0`` for (ii),
        ``λ̄`` for (iii); (i) adds ``Δx_N = 0``.
    method : {"auto", "osqp", "clarabel", "riccati"}, optional
        Shorthand for ``options.method`` (default ``"auto"``, the fastest
        that is equally right: the exact recursion, then the active-set
        recursion (:func:`lqempc.lq.active_set.active_set_solution`), then
        Clarabel).  ``"riccati"`` is the exact recursion alone, certified
        only where no inequality is active (``status=DECLINED`` otherwise);
        ``"osqp"``, ``"clarabel"`` a QP solver alone.
    options : LQOptions, optional
        Method, solver settings and storage.
    raise_on_failure : bool

    Returns
    -------
    OCPSolution
        In absolute coordinates; ``λ``, ``μ`` in lqempc's convention (``λ_{k+1}``
        multiplies ``f(x_k,u_k) - x_{k+1}``, ``μ ≥ 0`` multiplies ``g ≤ 0``) of the
        (unrotated) LQ-OCP, ``cost`` its objective in deviation coordinates.

    Notes
    -----
    The LQ-OCP in deviation coordinates :math:`\Delta z = z - \bar z`:

    .. math::

        \min \sum_{k<N} \tfrac12 \Delta z_k^\top W \Delta z_k + w^\top \Delta z_k
        + \tfrac12 \Delta x_N^\top P_N \Delta x_N + p_N^\top \Delta x_N
        \quad\text{s.t.}\quad \Delta x_0 = \hat x - \bar x,\;
        \Delta x_{k+1} = A\Delta x_k + B\Delta u_k,\;
        C\Delta x_k + D\Delta u_k + g(\bar z) \le 0.

    The :class:`LQOCPSolver` is set up once per ``(lqa, N, scheme, options)``
    and found again on later calls (:func:`lq_solver`).

    Examples
    --------
    OSQP, Clarabel and the Riccati fast path give the same LQ solution:

    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> sols = [lq.solve_lq_ocp(lqa, [0.45, 0.55], 10, "iii", method=m)
    ...         for m in ("osqp", "clarabel", "riccati")]
    >>> [s.success for s in sols]
    [True, True, True]
    >>> bool(max(np.max(np.abs(s.u - sols[2].u)) for s in sols) < 1e-4)
    True
    """
    opts = lq_options(options, method, solver=solver, storage=storage, settings=settings)
    return lq_solver(lqa, N, scheme, options=opts).solve(x0, raise_on_failure=raise_on_failure)


def explicit_solution(lqa: LQApproximation, x0: np.ndarray, N: int, scheme: Scheme, method: str,
                      raise_on_failure: bool = False) -> Optional[OCPSolution]:
    """The recursions of ``method="riccati"`` / ``"auto"``: a certified solution, or None for the QP to take over.

    ``"riccati"``: :func:`lqempc.riccati_solution` (its affine law), returned
    even when it declines.  ``"auto"``: that, then the active-set recursion
    (:func:`lqempc.lq.active_set.active_set_solution`); None when both decline,
    and Clarabel solves the QP.
    """
    convex = scheme is Scheme.TERMINAL_EQUALITY or affine_law(lqa, N, scheme).strictly_convex  # cached verdict
    try:
        sol = riccati_solution(lqa, x0, N, scheme) if convex or method == "riccati" else None
    except NotConvexError:  # "auto": the active-set recursion may still apply
        if method == "riccati":
            raise
        sol = None
    if sol is not None and (sol.success or method == "riccati"):
        if not sol.success and raise_on_failure:
            raise SolverError(f"LQ-OCP (N={N}) of {lqa.name}: {sol.message}", sol.status)
        return sol
    from ..active_set import active_set_solution  # cycle: active_set -> qp

    sol = active_set_solution(lqa, x0, N, scheme)
    return sol if sol.success else None


@renamed(solver="method")
@keyword_only("method")
def lq_solver(lqa: LQApproximation, N: int, scheme, *, method: Optional[str] = None,
              options: Optional[LQOptions] = None, storage: Optional[QuadraticStorage] = None,
              settings: Optional[dict] = None) -> LQOCPSolver:
    """The :class:`LQOCPSolver` for these arguments, set up once per ``lqa`` (:mod:`lqempc.core.cache`).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> lq.lq_solver(lqa, 10, "ii") is lq.lq_solver(lqa, 10, "ii")
    True
    """
    from ...core.cache import cached, make_key

    if not isinstance(lqa, LQApproximation):
        raise ModelError(f"lqa must be an LQApproximation, got {type(lqa).__name__}")
    N = check_horizon(N)
    s = as_scheme(scheme)
    opts = lq_options(options, method, storage=storage, settings=settings)
    key = make_key("LQOCPSolver", N=N, scheme=s, options=opts)
    return cached(lqa, key, lambda: LQOCPSolver(lqa, N, s, method=opts.method, storage=opts.storage,
                                                settings=opts.settings), "LQOCPSolver")
