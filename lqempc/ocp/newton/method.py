r"""Newton–Riccati: the structure-exploiting fast path of the nonlinear OCP, active constraints included.

Near the turnpike the economic OCP is locally an equality-constrained NLP in
the stage-wise variables :math:`(x_k, u_k)`: the dynamics, and the
constraints that are active there held with equality (a *working set*).  Its
Newton step is an LQ problem whose KKT system a time-varying Riccati
recursion solves in :math:`O(N n_x^3)`; the same recursion decides whether
the reduced Hessian on the face of the working set is positive definite.
Around the Newton iterations a primal-dual active-set loop changes the
working set: a row whose multiplier turns negative leaves it, a row that is
violated joins it.  A converged point is returned only when every multiplier
of the working set is non-negative and every other row holds: it is then a
KKT point of the full OCP with its :math:`\mu`, and a strict local minimiser
(reduced Hessian positive definite on the face of the strictly active rows).

Rows of the working set enter the recursion stage by stage
(:mod:`lqempc.ocp.newton.stage_rows`): input and mixed rows through the inputs of their
stage, state rows through the linearised dynamics of the stage before, and
rows a stage's inputs cannot hold carried back to the stage before
(:mod:`lqempc.ocp.newton.rows`).  In scheme (i) the terminal equality enters as
``ν`` in the recursion's state; where those free-end pivots are indefinite
it is held as rows carried back instead, and the pivots are those of the
reduced Hessian on ``{x_N = x̄}`` (:attr:`RiccatiNewton.rows_step`).

What chose this handling of active rows, measured in closed loops of scheme
(iii), N = 20 (``python analysis/bench.py --section peers``), against the
same NLP in stage-wise order solved by Ipopt and by FATROP:

- van de Vusse, its heat input on its bound at every stage: every warm start
  had declined (the plain shift left the repeated last input's bound out of
  the working set; a singular last pivot), and the cold retry from the steady
  state cost 17 ms a step.  With the bound's multiplier kept by
  :func:`lqempc.shift_solution`, single-input bounds reduced without an SVD,
  and the forward pass compiled: 10–15 ms a step against FATROP's 15–20.
- van de Vusse, scheme (ii), both inputs on bounds: the heat input's
  multiplier (3·10⁻⁷ per kJ/h) fell below an absolute threshold and left the
  working set; in units-free terms (multipliers times row scales) every
  closed-loop step runs here.
- The jacketed CSTR holds three rows on two inputs at one stage (its feed
  bound, the jacket's ``h``, ``T ≤ T_max`` next): carried back, Ipopt's
  solutions are polished to certified KKT points; its warm starts still
  decline (a full Newton step from the shifted guess leaves the inputs' range
  by orders of magnitude), and Ipopt solves those steps.  Its closed loop
  settles into a period-2 cycle, whose states :class:`lqempc.OCPSolver`
  recognises (:mod:`lqempc.ocp.recall`): 24 of its 30 steps are then certified in
  zero iterations, 0.61 ms a step (median; mean 5.2 ms) against FATROP's 13.3.
- The evaporator: Newton–Riccati and Ipopt end at different local minima
  (Δu 0.3 of the range); the closed loop of Newton–Riccati's earns 1 % more
  over 30 steps (the bench's "Δclosed loop").  With ``X₂ ≥ 25`` held at
  every stage, its 4.8 ms step spent 2.9 ms reducing the stages one by one;
  where no stage carries rows back they are reduced all at once
  (:mod:`lqempc.ocp.newton.batch`), their multipliers and the residuals' row
  terms stacked, and the recursions compiled for the reduced width: 1.6 ms
  (FATROP 1.8 ms), van de Vusse 9.0 → 6.6 ms (FATROP 15.2 ms).

- The reactor and the reactor chain at nx = 8, interior: a warm step is one
  or two Newton iterations, and four fifths of its time were the overhead of
  some forty numpy and CasADi calls around them.  Fused into one CasADi
  function per iteration (:mod:`lqempc.ocp.newton.fused`): 0.30 → 0.09 ms and
  0.54 → 0.28 ms a step (FATROP 0.31 and 0.75 ms, the same run).
- The evaporator and van de Vusse, a bound held at every stage: the same
  fusion for a working set of bounds (:mod:`lqempc.ocp.newton.fused_rows`, one
  saddle-point system per stage): 1.72 → 0.56 ms and 6.17 → 3.65 ms a step
  (FATROP 1.64 and 14.1 ms).

Written here by hand, not taken from a QP solver, because none of those
CasADi offers fitted the interior case when measured (nx = 64, N = 20 on
``models.cstr_chain``, one warm-started SQP iteration of the unrotated OCP,
against 35–80 ms for a whole plain warm-started Ipopt solve): ``qrqp`` spent
64 ms on the sparse QR of one KKT matrix, OSQP 124 ms, qpOASES 3.3 s, and
``ipqp`` and ProxQP failed on the unrotated Hessian, which is indefinite
although its reduced Hessian is not.  One Newton step here is one Riccati
recursion, about 2 ms at that size.  The measurements that chose the handling
of active constraints are in :mod:`lqempc.ocp.backends`.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .stages import StageModel, Stages
from .fused import FusedIteration, interior_start
from .fused_rows import FusedRows, rows_start
from ...core.hooks import provide
from .result import NewtonResult
from .step import NewtonStep
from ...lq.riccati.homogeneous import NOT_PD
from ...model.problem import EconomicOCP, Scheme
from ...model.scaling import row_scales as scaled_rows, variable_scales
from .stage_rows import initial_working_set, update_working_set
from ...steady.sop import SteadyState

__all__ = ["NewtonResult", "RiccatiNewton", "newton_step", "kkt_residuals", "converged", "row_scales"]


class RiccatiNewton:
    r"""Full-step Newton on the OCP's KKT conditions with a working set of active rows.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
    scheme : Scheme
        Any of the three; the terminal equality ``x_N = x̄`` of (i) enters
        the recursion with its multiplier ``ν``.
    steady_state : SteadyState
        Its ``λ̄`` is the terminal gradient of scheme (iii).
    tol : float
        Infinity-norm tolerance on the gaps, the working-set rows and the
        Lagrangian's gradient, units-free (:func:`kkt_residuals`: each over
        its scale, :mod:`lqempc.model.scaling`); also the threshold of a scaled
        multiplier that counts as zero.  1e-10 of each range, so that a
        closed loop's fixed-point test (1e-10 of each range a step) can tell
        convergence from the solves' accuracy.
    max_iter : int
        Newton steps per working set.
    max_changes : int
        Changes of the working set before the fast path gives up.

    Notes
    -----
    At an iterate :math:`(x, u, \lambda, \mu)` the step solves the LQ problem

    .. math:: \min \sum_{k<N} \tfrac12 \delta z_k^\top H_k \delta z_k
              + \nabla\ell_k^\top \delta z_k + V_f'^\top \delta x_N
              \quad\text{s.t.}\quad \delta x_0 = \hat x - x_0,\;
              \delta x_{k+1} = A_k\delta x_k + B_k\delta u_k + f_k - x_{k+1},\;
              E_k \delta z_k + e_k = 0,

    :math:`H_k = \nabla^2_{zz}(\ell + \lambda_{k+1}^\top f + \mu_{h,k}^\top h)`,
    with the working set's rows :math:`E_k` (:mod:`lqempc.ocp.newton.stage_rows`), by the
    backward recursion :math:`Q^{vv}_k = \ldots`,
    :math:`P_k = Q^{xx}_k - Q^{vx\top}_k (Q^{vv}_k)^{-1} Q^{vx}_k` on the
    inputs left free by the rows; its adjoints :math:`\lambda_k = P_k\delta
    x_k + p_k` (plus the state rows' :math:`g_x^\top\mu_k`) are the new
    multipliers.  The reduced Hessian of the step is positive definite if and
    only if every pivot :math:`Q^{vv}_k` is (a Cholesky factorisation
    decides).  Anything else (no convergence, an indefinite pivot, dependent
    rows, a working set that does not settle) is reported as a failure, and
    :class:`~lqempc.OCPSolver` takes the next method.
    """

    def __init__(self, prob: EconomicOCP, N: int, scheme: Scheme, steady_state: SteadyState,
                 *, tol: float = 1e-10, max_iter: int = 10, max_changes: int = 8):
        self.prob, self.N, self.scheme, self.ss = prob, N, scheme, steady_state
        self.tol, self.max_iter, self.max_changes = tol, max_iter, max_changes
        self.stages = StageModel(prob, N)
        self.rows = self.stages.rows
        self.qN = steady_state.lam.copy() if scheme is Scheme.LINEAR_PENALTY else np.zeros(prob.nx)
        self.row_scale = row_scales(prob, steady_state, self.stages)
        self.sx, self.sz, self.cost_scale = units(prob, steady_state)
        self._rows_step = None
        self._fused = None if FusedIteration.applies(self) else False
        self._fused_rows: dict = {}
        self._rows_misses: dict = {}
        self.step = NewtonStep(prob.nx, prob.nu, N, scheme, steady_state.x, self.qN, self.rows)

    def terminal_u(self, uN: Optional[np.ndarray]) -> np.ndarray:
        return np.asarray(self.ss.u if uN is None else uN, float).reshape(-1)

    def _evaluate(self, X, U, lam, mu, uN) -> Stages:
        return self.stages.evaluate(X, U, lam, mu, self.terminal_u(uN))

    @property
    def fused(self) -> "FusedIteration | None":
        """The interior iteration compiled into one function (:mod:`lqempc.ocp.newton.fused`; built on first
        need), or None where the stages are too large for it or the scheme is (i)."""
        if self._fused is None:
            self._fused = FusedIteration(self)
        return self._fused or None

    def fused_rows(self, W: np.ndarray) -> "FusedRows | None":
        """The iteration with the bounds of ``W`` held, compiled into one function (:mod:`lqempc.ocp.newton.fused_rows`),
        one per working set (the last eight kept: a closed loop keeps its working set from step to step);
        None where it does not apply."""
        key = W.tobytes()
        if key not in self._fused_rows:
            if len(self._fused_rows) >= 8:
                self._fused_rows.pop(next(iter(self._fused_rows)))
            self._fused_rows[key] = FusedRows(self, W) if FusedRows.applies(self, W) else None
        return self._fused_rows[key]

    @property
    def tol_g(self) -> float:
        """How far a scaled row (its value over its scale, :mod:`lqempc.model.scaling`) may exceed 0 and still
        hold."""
        return self.tol

    @property
    def tol_mu(self) -> float:
        """Below which a scaled working-set multiplier (``μ_j s_j / c``: row scale over cost scale) counts
        as zero."""
        return self.tol

    def scaled_mu(self, mu: np.ndarray) -> np.ndarray:
        """``μ_j s_j / c`` at every stage: the multipliers in units-free terms."""
        return mu * (self.row_scale / self.cost_scale)

    def _rows_handed_over(self, W: np.ndarray) -> None:
        """A fused start on ``W`` that gave no result: after three in a row, that working set keeps the stepwise
        path (Williams–Otto's scheme (iii) loops handed over at every step: their rows stall the explicit
        solves)."""
        key = W.tobytes()
        if len(self._rows_misses) > 64:
            self._rows_misses.clear()
        self._rows_misses[key] = self._rows_misses.get(key, 0) + 1
        if self._rows_misses[key] >= 3:
            self._fused_rows[key] = None

    @property
    def rows_step(self) -> NewtonStep:
        """The step of scheme (i) with ``x_N = x̄`` held as rows carried back (built on first need).

        The step with ``ν`` in ``x̂`` tests the pivots of the free end, which
        suffice but are not necessary: an economic cost can make the free-end
        Hessian indefinite while the Hessian on ``{x_N = x̄}`` is positive
        definite (van de Vusse from its hardest states: every Newton–Riccati
        start and every polish of Ipopt's solution declined).  Carried back
        as rows, the terminal equality leaves the pivots of the reduced Hessian
        itself (:mod:`lqempc.ocp.newton.rows`).
        """
        if self._rows_step is None:
            self._rows_step = NewtonStep(self.prob.nx, self.prob.nu, self.N, self.scheme, self.ss.x, self.qN,
                                         self.rows, terminal_rows=True)
        return self._rows_step

    def initial_working_set(self, mu: Optional[np.ndarray]) -> np.ndarray:
        """Rows with a multiplier in ``mu`` (a warm start), else the steady state's active rows at every stage."""
        return initial_working_set(self.rows, self.N, mu, self.ss.mu, self.row_scale)

    def solve(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, lam: Optional[np.ndarray],
              uN: Optional[np.ndarray] = None, nu: Optional[np.ndarray] = None, mu: Optional[np.ndarray] = None,
              active: Optional[np.ndarray] = None) -> NewtonResult:
        """Newton iterations from ``(X, U, lam, mu)`` with a working set (default
        :meth:`initial_working_set`; ``active``: the one to start from).  ``lam = None``: ``λ̄`` at every
        stage; ``nu``: the multiplier of ``x_N = x̄`` in scheme (i), ``λ̄`` when omitted."""
        N, ng = self.N, self.rows.ng
        X, U = np.array(X, float), np.array(U, float)
        lam = np.tile(self.ss.lam, (N + 1, 1)) if lam is None else np.array(lam, float)
        nu = (self.ss.lam.copy() if nu is None else np.array(nu, float)) if self.scheme is Scheme.TERMINAL_EQUALITY \
            else None
        W = self.initial_working_set(mu) if active is None else np.array(active, bool).copy()
        mu = np.where(W, np.asarray(mu, float), 0.0) if mu is not None and np.shape(mu) == (N + 1, ng) \
            else np.zeros((N + 1, ng))
        total, st0, first = 0, None, 0
        if not W.any() and self.max_iter > 0 and self.fused is not None:  # interior: iteration 1 in one call
            r = interior_start(self, x0, X, U, lam, uN)
            if isinstance(r, NewtonResult):
                return r
            if r is not None:
                X, U, lam, first = r
        elif W.any() and self.max_iter > 0 and self.fused_rows(W) is not None:  # bounds held: the same, fused
            r = rows_start(self, x0, X, U, lam, mu, uN, W)
            if isinstance(r, NewtonResult):
                self._rows_misses.pop(W.tobytes(), None)
                return r
            self._rows_handed_over(W)
            if r is not None:
                X, U, lam, mu, first = r
        for _ in range(self.max_changes + 1):
            r = self._newton(x0, X, U, lam, mu, nu, uN, W, st0, first)
            first = 0
            if isinstance(r[0], str):
                return NewtonResult(False, r[0], X, U, lam, float("nan"), total + r[1], nu)
            X, U, lam, mu, nu, st, its = r
            total += its
            g = st.g / self.row_scale
            g[N, 2 * self.prob.nx:] = -np.inf  # rows of the auxiliary u_N are checked apart
            if update_working_set(W, self.scaled_mu(mu), g, self.tol_mu, self.tol_g):
                mu_h = mu[:N, ng - self.prob.nh:].copy()
                mu = np.where(W, mu, 0.0)
                # the iterate is unchanged: its stage data stand unless a dropped row of h changes the Hessian
                st0 = st if np.array_equal(mu_h, mu[:N, ng - self.prob.nh:]) else None
                continue
            return converged(self, x0, X, U, lam, mu, nu, uN, W, st, total)
        return NewtonResult(False, "working set did not settle", X, U, lam, float("nan"), total, nu)

    def _newton(self, x0, X, U, lam, mu, nu, uN, W, st0: Optional[Stages] = None, first: int = 0):
        """Newton steps on one working set: the converged iterate, or ``(reason, iterations)``;
        ``st0``: the stage data at the start point, when already evaluated; ``first``: steps already
        taken on this working set (the fused first iteration)."""
        for it in range(first, self.max_iter + 1):
            try:  # a model outside its domain (an integrator, a log) fails here: decline, never raise
                st = st0 if it == 0 and st0 is not None else self._evaluate(X, U, lam, mu, uN)
            except RuntimeError as exc:
                return f"evaluation failed ({str(exc).splitlines()[0][:120]})", it
            with np.errstate(over="ignore", invalid="ignore"):  # one sum: NaN or inf anywhere shows in it
                finite = np.isfinite(float(st.F.sum() + st.H.sum() + st.G.sum() + lam.sum()))
            if not finite:
                return "not finite", it
            pr, du = kkt_residuals(self, x0, X, lam, mu, nu, st, W)
            if pr <= self.tol and du <= self.tol:
                return X, U, lam, mu, nu, st, it
            if it == self.max_iter:
                return f"no convergence in {self.max_iter} Newton steps", it
            step = newton_step(self, x0, X, st, W)
            if isinstance(step, str):
                return step, it
            X, U, lam, mu, nu = X + step[0], U + step[1], step[2], step[3], step[4]


def newton_step(nw: "RiccatiNewton", x0, X, st: Stages, W):
    """One step (:attr:`RiccatiNewton.step`; in scheme (i), where its free-end pivots are indefinite or its
    rows dependent, :attr:`RiccatiNewton.rows_step`), or the reason there is none."""
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging iterate ends as "not finite"
            step = nw.step(x0, X, st, W)
            if isinstance(step, str) and (step == NOT_PD or "not independent" in step) and \
                    nw.scheme is Scheme.TERMINAL_EQUALITY and \
                    nw.N * nw.prob.nu >= nw.prob.nx:  # else x_N = x̄ binds the inputs of every stage
                step = nw.rows_step(x0, X, st, W)  # the exact test on {x_N = x̄}
    except np.linalg.LinAlgError as exc:
        step = f"linear algebra failed ({exc})"
    return step


def kkt_residuals(nw: "RiccatiNewton", x0, X, lam, mu, nu, st: Stages, W) -> tuple[float, float]:
    """Infinity norms of the primal (gaps, working-set rows, ``x_N = x̄``) and dual residuals, units-free:
    gaps over the states' scales, rows over theirs, the Lagrangian's gradient times the variables' scales
    over the cost scale (:mod:`lqempc.model.scaling`), so that ``tol`` means the same in any units."""
    nx, N = nw.prob.nx, nw.N
    sx = nw.sx
    pr = max(np.abs((x0 - X[0]) / sx).max(), np.abs((st.F - X[1:]) / sx).max())
    if W.any():
        pr = max(pr, float(np.abs((st.g / nw.row_scale)[W]).max()))
    du = st.G + np.einsum("kij,ki->kj", st.J, lam[1:])  # ∇ℓ + [A B]ᵀ λ_{k+1}
    du[:, :nx] -= lam[:-1]
    dN = nw.qN - lam[-1]
    if mu.any():  # + G_zᵀ μ at every stage
        Gr = st.row_jacobians(nw.rows, N)
        du += np.einsum("kjz,kj->kz", Gr[:N], mu[:N])
        dN = dN + Gr[N, :, :nx].T @ mu[N]
    if nu is not None:  # x_N = x̄ with multiplier ν
        pr = max(pr, np.abs((X[-1] - nw.ss.x) / sx).max())
        dN = dN + nu
    c = nw.cost_scale
    return float(pr), float(max(np.abs(du * (nw.sz / c)).max(), np.abs(dN * (sx / c)).max()))


def converged(nw: "RiccatiNewton", x0, X, U, lam, mu, nu, uN, W, st: Stages, total: int) -> NewtonResult:
    """The converged KKT point, once its second-order conditions and the auxiliary ``u_N`` hold."""
    weak = W & (nw.scaled_mu(mu) <= nw.tol_mu)
    if weak.any() and not nw.step.pivots_positive(st, X, W & ~weak) and not (
            nw.scheme is Scheme.TERMINAL_EQUALITY and nw.rows_step.pivots_positive(st, X, W & ~weak)):
        return NewtonResult(False, "a weakly active row (multiplier 0) leaves, when released, an indefinite "
                            "reduced Hessian: a KKT point but no local minimiser", X, U, lam, float("nan"),
                            total, nu)
    uT = None
    if nw.prob.nh:
        uT = nw.stages.terminal_input(X[nw.N], nw.terminal_u(uN), nw.tol)
        if uT is None:
            return NewtonResult(False, "terminal path constraint h(x_N, u_N) <= 0 not met", X, U, lam,
                                float("nan"), total, nu)
    cost = st.cost + float(nw.qN @ X[-1])
    return NewtonResult(True, "converged", X, U, lam, cost, total, nu, uT, np.maximum(mu, 0.0), W)


def units(prob: EconomicOCP, ss: SteadyState) -> tuple:
    """``(s_x, s_z, c)``: the states', the variables' and the cost's scales (:mod:`lqempc.model.scaling`) in which
    the iteration's tests are measured; ones where the model has no LQ data at ``ss``."""
    from ...lq.approximation import linearize

    try:
        sc = linearize(prob, ss).scaling
    except Exception:  # noqa: BLE001 - a fast path may decline, never crash: the tests in the model's units
        sc = None
    if sc is None:
        return np.ones(prob.nx), np.ones(prob.nx + prob.nu), 1.0
    return sc.x.copy(), sc.z.copy(), float(sc.cost)


def row_scales(prob: EconomicOCP, ss: SteadyState, stages: StageModel) -> np.ndarray:
    """Each row's scale at the steady state, as :func:`lqempc.model.scaling.scaling_of` has it."""
    lo, hi = prob.sample_bounds
    sz, _ = variable_scales(np.concatenate([prob.x_lb, prob.u_lb]), np.concatenate([prob.x_ub, prob.u_ub]),
                            lo, hi, np.concatenate([ss.x, ss.u]))
    nz = prob.nx + prob.nu
    hz = np.asarray(stages.h(ss.x, ss.u)[1], float).reshape(prob.nh, nz) if prob.nh else np.zeros((0, nz))
    return scaled_rows(stages.rows.jacobian(np.arange(prob.ng), hz), sz)


provide("ocp.RiccatiNewton", RiccatiNewton)  # scheme (i)'s LQ-OCP (lqempc.lq.riccati.solutions) is solved by it
