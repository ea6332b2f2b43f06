"""The LQ-OCP (eq. lqr_ocp) as a convex QP, solved with OSQP or Clarabel.

The LQ-OCP's Hessian ``W`` is indefinite in general (it is for the paper's
reactor), and both solvers accept only convex QPs.  lqempc hands them the
*rotated* problem: with a storage matrix ``P`` from
:func:`lqempc.dissipativity.quadratic_storage`, each stage gets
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

from .convexify import convexify, stage_hessians
from .convexity import equality_qp_data, repeated_block_diag, stage_permutation
from .dissipativity import QuadraticStorage
from .exceptions import ModelError, SolverError
from .lq import LQApproximation
from .multipliers import unrotate_adjoints
from .ocp import OCPSolution
from .problem import Scheme, as_scheme, check_horizon

__all__ = ["LQOCPSolver", "solve_lq_ocp", "lq_solver", "lq_feedback", "riccati_solution", "SOLVERS"]

SOLVERS = ("osqp", "clarabel")

#: default tolerances (stated in the tests that rely on them)
OSQP_SETTINGS = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polishing=True,
                     polish_refine_iter=10, verbose=False)
CLARABEL_SETTINGS = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, tol_ktratio=1e-8)


class LQOCPSolver:
    """An equivalent convex QP of one (LQ data, N, scheme, solver), set up once.

    Parameters
    ----------
    lqa : LQApproximation
    N : int
    scheme : Scheme or str
    solver : {"osqp", "clarabel"}
    storage : QuadraticStorage, optional
        Storage for the rotation; by default the one kept on ``lqa``
        (:func:`lqempc.dissipativity.storage_for`).

    Attributes
    ----------
    convexification : Convexification
        How the QP was made convex (:mod:`lqempc.convexify`) and the exact
        convexity verdict of the LQ-OCP.

    Raises
    ------
    SolverError
        When the LQ-OCP is not convex on its feasible set (and no
        critical-cone reformulation applies): the message gives the scheme,
        ``N`` and the smallest reduced-Hessian eigenvalue.  lqempc never hands
        a solver a non-convex QP.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> qp = lq.LQOCPSolver(lqa, 10, "ii", "clarabel")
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
    lqempc.exceptions.SolverError: the LQ-OCP of scheme (ii) with N = 6 is not convex (reduced Hessian eigenvalue -1.4)...
    """

    def __init__(self, lqa: LQApproximation, N: int, scheme, solver: str = "osqp", *,
                 storage: Optional[QuadraticStorage] = None, settings: Optional[dict] = None):
        if not isinstance(lqa, LQApproximation):
            raise ModelError(f"lqa must be an LQApproximation, got {type(lqa).__name__}")
        if solver not in SOLVERS:
            raise ModelError(f"unknown solver {solver!r}: expected one of {SOLVERS}")
        self.lqa, self.N, self.scheme, self.solver = lqa, check_horizon(N), as_scheme(scheme), solver
        self.convexification = cv = convexify(lqa, self.N, self.scheme, storage)
        self.storage = cv.storage
        self._build(settings or {})

    # -- assembly ------------------------------------------------------
    def _hessian(self) -> "sp.csr_matrix":
        """QP Hessian in the layout ``[X; U; (u_N)]`` for the chosen convexification."""
        lqa, N, cv = self.lqa, self.N, self.convexification
        nx, nu, nX, nU, nv, aux = self._dims
        te = self.scheme is Scheme.TERMINAL_EQUALITY
        PN, _ = lqa.terminal_cost(self.scheme)
        W0, Ws = stage_hessians(lqa, cv.P, cv.f, cv.rho0, cv.active_rows)
        HN = PN + (0 * cv.P if te else cv.P)  # x_N = x̄ is fixed in (i): the constant term is dropped
        blocks = [W0] + [Ws] * (N - 1) + [HN] + ([np.zeros((nu, nu))] if aux else [])
        Hs = repeated_block_diag(blocks)
        perm = np.concatenate([stage_permutation(nx, nu, N), np.arange(nX + nU, nv)])
        Pm = sp.csr_matrix((np.ones(nv), (perm, np.arange(nv))), shape=(nv, nv))
        H = Pm @ Hs @ Pm.T
        if cv.rho:
            _, E = equality_qp_data(lqa, N, self.scheme)
            E = sp.hstack([E, sp.csr_matrix((E.shape[0], nv - E.shape[1]))])
            H = H + cv.rho * (E.T @ E)
        return H.tocsr()

    def _build(self, settings: dict) -> None:
        lqa, N, s = self.lqa, self.N, self.scheme
        nx, nu = lqa.nx, lqa.nu
        aux = lqa.h_rows > 0
        PN, pN = lqa.terminal_cost(s)
        nX, nU = (N + 1) * nx, N * nu
        nv = nX + nU + (nu if aux else 0)
        self._dims = (nx, nu, nX, nU, nv, aux)
        H = self._hessian()
        c = np.zeros(nv)
        c[:N * nx] = np.tile(lqa.q, N)
        c[nX:nX + nU] = np.tile(lqa.r, N)
        c[N * nx:nX] += pN
        # kinds 2 and 3 add ½ρ‖Δx_0 - Δx̂‖²: the linear term gets -ρΔx̂ on x_0 at each solve
        self._x0_weight = self.convexification.rho + self.convexification.rho0
        # equality rows: initial (x_0 = Δx̂), dynamics, terminal (i)
        _, Eq = equality_qp_data(lqa, N, s)
        Eq = sp.hstack([Eq, sp.csr_matrix((Eq.shape[0], nv - Eq.shape[1]))]).tocsr()
        n_eq = Eq.shape[0]
        self._b_eq = np.zeros(n_eq)
        Ai, self._b_in, self._imap = self._inequalities()
        count = Ai.shape[0]
        self._A = sp.vstack([Eq, Ai]).tocsc()
        self._n_eq, self._n_in = n_eq, count
        self._cost_data = (lqa.W, lqa.w, PN, pN)  # for the unrotated objective, built once
        self._H = sp.triu(H.tocsc()).tocsc()
        self._c = c
        if self.solver == "osqp":
            import osqp

            opts = dict(OSQP_SETTINGS); opts.update(settings)
            self._osqp = osqp.OSQP()
            l = np.concatenate([self._b_eq, np.full(count, -np.inf)])
            u = np.concatenate([self._b_eq, self._b_in])
            self._l, self._u = l, u
            self._osqp.setup(self._H, c, self._A, l, u, **opts)
        else:
            import clarabel

            st = clarabel.DefaultSettings()
            st.verbose = False
            st.presolve_enable = False  # required for data updates
            st.input_sparse_dropzeros = False
            for k, v in {**CLARABEL_SETTINGS, **settings}.items():
                setattr(st, k, v)
            cones = [clarabel.ZeroConeT(n_eq)] + ([clarabel.NonnegativeConeT(count)] if count else [])
            self._bcl = np.concatenate([self._b_eq, self._b_in])
            self._clarabel = clarabel.DefaultSolver(self._H, c, self._A, self._bcl, cones, st)

    def _inequalities(self):
        """Rows ``C Δx_k + D Δu_k <= -ḡ`` at ``k = 0..N`` (finite rows only), vectorised.

        ``x_0`` is fixed (no state-bound rows at ``k = 0``); at ``k = N`` the
        input rows refer to the auxiliary ``u_N`` and exist only with ``h``.
        """
        lqa, N = self.lqa, self.N
        nx, nu, nX, nU, nv, aux = self._dims
        ng = lqa.C.shape[0]
        j = np.arange(ng)
        finite = np.isfinite(lqa.g_bar)
        is_x, is_u = j < 2 * nx, (j >= 2 * nx) & (j < 2 * nx + 2 * nu)
        ks, js = [], []
        for k in range(N + 1):
            keep = finite.copy()
            if k == 0:
                keep &= ~is_x
            if k == N and not aux:
                keep &= ~is_u & ~np.any(lqa.D != 0, axis=1)
            ks.append(np.full(int(keep.sum()), k)); js.append(j[keep])
        K, J = np.concatenate(ks), np.concatenate(js)
        m = K.size
        xcol = K[:, None] * nx + np.arange(nx)
        ubase = np.where(K < N, nX + K * nu, nX + nU)
        ucol = ubase[:, None] + np.arange(nu)
        rows = np.repeat(np.arange(m)[:, None], nx + nu, axis=1)
        cols = np.hstack([xcol, ucol])
        vals = np.hstack([lqa.C[J], lqa.D[J]])
        nz = vals != 0
        Ai = sp.csr_matrix((vals[nz], (rows[nz], cols[nz])), shape=(m, nv))
        return Ai, -lqa.g_bar[J].astype(float), (K, J)

    # -- solve ---------------------------------------------------------
    def solve(self, x0, *, raise_on_failure: bool = False) -> OCPSolution:
        """Solve from ``x̂ = x0`` (absolute coordinates); only vectors are updated."""
        lqa = self.lqa
        nx, nu, nX, nU, nv, aux = self._dims
        x0 = np.asarray(x0, float).reshape(-1)
        if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
            raise ModelError(f"x0 must be a finite vector of length {nx}, got {x0!r}")
        dx0 = x0 - lqa.x_bar
        upd = {}
        if self._x0_weight:
            q = self._c.copy()
            q[:nx] -= self._x0_weight * dx0
            upd["q"] = q
        t0 = time.perf_counter()
        if self.solver == "osqp":
            self._l[:nx] = dx0
            self._u[:nx] = dx0
            self._osqp.update(l=self._l, u=self._u, **upd)
            res = self._osqp.solve(raise_error=False)  # a failed solve is a status, checked below
            status = str(res.info.status)
            ok = status == "solved"
            y, mult = res.x, res.y
            it = int(res.info.iter)
        else:
            self._bcl[:nx] = dx0
            self._clarabel.update(b=self._bcl, **upd)
            res = self._clarabel.solve()
            status = str(res.status)
            ok = status == "Solved"
            y, mult = np.asarray(res.x), np.asarray(res.z)
            it = int(res.iterations)
        dt = time.perf_counter() - t0
        y = np.asarray(y, float) if y is not None else np.full(nv, np.nan)
        mult = np.asarray(mult, float) if mult is not None else np.full(self._A.shape[0], np.nan)
        ok = ok and bool(np.all(np.isfinite(y)))
        msg = f"{self.solver}: {status} after {it} iterations" if ok else f"{self.solver} failed: {status}"
        if ok and not self.convexification.exact_always:
            viol = self._cone_violation(y)
            if viol > 1e-6 * max(1.0, float(np.abs(y).max())):
                ok, status = False, "inexact"
                msg = (f"{self.solver} solved the critical-cone convexification, but the rows "
                       f"{list(self.convexification.active_rows)} left their bounds (by {viol:.3g}): "
                       "the result is not the LQ-OCP's solution")
        if not ok and raise_on_failure:
            raise SolverError(f"LQ-OCP (N={self.N}, scheme {self.scheme.value}) of {lqa.name}: {msg}", status)
        return self._solution(y, mult, ok, status, msg, dt, it)

    def _cone_violation(self, y: np.ndarray) -> float:
        """Largest ``|Ĉ Δz_k|`` over the stages where the critical-cone term acts."""
        lqa, N = self.lqa, self.N
        nx, nu, nX, nU, nv, aux = self._dims
        act = np.asarray(self.convexification.active_rows, int)
        Ch = np.hstack([lqa.C, lqa.D])[act]
        dZ = np.hstack([y[:N * nx].reshape(N, nx), y[nX:nX + nU].reshape(N, nu)])
        R = dZ @ Ch.T
        R[0, act < 2 * nx] = 0.0  # no state-bound rows at k = 0
        return float(np.abs(R).max()) if R.size else 0.0

    def _solution(self, y, mult, ok, status, msg, dt, it) -> OCPSolution:
        lqa, N, P = self.lqa, self.N, self.convexification.P
        nx, nu, nX, nU, nv, aux = self._dims
        dX = y[:nX].reshape(N + 1, nx)
        dU = y[nX:nX + nU].reshape(N, nu)
        # multipliers of the rotated QP (both solvers: Lagrangian + multᵀ(A y - b))
        lam_t = np.vstack([-mult[:nx], mult[nx:nx + N * nx].reshape(N, nx)])
        lam = unrotate_adjoints(lam_t, dX, P)  # λ_k = λ̃_k - P Δx_k (module docstring)
        ng = lqa.C.shape[0]
        mu = np.zeros((N + 1, ng))
        mu[self._imap] = np.maximum(mult[self._n_eq:], 0.0)
        nu_t = mult[nx + N * nx:self._n_eq].copy() if self.scheme is Scheme.TERMINAL_EQUALITY else None
        # objective of the original (unrotated) LQ-OCP in deviation coordinates
        W, w, PN, pN = self._cost_data
        dZ = np.hstack([dX[:-1], dU])
        cost = float(0.5 * np.einsum("ki,ij,kj->", dZ, W, dZ) + (dZ @ w).sum()
                     + 0.5 * dX[-1] @ PN @ dX[-1] + pN @ dX[-1])
        uN = y[nX + nU:] + lqa.u_bar if aux else None
        return OCPSolution(
            x=dX + lqa.x_bar, u=dU + lqa.u_bar, lam=lam, mu=mu, cost=cost, success=ok,
            status=status, message=msg, solver=self.solver, solve_time=dt, scheme=self.scheme,
            terminal_multiplier=nu_t, u_terminal=uN, iterations=it,
        )


def riccati_solution(lqa: LQApproximation, x0, N: int, scheme, *, tol: float = 1e-9) -> OCPSolution:
    """The LQ-OCP's solution by the Riccati recursion, exact when no inequality is active.

    Schemes (ii) and (iii): the primal trajectory follows the stage gains of
    :func:`lqempc.riccati.riccati_recursion`, the adjoints (unique) the
    Euler–Lagrange equations ``λ_N = p_N``, ``λ_k = Aᵀλ_{k+1} + QΔx_k + SΔu_k + q``.
    Scheme (i): one Newton–Riccati step (:class:`lqempc.newton.RiccatiNewton`)
    with the multiplier ``ν`` of ``x_N = x̄``; where ``(A, B)`` has
    uncontrollable modes the adjoints are not unique and these are the ones of
    the least-squares ``ν``, and ``success=False`` with status
    ``"x_N = x̄ not reachable"`` when ``x0`` is off the reachable set.  Inactivity is certified: every
    inequality row must hold with slack ``> tol·max(1, |bound|)``; otherwise
    ``success=False`` with status ``"inequality active"`` (solve with OSQP or
    Clarabel instead).  Not convex: ``SolverError``, as for the QP solvers
    (scheme i: ``success=False`` when a stage's ``Q^uu`` is not positive
    definite, which the recursion with free ``x_N`` needs).
    """
    s = as_scheme(scheme)
    N = check_horizon(N)
    x0 = np.asarray(x0, float).reshape(-1)
    if x0.shape != (lqa.nx,) or not np.all(np.isfinite(x0)):
        raise ModelError(f"x0 must be a finite vector of length {lqa.nx}, got {x0!r}")
    t0 = time.perf_counter()
    nx = lqa.nx
    nu_t = None
    if s is Scheme.TERMINAL_EQUALITY:
        r = _lq_newton(lqa, N).solve(x0, np.tile(lqa.x_bar, (N + 1, 1)), np.tile(lqa.u_bar, (N, 1)), None)
        if not r.success:
            return OCPSolution(x=r.X, u=r.U, lam=r.lam, mu=np.zeros((N + 1, lqa.C.shape[0])), cost=np.nan,
                               success=False, status=r.status, message=f"riccati: {r.status}", solver="riccati",
                               solve_time=time.perf_counter() - t0, scheme=s)
        dX, dU, lam, nu_t = r.X - lqa.x_bar, r.U - lqa.u_bar, r.lam, r.nu
        PN, pN = lqa.terminal_cost(s)
    else:
        dX, dU, lam, PN, pN = _riccati_trajectory(lqa, x0, N, s)
    # inactivity certificate: all rows of g strictly satisfied at every stage (x_0 fixed, no u_N)
    nxr = 2 * nx
    G = dX[:-1] @ lqa.C.T + dU @ lqa.D.T + lqa.g_bar
    G[0, :nxr] = -np.inf
    GN = dX[-1] @ lqa.C[:nxr].T + lqa.g_bar[:nxr]
    zvals = np.concatenate([lqa.x_bar, lqa.x_bar, lqa.u_bar, lqa.u_bar, np.zeros(lqa.h_rows)])
    slack = tol * np.maximum(1.0, np.abs(zvals))
    finite = np.isfinite(lqa.g_bar)
    worst = max(float(np.max(np.where(finite, G + slack, -np.inf), initial=-np.inf)),
                float(np.max(np.where(finite[:nxr], GN + slack[:nxr], -np.inf), initial=-np.inf)))
    ok = worst < 0 and lqa.h_rows == 0
    status = "solved" if ok else ("inequality active" if lqa.h_rows == 0 else "path constraints h")
    W, w = lqa.W, lqa.w
    dZ = np.hstack([dX[:-1], dU])
    cost = float(0.5 * np.einsum("ki,ij,kj->", dZ, W, dZ) + (dZ @ w).sum() + 0.5 * dX[-1] @ PN @ dX[-1]
                 + pN @ dX[-1])
    msg = ("riccati: solved, no inequality active" if ok else
           "riccati: an inequality is active (or the model has h); use solver='osqp' or 'clarabel'")
    return OCPSolution(x=dX + lqa.x_bar, u=dU + lqa.u_bar, lam=lam, mu=np.zeros((N + 1, lqa.C.shape[0])),
                       cost=cost, success=ok, status=status, message=msg, solver="riccati",
                       solve_time=time.perf_counter() - t0, scheme=s, terminal_multiplier=nu_t)


def _riccati_trajectory(lqa: LQApproximation, x0: np.ndarray, N: int, s: Scheme) -> tuple:
    """Schemes (ii), (iii): the trajectory from the stage gains, the adjoints from the Euler–Lagrange equations."""
    from .riccati import recursion_for

    rr = recursion_for(lqa, N, s)
    if not rr.strictly_convex:
        from .convexity import lq_ocp_convexity

        raise SolverError(f"{lq_ocp_convexity(lqa, N, s).describe()}: no Riccati solution", "not convex")
    nx, nu = lqa.nx, lqa.nu
    dX, dU = np.zeros((N + 1, nx)), np.zeros((N, nu))
    dX[0] = x0 - lqa.x_bar
    for k, (K, kk) in enumerate(rr.gains):
        dU[k] = K @ dX[k] + kk
        dX[k + 1] = lqa.A @ dX[k] + lqa.B @ dU[k]
    PN, pN = lqa.terminal_cost(s)
    lam = np.zeros((N + 1, nx))
    lam[N] = PN @ dX[N] + pN
    for k in range(N - 1, -1, -1):
        lam[k] = lqa.A.T @ lam[k + 1] + lqa.Q @ dX[k] + lqa.S @ dU[k] + lqa.q
    return dX, dU, lam, PN, pN


def _lq_newton(lqa: LQApproximation, N: int):
    """Scheme (i): :class:`lqempc.newton.RiccatiNewton` on :func:`lqempc.lq_model`, once per ``(lqa, N)``.  Its recursion carries
    the multiplier of ``x_N = x̄``, least squares where ``(A, B)`` has uncontrollable modes; one
    Newton step is exact, and a second evaluation confirms it."""
    from .cache import cached
    from .lq import lq_model
    from .newton import RiccatiNewton
    from .steady_state import SteadyState

    def build():
        ss = SteadyState(x=lqa.x_bar, u=lqa.u_bar, lam=lqa.lam_bar, mu=lqa.mu_bar, cost=0.0, success=True,
                         status="LQ", message="the LQ-OCP's steady state")
        return RiccatiNewton(lq_model(lqa), N, Scheme.TERMINAL_EQUALITY, ss, max_iter=3)

    return cached(lqa, (N, "i", "newton"), build, "LQNewton")


def solve_lq_ocp(lqa: LQApproximation, x0, N: int, scheme, solver: str = "osqp", *,
                 raise_on_failure: bool = False, storage: Optional[QuadraticStorage] = None,
                 **settings) -> OCPSolution:
    r"""Solve the LQ-OCP (eq. lqr_ocp) as a convex QP.

    Parameters
    ----------
    lqa : LQApproximation
    x0 : array_like
        Initial state ``x̂`` in absolute coordinates.
    N : int
    scheme : Scheme or {"i", "ii", "iii"}
        Terminal data ``P_N = V_f,xx = 0``; ``p_N = V_f,x`` is ``0`` for (ii),
        ``λ̄`` for (iii); (i) adds ``Δx_N = 0``.
    solver : {"osqp", "clarabel", "riccati"}
    raise_on_failure : bool
    storage : QuadraticStorage, optional
    **settings
        Solver settings merged over lqempc's tight defaults.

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

    The :class:`LQOCPSolver` is set up once per ``(lqa, N, scheme, solver,
    settings)`` and found again on later calls (:func:`lq_solver`).
    ``solver="riccati"`` is the exact fast path by the Riccati recursion
    (schemes ii/iii, certified only when no inequality is active).

    Examples
    --------
    OSQP, Clarabel and the Riccati fast path give the same LQ solution:

    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> sols = [lq.solve_lq_ocp(lqa, [0.45, 0.55], 10, "iii", solver=s)
    ...         for s in ("osqp", "clarabel", "riccati")]
    >>> [s.success for s in sols]
    [True, True, True]
    >>> bool(max(np.max(np.abs(s.u - sols[2].u)) for s in sols) < 1e-4)
    True
    """
    if solver == "riccati":
        sol = riccati_solution(lqa, x0, N, scheme)
        if not sol.success and raise_on_failure:
            raise SolverError(f"LQ-OCP (N={N}) of {lqa.name}: {sol.message}", sol.status)
        return sol
    return lq_solver(lqa, N, scheme, solver, storage=storage, settings=settings).solve(
        x0, raise_on_failure=raise_on_failure)


def lq_solver(lqa: LQApproximation, N: int, scheme, solver: str = "osqp", *,
              storage: Optional[QuadraticStorage] = None, settings: Optional[dict] = None) -> LQOCPSolver:
    """The :class:`LQOCPSolver` for these arguments, set up once per ``lqa`` (:mod:`lqempc.cache`).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> lq.lq_solver(lqa, 10, "ii") is lq.lq_solver(lqa, 10, "ii")
    True
    """
    from .cache import array_key, cached, options_key

    if not isinstance(lqa, LQApproximation):
        raise ModelError(f"lqa must be an LQApproximation, got {type(lqa).__name__}")
    N = check_horizon(N)
    s = as_scheme(scheme)
    key = (N, s.value, solver, options_key(settings),
           array_key(storage.P) if storage is not None and storage.P is not None else None)
    return cached(lqa, key, lambda: LQOCPSolver(lqa, N, s, solver, storage=storage, settings=settings),
                  "LQOCPSolver")


def lq_feedback(lqa: LQApproximation, N: int, scheme) -> dict:
    """Receding-horizon feedback of the LQ-OCP without inequality constraints.

    Returns ``u_0 = ū + K Δx̂ + k``, the closed loop ``Δx⁺ = (A + BK)Δx + Bk`` and
    its fixed point, from one backward Riccati recursion
    (:func:`lqempc.riccati.riccati_recursion`, ``O(N(n_x+n_u)³)``).

    Returns
    -------
    dict
        ``K``, ``k``, ``spectral_radius``, ``fixed_point`` (``Δx̃``, or None
        when ``I - A - BK`` is singular), ``reduced_hessian_min_eig`` (the
        smallest Riccati pivot, of the same sign), ``convex`` (reduced
        Hessian positive definite), ``feasible`` (scheme (i): ``x_N = x̄``
        reachable from every ``x̂``), ``stabilizing`` and ``reason``.

    Notes
    -----
    The map from ``Δx̂`` to ``u_0`` is affine, and the recursion gives it
    exactly; it is the LQ-OCP's minimiser only when the reduced Hessian is
    positive definite, which the same recursion decides.
    """
    from .riccati import recursion_for

    N = check_horizon(N)
    rr = recursion_for(lqa, N, scheme)
    K, kff = rr.K, rr.k
    Acl = lqa.A + lqa.B @ K
    rho = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    try:
        fp = np.linalg.solve(np.eye(lqa.nx) - Acl, lqa.B @ kff)
    except np.linalg.LinAlgError:
        fp = None
    feasible, convex = rr.feasible_everywhere, rr.strictly_convex
    if not convex:
        reason = (f"the LQ-OCP is not strictly convex ({rr.n_negative} negative, {rr.n_zero} zero "
                  f"reduced-Hessian eigenvalues): it has no unique minimiser, so no feedback")
    elif not feasible:
        reason = (f"x_N = x̄ is reachable only from a {lqa.nx - rr.reach_constraints.shape[0]}-dimensional "
                  f"subspace of initial states; on it the closed-loop spectral radius is {rho:.4g}")
    elif rho < 1:
        reason = f"strictly convex, closed-loop spectral radius {rho:.4g} < 1"
    else:
        reason = f"strictly convex, but the closed-loop spectral radius is {rho:.4g} >= 1"
    return {"K": K, "k": kff, "spectral_radius": rho, "fixed_point": fp,
            "reduced_hessian_min_eig": rr.min_pivot, "convex": convex, "feasible": feasible,
            "stabilizing": bool(feasible and convex and rho < 1), "reason": reason}
