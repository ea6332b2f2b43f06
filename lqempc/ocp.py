"""The nonlinear OCP (eq. original_ocp) for the three schemes, with CasADi/Ipopt."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

import casadi as ca
import numpy as np

from .exceptions import ModelError, SolverError
from .multipliers import split_two_sided
from .problem import EconomicOCP, Scheme, as_scheme, check_horizon, check_state
from .steady_state import SteadyState, solve_steady_state

__all__ = ["OCPSolution", "OCPSolver", "solve_ocp"]


@dataclass(frozen=True)
class OCPSolution:
    """Primal-dual solution of an OCP (nonlinear or LQ), in absolute coordinates.

    Attributes
    ----------
    x : ndarray, shape (N+1, nx)
    u : ndarray, shape (N, nu)
    lam : ndarray, shape (N+1, nx)
        Adjoints ``λ_0..λ_N``; ``λ_0`` multiplies ``x̂ - x_0`` and ``λ_{k+1}``
        multiplies ``f(x_k,u_k) - x_{k+1}`` (DESIGN convention).
    mu : ndarray, shape (N+1, ng)
        ``μ_k >= 0`` for the rows of ``g`` at ``k = 0..N``
        (order of :meth:`EconomicOCP.g_names`).
    cost : float
        Objective value ``Σ ℓ + V_f`` of the problem that was solved.
    success : bool
    status, message : str
        The solver's own status text, and a readable note.
    solver : str
    solve_time : float
        Wall time of the solve call, seconds.
    scheme : Scheme
    terminal_multiplier : ndarray or None
        ``ν`` of ``x_N - x̄ = 0`` in scheme (i).
    u_terminal : ndarray or None
        The auxiliary ``u_N`` of ``h(x_N, u_N) <= 0`` (models with ``h`` only).
    iterations : int
    """

    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    cost: float
    success: bool
    status: str
    message: str
    solver: str
    solve_time: float
    scheme: Scheme = Scheme.FREE
    terminal_multiplier: Optional[np.ndarray] = None
    u_terminal: Optional[np.ndarray] = None
    iterations: int = 0

    @property
    def N(self) -> int:
        return self.u.shape[0]

    def to_dict(self) -> dict:
        return {
            "x": self.x.tolist(), "u": self.u.tolist(), "lam": self.lam.tolist(),
            "mu": self.mu.tolist(), "cost": float(self.cost), "success": bool(self.success),
            "status": self.status, "message": self.message, "solver": self.solver,
            "solve_time": float(self.solve_time), "scheme": str(self.scheme),
        }


class _Layout:
    """Packing of the NLP decision vector and constraints: the one tested place.

    Decision vector ``w = [x_0, …, x_N, u_0, …, u_{N-1}, (u_N)]`` (``u_N``
    only when the model has constraints ``h``); constraint vector
    ``[x̂ - x_0, f(x_0,u_0) - x_1, …, f(x_{N-1},u_{N-1}) - x_N,
    h(x_0,u_0), …, h(x_N,u_N), (x_N - x̄)]``.
    """

    def __init__(self, nx: int, nu: int, nh: int, N: int, terminal_equality: bool):
        self.nx, self.nu, self.nh, self.N = nx, nu, nh, N
        self.aux = nh > 0
        self.nX = (N + 1) * nx
        self.nU = N * nu
        self.nw = self.nX + self.nU + (nu if self.aux else 0)
        self.i_init = slice(0, nx)
        self.i_dyn = slice(nx, nx + N * nx)
        self.i_h = slice(self.i_dyn.stop, self.i_dyn.stop + (N + 1) * nh)
        self.i_term = slice(self.i_h.stop, self.i_h.stop + (nx if terminal_equality else 0))
        self.ng = self.i_term.stop

    def pack(self, X: np.ndarray, U: np.ndarray, uN: Optional[np.ndarray] = None) -> np.ndarray:
        parts = [np.asarray(X, float).reshape(-1), np.asarray(U, float).reshape(-1)]
        if self.aux:
            parts.append(np.zeros(self.nu) if uN is None else np.asarray(uN, float).reshape(-1))
        return np.concatenate(parts)

    def unpack(self, w: np.ndarray):
        w = np.asarray(w, float).reshape(-1)
        X = w[: self.nX].reshape(self.N + 1, self.nx)
        U = w[self.nX: self.nX + self.nU].reshape(self.N, self.nu)
        uN = w[self.nX + self.nU:] if self.aux else None
        return X, U, uN

    def multipliers(self, lam_g: np.ndarray, lam_w: np.ndarray):
        """Map CasADi's ``lam_g``, ``lam_x`` to ``(λ, μ, ν)`` of the DESIGN convention."""
        nx, nu, nh, N = self.nx, self.nu, self.nh, self.N
        lam_g = np.asarray(lam_g, float).reshape(-1)
        lam = np.vstack([lam_g[self.i_init], lam_g[self.i_dyn].reshape(N, nx)])
        lX, lU, luN = self.unpack(lam_w)
        lU_full = np.vstack([lU, luN.reshape(1, nu) if luN is not None else np.zeros((1, nu))])
        xu, xl = split_two_sided(lX)
        uu, ul = split_two_sided(lU_full)
        mh = np.maximum(lam_g[self.i_h].reshape(N + 1, nh), 0.0)
        mu = np.hstack([xu, xl, uu, ul, mh])
        nu_t = lam_g[self.i_term].copy() if self.i_term.stop > self.i_term.start else None
        return lam, mu, nu_t


class OCPSolver:
    """The nonlinear OCP of one (model, N, scheme), built once and solved many times.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
        Horizon.
    scheme : Scheme or {"i", "ii", "iii"}
    steady_state : SteadyState, optional
        Supplies ``x̄`` (scheme i) and ``λ̄`` (scheme iii); solved if omitted.
    ipopt_options : dict, optional
        Extra Ipopt options (merged over lqempc's defaults).

    Notes
    -----
    Path constraints are imposed at ``k = 0..N`` (eq. original_ocp_pc).  At
    ``k = N`` the paper's ``g(x_N, u_N)`` has no ``u_N`` in the OCP; lqempc
    reads it as "``x_N`` lies in the x-projection of ``Z``": the state bounds
    hold at ``x_N`` and, when the model has constraints ``h``, an auxiliary
    ``u_N`` within the input bounds must satisfy ``h(x_N, u_N) <= 0``
    (``u_N`` enters nothing else).  At ``k = 0`` the state bounds are not
    imposed on ``x_0``: ``x_0 = x̂`` is fixed and :func:`check_state`
    already requires ``x̂`` inside them (imposing both would make the
    multipliers of ``x_0`` non-unique).
    """

    solver_name = "ipopt"

    def __init__(self, prob: EconomicOCP, N: int, scheme, steady_state: Optional[SteadyState] = None,
                 *, ipopt_options: Optional[dict] = None):
        if not isinstance(prob, EconomicOCP):
            raise ModelError(f"prob must be an EconomicOCP, got {type(prob).__name__}")
        self.prob = prob
        self.N = check_horizon(N)
        self.scheme = as_scheme(scheme)
        ss = steady_state if steady_state is not None else solve_steady_state(prob, raise_on_failure=True)
        if not ss.success:
            raise ModelError(f"the steady state of {prob.name} is a failed solve ({ss.status})")
        self.steady_state = ss
        nx, nu, nh, N = prob.nx, prob.nu, prob.nh, self.N
        te = self.scheme is Scheme.TERMINAL_EQUALITY
        self.layout = L = _Layout(nx, nu, nh, N, te)
        w = ca.SX.sym("w", L.nw)
        xhat = ca.SX.sym("xhat", nx)
        X = [w[k * nx:(k + 1) * nx] for k in range(N + 1)]
        U = [w[L.nX + k * nu: L.nX + (k + 1) * nu] for k in range(N)]
        uN = w[L.nX + L.nU:] if L.aux else None
        J = 0
        dyn, hs = [], []
        for k in range(N):
            J += prob.ell(X[k], U[k])
            dyn.append(prob.f(X[k], U[k]) - X[k + 1])
            hs.append(prob.h(X[k], U[k]))
        if L.aux:
            hs.append(prob.h(X[N], uN))
        if self.scheme is Scheme.LINEAR_PENALTY:
            J += ca.dot(ss.lam, X[N])
        g = [xhat - X[0]] + dyn + hs
        if te:
            g.append(X[N] - ss.x)
        g = ca.vertcat(*g)
        self._lbg = np.concatenate([np.zeros(L.i_h.start), np.full((N + 1) * nh, -np.inf),
                                    np.zeros(L.i_term.stop - L.i_term.start)])
        self._ubg = np.zeros(L.ng)
        inf = np.full(nx, np.inf)
        self._lbw = L.pack(np.vstack([-inf] + [prob.x_lb] * N), np.tile(prob.u_lb, (N, 1)), prob.u_lb)
        self._ubw = L.pack(np.vstack([inf] + [prob.x_ub] * N), np.tile(prob.u_ub, (N, 1)), prob.u_ub)
        ipopt = {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 500, "bound_relax_factor": 0.0,
                 "mu_strategy": "adaptive"}
        ipopt.update(ipopt_options or {})
        opts = {"ipopt": ipopt, "print_time": False, "error_on_fail": False}
        self._nlp = ca.nlpsol(f"ocp_{self.scheme.value}_{N}", "ipopt",
                              {"x": w, "p": xhat, "f": J, "g": g}, opts)

    def initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """Default guess: ``x_0 = x̂``, the steady state elsewhere."""
        ss, N = self.steady_state, self.N
        X = np.tile(ss.x, (N + 1, 1))
        X[0] = x0
        return self.layout.pack(X, np.tile(ss.u, (N, 1)), ss.u)

    def solve(self, x0, *, warm_start: "OCPSolution | np.ndarray | None" = None,
              raise_on_failure: bool = False) -> OCPSolution:
        """Solve from ``x̂ = x0``.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
        warm_start : OCPSolution or ndarray, optional
            A previous solution (used as is, e.g. already shifted) or a packed
            decision vector.
        raise_on_failure : bool
            Raise :class:`SolverError` instead of returning ``success=False``.
        """
        x0 = check_state(self.prob, x0)
        if warm_start is None:
            w0 = self.initial_guess(x0)
        elif isinstance(warm_start, OCPSolution):
            w0 = self.layout.pack(warm_start.x, warm_start.u, warm_start.u_terminal)
        else:
            w0 = np.asarray(warm_start, float).reshape(-1)
            if w0.size != self.layout.nw:
                raise ModelError(f"warm_start must have {self.layout.nw} entries, got {w0.size}")
        t0 = time.perf_counter()
        res = self._nlp(x0=w0, p=x0, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg, ubg=self._ubg)
        dt = time.perf_counter() - t0
        st = self._nlp.stats()
        return self._solution(res, st, dt, raise_on_failure)

    def _solution(self, res, st, dt, raise_on_failure) -> OCPSolution:
        L = self.layout
        w = np.asarray(res["x"]).reshape(-1)
        X, U, uN = L.unpack(w)
        lam, mu, nu_t = L.multipliers(res["lam_g"], res["lam_x"])
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(w)))
        status = str(st.get("return_status", "unknown"))
        msg = (f"{self.solver_name}: {status} after {st.get('iter_count', 0)} iterations"
               if ok else f"{self.solver_name} failed: {status}")
        if not ok and raise_on_failure:
            raise SolverError(f"OCP (N={self.N}, scheme {self.scheme.value}) of {self.prob.name}: {msg}",
                              status)
        return OCPSolution(
            x=X.copy(), u=U.copy(), lam=lam, mu=mu, cost=float(res["f"]), success=ok,
            status=status, message=msg, solver=self.solver_name, solve_time=dt, scheme=self.scheme,
            terminal_multiplier=nu_t, u_terminal=None if uN is None else uN.copy(),
            iterations=int(st.get("iter_count", 0)),
        )


def solve_ocp(prob: EconomicOCP, x0, N: int, scheme, steady_state: Optional[SteadyState] = None,
              *, warm_start=None, raise_on_failure: bool = False, **solver_options) -> OCPSolution:
    """Solve the nonlinear OCP (eq. original_ocp) once.

    Builds an :class:`OCPSolver`; for repeated solves build it yourself and
    call :meth:`OCPSolver.solve`.

    Parameters
    ----------
    prob : EconomicOCP
    x0 : array_like, shape (nx,)
        Initial state ``x̂``.
    N : int
        Horizon (positive integer).
    scheme : Scheme or {"i", "ii", "iii"}
    steady_state : SteadyState, optional
    warm_start : OCPSolution or ndarray, optional
    raise_on_failure : bool
    **solver_options
        Passed to :class:`OCPSolver`.

    Returns
    -------
    OCPSolution

    Notes
    -----
    The Euler–Lagrange equations (eq. NCO) hold at the solution in the
    DESIGN sign convention:
    ``λ_k = f_xᵀ λ_{k+1} + ℓ_x + g_xᵀ μ_k``,
    ``0 = f_uᵀ λ_{k+1} + ℓ_u + g_uᵀ μ_k`` for ``k < N`` and
    ``λ_N = ∇V_f(x_N) + g_xᵀ μ_N`` (ii, iii) or ``ν + g_xᵀ μ_N`` (i).
    """
    check_state(prob, x0)
    solver = OCPSolver(prob, N, scheme, steady_state, **solver_options)
    return solver.solve(x0, warm_start=warm_start, raise_on_failure=raise_on_failure)
