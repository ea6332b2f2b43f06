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

from .dissipativity import QuadraticStorage, quadratic_storage, rotation_hessian
from .exceptions import ModelError, SolverError
from .lq import LQApproximation
from .multipliers import unrotate_adjoints
from .ocp import OCPSolution
from .problem import Scheme, as_scheme, check_horizon

__all__ = ["LQOCPSolver", "solve_lq_ocp", "lq_feedback", "SOLVERS"]

SOLVERS = ("osqp", "clarabel")

#: default tolerances (stated in the tests that rely on them)
OSQP_SETTINGS = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polishing=True,
                     polish_refine_iter=10, verbose=False)
CLARABEL_SETTINGS = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, tol_ktratio=1e-8)


class LQOCPSolver:
    """The rotated convex QP of one (LQ data, N, scheme, solver), set up once.

    Parameters
    ----------
    lqa : LQApproximation
    N : int
    scheme : Scheme or str
    solver : {"osqp", "clarabel"}
    storage : QuadraticStorage, optional
        Computed by :func:`quadratic_storage` when omitted.

    Raises
    ------
    SolverError
        When no storage makes the rotated problem convex (local strict
        dissipativity fails): lqempc never hands a solver a non-convex QP.
    """

    def __init__(self, lqa: LQApproximation, N: int, scheme, solver: str = "osqp", *,
                 storage: Optional[QuadraticStorage] = None, settings: Optional[dict] = None):
        if not isinstance(lqa, LQApproximation):
            raise ModelError(f"lqa must be an LQApproximation, got {type(lqa).__name__}")
        if solver not in SOLVERS:
            raise ModelError(f"unknown solver {solver!r}: expected one of {SOLVERS}")
        self.lqa, self.N, self.scheme, self.solver = lqa, check_horizon(N), as_scheme(scheme), solver
        st = storage if storage is not None else quadratic_storage(lqa)
        if not st.convexifies:
            raise SolverError(
                f"no quadratic storage makes the LQ-OCP of {lqa.name} convex (SDP status "
                f"{st.status}, margin {st.margin:.3g}, terminal margin {st.terminal_margin:.3g}): "
                "local strict dissipativity fails, so OSQP/Clarabel cannot be given an "
                "equivalent convex QP", st.status)
        self.storage = st
        self._build(settings or {})

    # -- assembly ------------------------------------------------------
    def _build(self, settings: dict) -> None:
        lqa, N, s = self.lqa, self.N, self.scheme
        nx, nu = lqa.nx, lqa.nu
        nh = lqa.h_rows
        aux = nh > 0
        P = self.storage.P
        Wt = rotation_hessian(lqa, P)
        PN, pN = lqa.terminal_cost(s)
        te = s is Scheme.TERMINAL_EQUALITY
        nX, nU = (N + 1) * nx, N * nu
        nv = nX + nU + (nu if aux else 0)
        self._dims = (nx, nu, nX, nU, nv, aux)
        ix = lambda k: np.arange(k * nx, (k + 1) * nx)
        iu = lambda k: np.arange(nX + k * nu, nX + (k + 1) * nu)
        # cost: Σ ½ Δz W̃ Δz + wᵀΔz + ½ Δx_N (P_N + P) Δx_N + p_Nᵀ Δx_N
        H = sp.lil_matrix((nv, nv))
        c = np.zeros(nv)
        for k in range(N):
            idx = np.concatenate([ix(k), iu(k)])
            H[np.ix_(idx, idx)] = Wt
            c[idx] = lqa.w
        HN = PN + (0 * P if te else P)  # x_N = x̄ is fixed in (i): the constant term is dropped
        H[np.ix_(ix(N), ix(N))] = HN
        c[ix(N)] += pN
        # equality rows: initial (x_0 = Δx̂), dynamics, terminal (i)
        rows, rhs = [], []
        E0 = sp.lil_matrix((nx, nv)); E0[:, ix(0)] = np.eye(nx)
        rows.append(E0.tocsr()); rhs.append(np.zeros(nx))
        Ed = sp.lil_matrix((N * nx, nv))
        for k in range(N):
            r = np.arange(k * nx, (k + 1) * nx)
            Ed[np.ix_(r, ix(k))] = lqa.A
            Ed[np.ix_(r, iu(k))] = lqa.B
            Ed[np.ix_(r, ix(k + 1))] = -np.eye(nx)
        rows.append(Ed.tocsr()); rhs.append(np.zeros(N * nx))
        if te:
            Et = sp.lil_matrix((nx, nv)); Et[:, ix(N)] = np.eye(nx)
            rows.append(Et.tocsr()); rhs.append(np.zeros(nx))
        n_eq = sum(r.shape[0] for r in rows)
        # inequality rows: C Δx + D Δu <= -ḡ at k = 0..N (finite rows only)
        ng = lqa.C.shape[0]
        irow, icols, ivals, ib, imap = [], [], [], [], []
        count = 0
        for k in range(N + 1):
            for j in range(ng):
                is_x_bound = j < 2 * nx
                is_u_bound = 2 * nx <= j < 2 * nx + 2 * nu
                if k == 0 and is_x_bound:
                    continue  # x_0 fixed
                if k == N and is_u_bound and not aux:
                    continue  # no u_N without h
                if not np.isfinite(lqa.g_bar[j]):
                    continue
                cols = list(ix(k))
                vals = list(lqa.C[j])
                ucols = iu(k) if k < N else (np.arange(nX + nU, nv) if aux else [])
                if len(ucols):
                    cols += list(ucols); vals += list(lqa.D[j])
                elif np.any(lqa.D[j] != 0):
                    continue  # an h row at k = N without u_N cannot happen (aux is on)
                for cc, vv in zip(cols, vals):
                    if vv != 0:
                        irow.append(count); icols.append(cc); ivals.append(vv)
                ib.append(-lqa.g_bar[j]); imap.append((k, j)); count += 1
        Ai = sp.csr_matrix((ivals, (irow, icols)), shape=(count, nv))
        self._A = sp.vstack(rows + [Ai]).tocsc()
        self._b_eq = np.concatenate(rhs)
        self._b_in = np.asarray(ib, float)
        self._n_eq, self._n_in = n_eq, count
        self._imap = (np.array([k for k, _ in imap], int), np.array([j for _, j in imap], int))
        self._cost_data = (lqa.W, lqa.w, PN, pN)  # for the unrotated objective, built once
        self._H = sp.triu(H.tocsc()).tocsc()
        self._Hfull = H.tocsr()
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

    # -- solve ---------------------------------------------------------
    def solve(self, x0, *, raise_on_failure: bool = False) -> OCPSolution:
        """Solve from ``x̂ = x0`` (absolute coordinates); only vectors are updated."""
        lqa = self.lqa
        nx, nu, nX, nU, nv, aux = self._dims
        x0 = np.asarray(x0, float).reshape(-1)
        if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
            raise ModelError(f"x0 must be a finite vector of length {nx}, got {x0!r}")
        dx0 = x0 - lqa.x_bar
        t0 = time.perf_counter()
        if self.solver == "osqp":
            self._l[:nx] = dx0
            self._u[:nx] = dx0
            self._osqp.update(l=self._l, u=self._u)
            res = self._osqp.solve(raise_error=False)  # a failed solve is a status, checked below
            status = str(res.info.status)
            ok = status == "solved"
            y, mult = res.x, res.y
            it = int(res.info.iter)
        else:
            self._bcl[:nx] = dx0
            self._clarabel.update(b=self._bcl)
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
        if not ok and raise_on_failure:
            raise SolverError(f"LQ-OCP (N={self.N}, scheme {self.scheme.value}) of {lqa.name}: {msg}", status)
        return self._solution(y, mult, ok, status, msg, dt, it)

    def _solution(self, y, mult, ok, status, msg, dt, it) -> OCPSolution:
        lqa, N, P = self.lqa, self.N, self.storage.P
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


def solve_lq_ocp(lqa: LQApproximation, x0, N: int, scheme, solver: str = "osqp", *,
                 raise_on_failure: bool = False, storage: Optional[QuadraticStorage] = None,
                 **settings) -> OCPSolution:
    """Solve the LQ-OCP (eq. lqr_ocp) as a convex QP.

    Parameters
    ----------
    lqa : LQApproximation
    x0 : array_like
        Initial state ``x̂`` in absolute coordinates.
    N : int
    scheme : Scheme or {"i", "ii", "iii"}
        Terminal data ``P_N = V_f,xx = 0``; ``p_N = V_f,x`` is ``0`` for (ii),
        ``λ̄`` for (iii); (i) adds ``Δx_N = 0``.
    solver : {"osqp", "clarabel"}
    raise_on_failure : bool
    storage : QuadraticStorage, optional
    **settings
        Solver settings merged over lqempc's tight defaults.

    Returns
    -------
    OCPSolution
        In absolute coordinates; ``λ``, ``μ`` in the DESIGN convention of the
        (unrotated) LQ-OCP, ``cost`` its objective in deviation coordinates.

    Notes
    -----
    The LQ-OCP in deviation coordinates ``Δz = z - z̄``:

    .. math::

        \\min \\sum_{k<N} ½ Δz_kᵀ W Δz_k + wᵀ Δz_k + ½Δx_Nᵀ P_N Δx_N + p_Nᵀ Δx_N
        \\quad\\text{s.t.}\\quad Δx_0 = x̂ - x̄,\\; Δx_{k+1} = AΔx_k + BΔu_k,\\;
        CΔx_k + DΔu_k + g(z̄) \\le 0.

    For repeated solves build an :class:`LQOCPSolver` once.
    """
    return LQOCPSolver(lqa, N, scheme, solver, storage=storage, settings=settings).solve(
        x0, raise_on_failure=raise_on_failure)


def lq_feedback(lqa: LQApproximation, N: int, scheme) -> dict:
    """Receding-horizon feedback of the LQ-OCP without inequality constraints.

    Returns ``u_0 = ū + K Δx̂ + k``, the closed loop ``Δx⁺ = (A + BK)Δx + Bk`` and
    its fixed point.  Written by hand (condensing plus one KKT solve) because
    the map from ``Δx̂`` to ``u_0`` is linear and linear algebra gives it exactly,
    with the reduced Hessian that decides whether the condensed problem is
    convex.

    Returns
    -------
    dict
        ``K``, ``k``, ``spectral_radius``, ``fixed_point`` (``Δx̃``, or None
        when ``I - A - BK`` is singular), ``reduced_hessian_min_eig``,
        ``feasible`` (scheme (i): ``x_N = x̄`` reachable from every ``x̂``),
        ``stabilizing``.

    Notes
    -----
    With ``X = Φ Δx̂ + Γ U`` the cost is ``½UᵀHU + (FΔx̂ + h)ᵀU`` + const; (i)
    adds ``Φ_N Δx̂ + Γ_N U = 0``.  The condensed problem has a unique minimiser
    when ``H`` is positive definite on the null space of the terminal
    constraint (all of ``R^{N nu}`` in (ii), (iii)).
    """
    N = check_horizon(N)
    s = as_scheme(scheme)
    A, B, W, w = lqa.A, lqa.B, lqa.W, lqa.w
    nx, nu = lqa.nx, lqa.nu
    Phi = np.zeros(((N + 1) * nx, nx))
    Gam = np.zeros(((N + 1) * nx, N * nu))
    Ak = np.eye(nx)
    for k in range(N + 1):
        Phi[k * nx:(k + 1) * nx] = Ak
        Ak = A @ Ak
        for j in range(k):
            Gam[k * nx:(k + 1) * nx, j * nu:(j + 1) * nu] = np.linalg.matrix_power(A, k - 1 - j) @ B
    Q, S, R = W[:nx, :nx], W[:nx, nx:], W[nx:, nx:]
    q, r = w[:nx], w[nx:]
    Qb = np.kron(np.eye(N + 1), Q); Qb[-nx:, -nx:] = 0.0
    Sb = np.zeros(((N + 1) * nx, N * nu)); Sb[: N * nx] = np.kron(np.eye(N), S)
    Rb = np.kron(np.eye(N), R)
    qb = np.concatenate([np.tile(q, N), lqa.terminal_cost(s)[1]])
    rb = np.tile(r, N)
    H = Gam.T @ Qb @ Gam + Gam.T @ Sb + Sb.T @ Gam + Rb
    H = 0.5 * (H + H.T)
    F = Gam.T @ Qb @ Phi + Sb.T @ Phi
    h = Gam.T @ qb + rb
    feasible = True
    if s is Scheme.TERMINAL_EQUALITY:
        GN, PN = Gam[-nx:], Phi[-nx:]
        sv = np.linalg.svd(GN, compute_uv=False)
        feasible = bool(sv.size == nx and sv.min() > 1e-10 * max(1.0, sv.max()))
        Z = _null_space(GN)
        red = Z.T @ H @ Z if Z.size else np.zeros((0, 0))
        K_kkt = np.block([[H, GN.T], [GN, np.zeros((nx, nx))]])
        rhs_x = np.vstack([-F, -PN])
        rhs_c = np.concatenate([-h, np.zeros(nx)])
        sol_x = np.linalg.lstsq(K_kkt, rhs_x, rcond=None)[0][: N * nu]
        sol_c = np.linalg.lstsq(K_kkt, rhs_c, rcond=None)[0][: N * nu]
    else:
        red = H
        sol_x = np.linalg.solve(H, -F) if np.linalg.eigvalsh(H).min() > 0 else np.linalg.lstsq(H, -F, rcond=None)[0]
        sol_c = np.linalg.lstsq(H, -h, rcond=None)[0]
    red_min = float(np.linalg.eigvalsh(red).min()) if red.size else float("inf")
    K, kff = sol_x[:nu], sol_c[:nu]
    Acl = A + B @ K
    rho = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    try:
        fp = np.linalg.solve(np.eye(nx) - Acl, B @ kff)
    except np.linalg.LinAlgError:
        fp = None
    ok = feasible and red_min > 0 and rho < 1
    return {"K": K, "k": kff, "spectral_radius": rho, "fixed_point": fp,
            "reduced_hessian_min_eig": red_min, "feasible": feasible, "stabilizing": bool(ok)}


def _null_space(M: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    u, sv, vt = np.linalg.svd(M)
    rank = int((sv > rtol * max(1.0, sv.max() if sv.size else 0.0)).sum())
    return vt[rank:].T
