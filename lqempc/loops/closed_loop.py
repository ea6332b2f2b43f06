"""Closed-loop EMPC simulation, the paper's equation (3)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .._compat import keyword_only
from ..core.buffered import Buffered
from ..exceptions import ModelError
from ..options import OCPOptions
from ..ocp.solver import OCPSolver, ocp_solver, shift_solution
from ..core.results import Result
from ..model.problem import EconomicOCP, Scheme, as_scheme, check_horizon, check_state, check_steps
from ..steady.sop import SteadyState, default_steady_state

__all__ = ["ClosedLoop", "simulate_closed_loop", "closed_loop_steps", "stage_cost_sum"]


@dataclass(frozen=True)
class ClosedLoop(Result):
    """A closed-loop run ``x̂_{i+1} = f(x̂_i, κ(x̂_i))``.

    Attributes
    ----------
    x : ndarray, shape (T+1, nx)
    u : ndarray, shape (T, nu)
        For the ``T <= steps`` steps taken.
    success : bool
        Every OCP along the run was solved.
    deviation : float
        Final ``|x̂_T - x̄|`` (Euclidean norm).
    statuses : tuple of str
        Solver status of each OCP (including a failed last one).
    solvers : tuple of str
        Which solver produced each step (``newton-riccati``, ``sqpmethod/qrqp`` or ``ipopt``).
    failed_step : int or None
        Index of the OCP that failed.
    stopped_early : bool
        The run stopped at a fixed point (``max_j |x̂_{i+1,j} - x̂_{i,j}| / s_j <= fixed_point_tol``, ``s``
        the states' scales).
    jumps : tuple of int
        With ``accelerate=True``: the indices ``j`` where ``x[j]`` is an
        extrapolated state (:mod:`lqempc.core.fixed_point`), not ``f(x[j-1], u[j-1])``.
    solve_times : ndarray
        Wall time of each OCP solve.
    scheme : Scheme
    N : int

    Examples
    --------
    >>> import lqempc as lq
    >>> cl = lq.simulate_closed_loop(lq.models.cstr(), [0.3, 0.6], 10, "iii", 30)
    >>> cl.success, cl.steps, cl.x.shape
    (True, 30, (31, 2))
    """

    x: np.ndarray
    u: np.ndarray
    success: bool
    deviation: float
    statuses: tuple = ()
    solvers: tuple = ()
    failed_step: Optional[int] = None
    stopped_early: bool = False
    solve_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    scheme: Scheme = Scheme.FREE
    N: int = 0
    jumps: tuple = ()

    @property
    def steps(self) -> int:
        return self.u.shape[0]


@keyword_only("steady_state")
def simulate_closed_loop(prob: EconomicOCP, x0, N: int, scheme, steps: int, *,
                         steady_state: Optional[SteadyState] = None, solver: Optional[OCPSolver] = None,
                         options: Optional[OCPOptions] = None, method: Optional[str] = None,
                         fixed_point_tol: Optional[float] = 1e-10, warm_start: bool = True, orbit=None,
                         phase: int = 0, accelerate: bool = False) -> ClosedLoop:
    r"""Simulate the EMPC closed loop for up to ``steps`` steps.

    Parameters
    ----------
    prob : EconomicOCP
    x0 : array_like
        Initial state ``x̂_0``.
    N : int
    scheme : Scheme or str
    steps : int
        Maximum number of steps (``>= 0``).
    steady_state : SteadyState, optional
    solver : OCPSolver, optional
        A solver built for ``(prob, N, scheme)``; by default the cached one of
        :func:`lqempc.ocp.ocp_solver` for ``options`` (built on the first call only).
    options : OCPOptions, optional
    method : str, optional
        Shorthand for ``options.method`` when ``solver`` is not given.
    fixed_point_tol : float or None
        Stop early once ``max_j |x̂_{i+1,j} - x̂_{i,j}| / s_j <= fixed_point_tol``, each state over its
        scale ``s_j`` (:mod:`lqempc.model.scaling`: the same stop in any units; a fixed point
        of the closed loop); ``None`` always runs all steps.
    warm_start : bool or {"shift", "previous"}
        Warm-start each OCP from the previous solution (primal and dual):
        ``"shift"`` moves it one stage on, ``"previous"`` keeps it as it is,
        ``True`` takes the one that suits the scheme (see Notes), ``False``
        starts cold.
    orbit : PeriodicOrbit, optional
        Run the time-varying scheme along this orbit, its phase advancing by
        one each step from ``phase`` (:func:`lqempc.periodic.simulate_periodic_closed_loop`;
        ``deviation`` is then the distance to the orbit's point of the final phase).
    phase : int
        The orbit's phase at ``x0`` (with ``orbit`` only).
    accelerate : bool
        Reach the loop's fixed point by Steffensen's acceleration
        (:mod:`lqempc.core.fixed_point`; needs ``fixed_point_tol``): where the
        last states fit a linear iteration of up to three contracting modes
        (on two windows, with the same limit), that limit is extrapolated and
        the loop goes on from there, stopping only where a closed-loop step moves
        the state by at most ``fixed_point_tol``.  The final state is then a
        verified fixed point; the trajectory is not the plain loop's after the
        first jump (``ClosedLoop.jumps``).

    Returns
    -------
    ClosedLoop
        A failed OCP ends the run with ``success=False`` and ``failed_step``.

    Notes
    -----
    With ``warm_start=True`` scheme (iii) starts from the shifted solution,
    schemes (i) and (ii) from the previous solution unshifted.  In (iii) the
    adjoint stays at :math:`\bar\lambda` up to the end of the horizon (the
    paper's point): the optimal tail sits at the turnpike, and the shift
    appends what the next solution has there.  In (ii) the adjoint falls from
    :math:`\bar\lambda` to :math:`\lambda_N = 0` on a leaving arc, in (i) it
    ends at the free terminal multiplier on an arriving arc; the shift moves
    that arc one stage early, while the previous solution has it in place and
    differs from the next one only by the step in :math:`\hat x` (the first
    Newton step is then the tangential predictor).  Median step,
    Newton–Riccati, shifted → previous solution (``python analysis/bench.py
    --section warm``, one run): scheme (ii) reactor (N = 13) 0.52 → 0.38 ms,
    reactor chain nx = 8 (N = 10) 0.81 → 0.58 ms, van de Vusse (N = 10) 9.0 →
    3.8 ms, evaporator (N = 10) 7.1 → 1.5 ms; scheme (i) van de Vusse
    (N = 15) 40 → 7.6 ms, reactor (N = 7) 0.53 → 0.49 ms; scheme (iii) at
    N = 20 the shift is as fast or faster (reactor 0.30 against 0.39 ms, van
    de Vusse 6.1 against 6.0 ms).

    Examples
    --------
    Scheme (iii) drives the reactor to ``x̄`` (the uncontrollable mode
    contracts by 0.88 per step), scheme (ii) to an offset:

    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> a = lq.simulate_closed_loop(prob, [0.3, 0.6], 5, "iii", 300)
    >>> b = lq.simulate_closed_loop(prob, [0.3, 0.6], 5, "ii", 300)
    >>> a.deviation < 1e-8, round(b.deviation, 4)
    (True, 0.0173)
    """
    if orbit is not None:
        from ..core.hooks import provided

        if solver is not None:
            raise ModelError("solver= and orbit= exclude each other: an orbit's loop uses one solver per phase")
        return provided("periodic.closed_loop")(prob, x0, N, scheme, steps, orbit=orbit, phase=phase,
                                             steady_state=steady_state, options=options, method=method,
                                             warm_start=warm_start)
    N = check_horizon(N)
    s = as_scheme(scheme)
    if warm_start not in (True, False, "shift", "previous"):
        raise ModelError(f"warm_start must be True, False, 'shift' or 'previous', got {warm_start!r}")
    x = check_state(prob, x0)
    steps = check_steps(steps)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    if solver is None:
        solver = ocp_solver(prob, N, s, steady_state=ss, options=options, method=method)
    elif solver.N != N or solver.scheme is not s:
        raise ModelError(f"solver is for N={solver.N}, scheme {solver.scheme.value}; "
                         f"asked for N={N}, scheme {s.value}")
    xs, us, statuses, solvers, times, jumps = [x.copy()], [], [], [], [], []
    guess = None
    failed, early = None, False
    plant = _plant(prob)
    acc = None
    sx = state_scales(prob, ss)
    if accelerate and fixed_point_tol is not None:
        from ..core.fixed_point import Steffensen

        acc = Steffensen(prob.x_lb, prob.x_ub, fixed_point_tol, scale=sx)
        acc.restart(x)
    for i in range(int(steps)):
        sol = solver.solve(x, warm_start=guess)
        statuses.append(sol.status)
        solvers.append(sol.solver)
        times.append(sol.solve_time)
        if not sol.success:
            failed = i
            break
        u = sol.u[0]
        # keep the state inside its box against round-off (bounds hold at k = 1 in the OCP)
        x_next = np.clip(plant(x, u), prob.x_lb, prob.x_ub)
        us.append(u.copy())
        xs.append(x_next)
        guess = _next_guess(sol, warm_start, s)
        if fixed_point_tol is not None and np.max(np.abs(x_next - x) / sx) <= fixed_point_tol:
            early = True
            x = x_next
            break
        jump = acc.propose(x_next) if acc is not None else None
        if jump is not None:  # the next OCP from the extrapolated limit; the stop above verifies it
            x_next = xs[-1] = jump
            jumps.append(len(xs) - 1)
        x = x_next
    X = np.array(xs)
    U = np.array(us).reshape(-1, prob.nu)
    return ClosedLoop(x=X, u=U, success=failed is None, deviation=float(np.linalg.norm(X[-1] - ss.x)),
                      statuses=tuple(statuses), solvers=tuple(solvers), failed_step=failed,
                      stopped_early=early, solve_times=np.array(times), scheme=s, N=N, jumps=tuple(jumps))


def state_scales(prob: EconomicOCP, ss) -> np.ndarray:
    """The states' scales (:mod:`lqempc.model.scaling`) in which a closed loop's fixed-point test is measured;
    ones without a successful steady state."""
    if ss is None or not getattr(ss, "success", False):
        return np.ones(prob.nx)
    from ..lq.approximation import linearize

    return linearize(prob, ss).scaling.x


def _plant(prob: EconomicOCP):
    """``(x, u) -> f(x, u)`` through CasADi's buffer interface (:class:`lqempc.core.buffered.Buffered`): the same
    evaluation as ``prob.f(x, u)`` without its conversions to and from ``DM`` (a third of a warm reactor
    step).  One per loop: a buffer is not shared between threads."""
    f = Buffered(prob.f, (np.zeros(prob.nx),))
    return lambda x, u: f(x, u)[0].copy()


def _next_guess(sol, warm_start, scheme: Scheme):
    """The next OCP's warm start from this solution (see :func:`simulate_closed_loop`, Notes)."""
    if warm_start is False:
        return None
    if warm_start == "previous" or (warm_start is True and scheme is not Scheme.LINEAR_PENALTY):
        return sol
    return shift_solution(sol)


def closed_loop_steps(lqa, rho: float, base: int, cap: "int | None" = None) -> tuple[int, float]:
    """Closed-loop length long enough for the slowest mode to bring the deviation below ``rho``.

    The slowest mode of the LQ closed loop of scheme (iii) at a long horizon
    (its spectral radius ``r``, scaled data) contracts a deviation of the
    size of the box below ``rho`` in ``log(rho)/log(r)`` steps; half again as
    many are run, at least ``base``, at most ``cap`` (default ``2·base``: a
    loop that needs more is reported as not having converged, with the mode
    that needs it).  Returns ``(steps, r)`` (``r`` is NaN where the LQ-OCP
    has no feedback).
    """
    from ..exceptions import SolverError
    from ..lq.riccati import lq_feedback

    try:
        r = float(lq_feedback(lqa.scaled(), 50, "iii").spectral_radius)
    except (SolverError, np.linalg.LinAlgError, ValueError):  # no feedback (not convex): the base length
        return base, float("nan")
    if not (0 < r < 1):
        return base, r
    cap = 2 * base if cap is None else cap
    return int(min(cap, max(base, np.ceil(1.5 * np.log(rho) / np.log(r))))), r


def stage_cost_sum(prob: EconomicOCP, X, U) -> float:
    """``Σ_k ℓ(x_k, u_k)`` over the rows of ``U`` (and the first ``len(U)`` rows of ``X``), in one mapped call."""
    U = np.asarray(U, float)
    X = np.asarray(X, float)[:len(U)]
    return float(np.sum(np.asarray(prob.ell.map(len(U))(X.T, U.T), float)))
