"""FATROP (CasADi's ``fatrop`` plugin) as a backend of :class:`lqempc.OCPSolver`.

FATROP is a structure-exploiting interior-point method for optimal control:
a Riccati recursion per iteration on the OCP's stage-wise KKT system.  It
needs the NLP in stage-wise order, ``w = (x_0, u_0, x_1, …, x_N, (u_N))``,
with each stage's gap-closing constraint ``x_{k+1} - f(x_k, u_k) = 0``
followed by its path constraints, and the initial state fixed by the bounds
of ``x_0`` (``structure_detection="auto"``).  :class:`FatropBackend` builds
that NLP for one (model, N, scheme), and maps FATROP's multipliers to
lqempc's convention (:mod:`lqempc.core.multipliers`): ``λ_0 = -lam_x(x_0)``,
``λ_{k+1} = -lam_g(gap_k)``, two-sided bound multipliers split, and in
scheme (i) ``x_N = x̄`` is the bound of ``x_N`` with ``ν = lam_x(x_N)``.

FATROP's inertia correction raises the Hessian's regularization until the
KKT matrix has the right inertia, with no bound on the number of tries: a
NaN or an overflow in the Hessian (a model evaluated where it is undefined,
such as a square root at a bound) makes it loop for ever inside one
iteration, past ``max_iter``, and nothing outside the process can stop it.
This was seen on the evaporator (:func:`lqempc.models.evaporator`; a closed
loop warm-started FATROP at the input bound ``F₂₀₀ = 0``) and on the
quadruple tank (:func:`lqempc.models.quadruple_tank`; a finite start, the
loop at a later iterate).  So FATROP is not in the default chain of
:class:`lqempc.OCPSolver`; ``method="fatrop"`` (FATROP, then Ipopt) asks for
it.  The backend starts strictly inside the bounds (as Ipopt's
``bound_push`` does) and declines when the objective, the constraints or
their first and second derivatives are not finite at that start; that
removes the first case, not the second.
"""

from __future__ import annotations

import time
from typing import Optional

import casadi as ca
import numpy as np

from ..noise import quiet
from ..model.problem import Scheme
from ..model.solution import Attempt, OCPSolution
from ..status import Status

__all__ = ["FatropBackend", "FATROP_DEFAULTS", "stagewise_nlp", "fatrop_solution", "fatrop_multipliers"]

#: lqempc's FATROP settings (a user's ``OCPOptions.fatrop`` is merged over them)
FATROP_DEFAULTS = {"print_level": 0, "tol": 1e-10, "max_iter": 500}
#: the start is moved this far inside each bound, relative to max(1, |bound|) and at most a tenth of the range
BOUND_PUSH = 1e-2


class FatropBackend:
    """FATROP on the plain OCP in stage-wise order; built on first need."""

    name = "fatrop"
    usable = True

    def __init__(self, nlp, options: "dict | None" = None):
        self.nlp = nlp
        self.options = {**FATROP_DEFAULTS, **(options or {})}
        self._solver = None
        L = nlp.layout
        self.perm = L.stage_permutation()  # stage-order position -> layout position

    def build(self) -> None:
        if self._solver is not None:
            return
        nlp = self.nlp
        N, ss, nx = nlp.N, nlp.ss, nlp.prob.nx
        wv, J, gv, eq = stagewise_nlp(nlp)
        opts = {"structure_detection": "auto", "equality": eq, "expand": True, "print_time": False,
                "error_on_fail": False, "fatrop": dict(self.options)}
        self._solver = ca.nlpsol(f"ocp_fatrop_{nlp.scheme.value}_{N}", "fatrop", {"x": wv, "f": J, "g": gv}, opts)
        lag = J + ca.sum1(gv)  # every row with a nonzero weight: its curvature shows in the Hessian
        self._finite = ca.Function("fatrop_start_check", [wv], [J, gv, ca.gradient(J, wv), ca.jacobian(gv, wv),
                                                                ca.hessian(lag, wv)[0]])
        lbw, ubw = nlp.lbw[self.perm].copy(), nlp.ubw[self.perm].copy()
        if nlp.scheme is Scheme.TERMINAL_EQUALITY:
            i = N * (nx + nlp.prob.nu)
            lbw[i:i + nx] = ubw[i:i + nx] = ss.x
        self._lbw, self._ubw = lbw, ubw
        self._lbg = np.where(np.array(eq), 0.0, -np.inf)
        self._ubg = np.zeros(len(eq))

    def solve(self, x0: np.ndarray, guess) -> tuple[Optional[OCPSolution], Attempt]:
        self.build()
        nx = self.nlp.prob.nx
        lbw, ubw = self._lbw.copy(), self._ubw.copy()
        lbw[:nx] = ubw[:nx] = x0
        w0 = _pushed_inside(np.asarray(guess.w, float)[self.perm], lbw, ubw)
        t0 = time.perf_counter()
        if not all(np.all(np.isfinite(np.asarray(ca.DM(v)))) for v in self._finite(w0)):
            return None, Attempt(self.name, Status.DECLINED, "the model is not finite at the start point (a NaN "
                                 "there would stall FATROP's inertia correction)", time.perf_counter() - t0)
        try:
            with quiet():
                res = self._solver(x0=w0, lbx=lbw, ubx=ubw, lbg=self._lbg, ubg=self._ubg)
        finally:
            dt = time.perf_counter() - t0
        st = self._solver.stats()
        ok = bool(st.get("success", False))
        sol = fatrop_solution(self.nlp, self.perm, res, st, dt, ok)
        return sol, Attempt(self.name, sol.status, "" if sol.success else f"return status {st.get('return_status')}", dt)


def stagewise_nlp(nlp) -> tuple:
    """The plain OCP in stage-wise order ``(x_0, u_0, x_1, …, x_N, (u_N))``: ``(w, J, g, equality flags)``."""
    prob, N, ss, L = nlp.prob, nlp.N, nlp.ss, nlp.layout
    nx, nu, nh = prob.nx, prob.nu, prob.nh
    X = [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)]
    U = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
    w, g, eq, J = [], [], [], 0
    for k in range(N):
        w += [X[k], U[k]]
        g.append(X[k + 1] - prob.f(X[k], U[k]))
        eq += [True] * nx
        if nh:
            g.append(prob.h(X[k], U[k]))
            eq += [False] * nh
        J += prob.ell(X[k], U[k])
    w.append(X[N])
    if L.aux:
        uN = ca.SX.sym("uN", nu)
        w.append(uN)
        g.append(prob.h(X[N], uN))
        eq += [False] * nh
    if nlp.scheme is Scheme.LINEAR_PENALTY:
        J += ca.dot(ss.lam, X[N])
    return ca.vertcat(*w), J, ca.vertcat(*g), eq


def fatrop_multipliers(nlp, lX, lU, luN, lg) -> tuple:
    """``(λ, μ, ν)`` in lqempc's convention from FATROP's bound multipliers (layout order) and row multipliers.

    FATROP's rows are put in the layout's order and sign, then mapped as every other solver's
    (:meth:`lqempc.model.layout.OCPLayout.multipliers`): its gap rows are ``x_{k+1} - f`` where the layout has
    ``f - x_{k+1}``, and ``x_0`` (and in scheme (i) ``x_N``) are fixed by its bounds where the layout has rows.
    """
    prob, N, L = nlp.prob, nlp.N, nlp.layout
    nx, nh = prob.nx, prob.nh
    per = nx + nh
    stages = lg[:N * per].reshape(N, per)
    lam_g = np.zeros(L.ng)
    lam_g[L.i_init] = -lX[0]
    lam_g[L.i_dyn] = -stages[:, :nx].reshape(-1)
    mh = np.zeros((N + 1, nh))
    mh[:N] = stages[:, nx:]
    if L.aux:
        mh[N] = lg[N * per:]
    lam_g[L.i_h] = mh.reshape(-1)
    lXb = lX.copy()
    lXb[0] = 0.0  # x_0 is fixed: its multiplier is λ_0
    if nlp.scheme is Scheme.TERMINAL_EQUALITY:
        lam_g[L.i_term], lXb[N] = lX[N], 0.0
    return L.multipliers(lam_g, L.pack(lXb, lU, luN))


def fatrop_solution(nlp, perm: np.ndarray, res, st, dt: float, ok: bool) -> OCPSolution:
    """FATROP's result (stage-wise order) as an :class:`OCPSolution` in the layout, with its status."""
    L = nlp.layout
    ws = np.asarray(res["x"]).ravel()
    w = np.empty_like(ws)
    w[perm] = ws
    X, U, uN = L.unpack(w)
    lx = np.empty_like(ws)
    lx[perm] = np.asarray(res["lam_x"]).ravel()
    lam, mu, nu_t = fatrop_multipliers(nlp, *L.unpack(lx), np.asarray(res["lam_g"]).ravel())
    finite = bool(np.all(np.isfinite(w)) and np.all(np.isfinite(lam)))
    status = Status.SOLVED if ok and finite else (Status.MAX_ITER if "iter" in str(st.get("return_status", ""))
                                                  else Status.FAILED)
    its = int(st.get("iter_count", 0))
    msg = (f"fatrop: converged after {its} iterations" if status is Status.SOLVED
           else f"fatrop failed: return status {st.get('return_status')}")
    return OCPSolution(x=X.copy(), u=U.copy(), lam=lam, mu=mu, cost=float(res["f"]), success=status is Status.SOLVED,
                       status=status, message=msg, solver="fatrop", solve_time=dt, scheme=nlp.scheme,
                       terminal_multiplier=nu_t, u_terminal=None if uN is None else uN.copy(), iterations=its)


def _pushed_inside(w: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """``w`` clipped into ``[lb, ub]`` and moved strictly inside each finite bound of a variable that is not fixed."""
    w = np.clip(w, lb, ub)
    free = ub > lb
    rng = np.where(np.isfinite(ub - lb), ub - lb, np.inf)
    push = np.minimum(BOUND_PUSH * np.maximum(1.0, np.abs(np.where(np.isfinite(lb), lb, 0.0))), 0.1 * rng)
    w = np.where(free & np.isfinite(lb), np.maximum(w, lb + push), w)
    push = np.minimum(BOUND_PUSH * np.maximum(1.0, np.abs(np.where(np.isfinite(ub), ub, 0.0))), 0.1 * rng)
    return np.where(free & np.isfinite(ub), np.minimum(w, ub - push), w)
