r"""The nonlinear OCP (the paper's equation (1)) for the three schemes: one solver, a fallback chain of backends.

:class:`OCPSolver` builds the NLP once (:class:`lqempc.ocp.nlp.OCPNLP`) and
solves it from many initial states by the first backend of its chain
(:mod:`lqempc.ocp.backends`) that returns a successful solution; each one that
declines or fails is recorded in the solution's ``attempts``.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .._compat import keyword_only, warn_renamed
from .backends import Guess, NewtonBackend
from .chain import ColdRetry, build_chain, failed, finished, guess_from, polish
from ..exceptions import ModelError
from .nlp import OCPNLP
from ..options import OCPOptions
from ..model.problem import EconomicOCP, as_scheme, check_horizon, check_state
from .recall import SolutionRecall
from ..model.solution import Attempt, OCPSolution, shift_solution
from ..status import Status
from ..steady.sop import SteadyState, default_steady_state

__all__ = ["OCPSolution", "OCPSolver", "solve_ocp", "shift_solution", "ocp_solver", "ocp_options"]

_LEGACY = {"ipopt_options": "ipopt", "sqp_options": "sqp", "storage": "storage", "newton": "newton"}


def ocp_options(options: Optional[OCPOptions] = None, method: Optional[str] = None, **legacy) -> OCPOptions:
    """One :class:`OCPOptions` from ``options``, the shorthand ``method=`` and the old keywords.

    ``ipopt_options=``, ``sqp_options=``, ``storage=`` and ``newton=`` are the
    spellings before :class:`OCPOptions`; they still work for one release,
    with a ``DeprecationWarning``.
    """
    if options is not None and not isinstance(options, OCPOptions):
        raise ModelError(f"options must be an lqempc.OCPOptions, got {type(options).__name__}")
    opts = options if options is not None else OCPOptions()
    unknown = sorted(set(legacy) - set(_LEGACY))
    if unknown:
        raise TypeError(f"unexpected keyword argument(s) {', '.join(unknown)}")
    changes = {}
    if method is not None:
        changes["method"] = method
    for old, value in legacy.items():
        warn_renamed(f"{old}=", f"options=lq.OCPOptions({_LEGACY[old]}=...)", stacklevel=5)
        changes[_LEGACY[old]] = value if value is not None else ({} if old.endswith("options") else None)
    return opts.replace(**changes) if changes else opts


class OCPSolver:
    r"""The nonlinear OCP of one (model, N, scheme), built once and solved many times.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
        Horizon.
    scheme : Scheme or {"i", "ii", "iii"}
    steady_state : SteadyState, optional
        Supplies ``x̄`` (scheme i) and ``λ̄`` (scheme iii); solved if omitted.
    options : OCPOptions, optional
        The method (where the fallback chain starts), the Newton–Riccati
        switch, extra Ipopt / ``sqpmethod`` options and the SQP's storage.
    method : str, optional
        Shorthand for ``options.method``.
    terminal : OrbitPoint, optional
        A point ``(x̄_k, ū_k, λ̄_k, μ̄_k)`` of a periodic orbit whose ``x``
        (scheme i) and ``lam`` (scheme iii) replace the steady state's in the
        terminal ingredients (:func:`lqempc.periodic.periodic_ocp_solver`); the
        SQP, whose storage rotates about the steady state, is left out then.

    Notes
    -----
    The chain of ``method="sqp"`` (default), each taking over when the one
    before declines, fails or raises (measurements behind the order in
    :mod:`lqempc.ocp.backends`):

    1. **Newton–Riccati** (:class:`lqempc.ocp.backends.NewtonBackend`): full
       Newton steps on the KKT conditions of the *unrotated* OCP with a
       working set of active bounds and path constraints held with equality,
       each one time-varying Riccati recursion in :math:`O(N n_x^3)`, and an
       active-set loop around them (:mod:`lqempc.ocp.newton.method`).  A converged
       point is returned only if its multipliers are non-negative and every
       other row holds; it is then a KKT point of the full OCP and a strict
       local minimiser.
    2. **Rotated SQP** (:class:`lqempc.ocp.backends.SQPBackend`): the Hessian of
       the OCP's Lagrangian is indefinite for economic costs, which a
       convex-QP-based SQP cannot use; rotated by a storage
       :math:`P \succeq 0` with :math:`\tilde W(P) \succeq 0`
       (:class:`lqempc.ocp.nlp.OCPNLP`) it is positive definite near the
       turnpike, and exact-Hessian SQP converges in two or three iterations
       from a shifted guess.  Skipped when no storage convexifies, and when
       :math:`x_N = \bar x` leaves more equations than unknowns.
    3. **Ipopt** (:class:`lqempc.ocp.backends.IpoptBackend`), the last resort; a
       run that reports infeasibility, fails or runs out of iterations is
       decided by a second run with the other barrier update.

    A solution of 2–3 is polished by Newton–Riccati steps on its active set
    (exact to round-off where it applies).  ``method="fatrop"`` uses
    **FATROP** (:class:`lqempc.ocp.fatrop.FatropBackend`), the
    structure-exploiting interior-point method, on the plain OCP, then
    Ipopt; it is not in the default chain because it can loop for ever
    where the model is undefined (:mod:`lqempc.ocp.fatrop`).
    ``method="ipopt"`` uses Ipopt only.  Given a warm start, a solve from a
    state among the last few this solver solved since its last cold solve
    (a periodic closed loop, a loop at its fixed point) starts from that
    state's solution instead (:mod:`lqempc.ocp.recall`; ``OCPOptions(recall=0)``
    switches it off).  Two loops interleaved on one solver share that memory:
    give each its own solver, or start each with a cold solve.  A backend that raises (an
    integrator failing outside its domain, say) is recorded with the
    exception and the next one takes over; so is a non-finite result.

    Examples
    --------
    Build once, solve from many initial states:

    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> solver = lq.OCPSolver(prob, 10, "ii")
    >>> sols = [solver.solve(x0) for x0 in ([0.3, 0.6], [0.6, 0.3])]
    >>> [s.success for s in sols]
    [True, True]
    >>> print(np.round(sols[0].u[0], 4))
    [12.883]

    The default chain and plain Ipopt agree:

    >>> ref = lq.OCPSolver(prob, 10, "ii", method="ipopt").solve([0.3, 0.6])
    >>> bool(np.max(np.abs(ref.u - sols[0].u)) < 1e-6)
    True
    """

    @keyword_only("steady_state")
    def __init__(self, prob: EconomicOCP, N: int, scheme, *, steady_state: Optional[SteadyState] = None,
                 options: Optional[OCPOptions] = None, method: Optional[str] = None, terminal=None, **legacy):
        if not isinstance(prob, EconomicOCP):
            raise ModelError(f"prob must be an EconomicOCP, got {type(prob).__name__}")
        self.options = ocp_options(options, method, **legacy)
        self.prob = prob
        self.N = check_horizon(N)
        self.scheme = as_scheme(scheme)
        ss = steady_state if steady_state is not None or terminal is not None else default_steady_state(prob)
        if ss is not None and not ss.success:
            raise ModelError(f"the steady state of {prob.name} is a failed solve ({ss.status})")
        self.steady_state, self.terminal = ss, terminal
        self.nlp = OCPNLP(prob, self.N, self.scheme, terminal if terminal is not None else ss)
        self.backends, self.notes = build_chain(self.nlp, self.options, ss, terminal)
        self.cold_retry = ColdRetry(enabled=terminal is None)
        self.recall = SolutionRecall(prob, self.options.recall)
        self._previous: Optional[OCPSolution] = None  # the last successful solution of this solver
        self._unshifted_first = False  # Newton–Riccati starts from the unshifted previous solution first
        self.newton_backoff = NewtonBackoff()  # Newton–Riccati's warm starts
        self.polish_backoff = NewtonBackoff()  # its polish of the fallback's solution

    @property
    def method(self) -> str:
        return self.options.method

    @property
    def layout(self):
        return self.nlp.layout

    def initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """Default guess: ``x_0 = x̂``, the steady state elsewhere."""
        return self.nlp.initial_guess(x0)

    def solve(self, x0, *, warm_start: "OCPSolution | np.ndarray | None" = None,
              raise_on_failure: bool = False) -> OCPSolution:
        """Solve from ``x̂ = x0`` by the first backend of the chain that succeeds.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
        warm_start : OCPSolution or ndarray, optional
            A previous solution (used as is, e.g. already shifted by
            :func:`shift_solution`; its multipliers warm-start the SQP) or a
            packed decision vector.
        raise_on_failure : bool
            Raise :class:`SolverError` instead of returning ``success=False``.
        """
        x0 = check_state(self.prob, x0)
        previous = self._previous
        if warm_start is None:
            self.recall.clear()  # a cold solve starts a new loop: it must not depend on earlier ones
            previous = self._previous = None
            self._unshifted_first = False
            self.newton_backoff.reset()
            self.polish_backoff.reset()
        recalled = self.recall.revisited(x0) if isinstance(warm_start, OCPSolution) else None
        warm_start = recalled or warm_start  # the same x̂ seen before: its solution
        guess = guess_from(self.nlp, x0, warm_start)
        attempts, last, total = [], None, 0.0
        skip_newton = self.newton_backoff.skip()
        skip_newton = "" if recalled is not None else skip_newton  # a recalled start is certified at once
        t_newton = 0.0  # time Newton–Riccati spent declining in this solve
        for backend in self.backends:
            if not backend.usable:
                attempts.append(Attempt(backend.name, Status.DECLINED,
                                        f"failed {getattr(backend, 'failures', 0)} times in a row"))
                continue
            if skip_newton and isinstance(backend, NewtonBackend):
                attempts.append(Attempt(backend.name, Status.DECLINED, skip_newton))
                continue
            t_before = total
            two = isinstance(backend, NewtonBackend) and _shifted_from(warm_start, previous)
            starts = [(guess, ""), (guess_from(self.nlp, x0, previous), "from the previous solution, unshifted: ")] \
                if two else [(guess, "")]
            if two and self._unshifted_first:
                starts.reverse()
            sol, att = self._attempt(backend, x0, starts[0][0])
            att = Attempt(att.solver, att.status, (starts[0][1] + att.reason).rstrip(": "), att.time)
            if not _ok(sol) and two:
                # a shifted start repeats the last stage, and with it a working set the tail of the next
                # solution need not have (the column: its holdup bounds at k = N, x_D at N - 1): the previous
                # solution as it was, unshifted, before the steady state; the one that worked goes first next
                attempts.append(att)
                total += att.time
                sol, att = self._attempt(backend, x0, starts[1][0])
                att = Attempt(att.solver, att.status, (starts[1][1] + att.reason).rstrip(": "), att.time)
                if _ok(sol):
                    self._unshifted_first = not self._unshifted_first
            if not _ok(sol) and self.cold_retry.wanted(backend, warm_start):
                attempts.append(att)  # the warm start declined: once more from the steady state
                total += att.time
                sol, att = self._attempt(backend, x0, Guess(self.initial_guess(x0)))
                att = self.cold_retry.record_retry(att, _ok(sol))
            else:
                self.cold_retry.record_fallback(backend, att, _ok(sol))
            total += att.time
            if _ok(sol):
                if not isinstance(backend, NewtonBackend) and not self.polish_backoff.skip():
                    polished, dt = polish(self.backends, self.layout, x0, sol)
                    total += dt
                    self.polish_backoff.record(polished is not sol, 2.0 * dt, att.time, warm_start is not None)
                    sol = polished
                self.newton_backoff.record(isinstance(backend, NewtonBackend), t_newton,
                                           att.time, warm_start is not None)
                self.recall.add(x0, sol)
                self._previous = sol
                return finished(sol, self.notes, attempts, total)
            attempts.append(att)
            if isinstance(backend, NewtonBackend):
                t_newton += total - t_before
            last = sol if sol is not None else last
        return failed(self.nlp, guess, last, self.notes, attempts, total, raise_on_failure)

    @staticmethod
    def _attempt(backend, x0: np.ndarray, guess: Guess):
        try:
            return backend.solve(x0, guess)
        except Exception as exc:  # a fast path may decline, never crash: the next one takes over
            return None, Attempt(backend.name, Status.FAILED, f"{type(exc).__name__}: {exc}".splitlines()[0])


class NewtonBackoff:
    """Newton–Riccati not tried for a few warm solves after it declined and cost more than the solver that
    then solved (exponential back-off: 1, 2, 4, 8 solves), so that a fast path that keeps declining on a
    large model (a working set its inputs cannot hold) does not cost every closed-loop step several times
    the fallback; a success or a cold solve resets it.  Where declining is cheap (small models) nothing
    changes: Newton–Riccati is tried on every solve.  A start recalled from a state met before is always
    tried (it is certified at once), and the polish of a fallback's solution has a back-off of its own,
    engaged where a failed polish costs more than half the solve: an unpolished solution is the
    fallback's own, accurate to its tolerance."""

    MAX = 8

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.backoff, self.left = 0, 0

    def skip(self) -> str:
        """The reason to skip Newton–Riccati in this solve, or ``""``."""
        if self.left <= 0:
            return ""
        self.left -= 1
        return (f"not tried: it declined in a recent solve and cost more than the solver that then solved "
                f"(tried again in {self.left + 1} solve{'s' if self.left else ''})")

    def record(self, newton_solved: bool, t_newton: float, t_solver: float, warm: bool) -> None:
        if newton_solved:
            self.reset()
        elif warm and t_newton > t_solver:
            self.backoff = min(self.MAX, max(1, 2 * self.backoff))
            self.left = self.backoff


def _ok(sol: Optional[OCPSolution]) -> bool:
    return sol is not None and sol.success


def _shifted_from(warm, previous) -> bool:
    """``warm`` is ``previous`` shifted one stage (:func:`lqempc.shift_solution`)."""
    return (isinstance(warm, OCPSolution) and isinstance(previous, OCPSolution) and warm is not previous
            and warm.x.shape == previous.x.shape and np.array_equal(warm.x[:-1], previous.x[1:])
            and np.array_equal(warm.u[:-1], previous.u[1:]))


@keyword_only("steady_state")
def solve_ocp(prob: EconomicOCP, x0, N: int, scheme, *, steady_state: Optional[SteadyState] = None,
              options: Optional[OCPOptions] = None, method: Optional[str] = None, warm_start=None,
              raise_on_failure: bool = False, orbit=None, phase: int = 0, **legacy) -> OCPSolution:
    r"""Solve the nonlinear OCP, the paper's equation (1), once.

    Uses the :class:`OCPSolver` of :func:`ocp_solver` (built once per model,
    horizon, scheme, steady state and options, and found again on later
    calls); build one yourself for full control.

    Parameters
    ----------
    prob : EconomicOCP
    x0 : array_like, shape (nx,)
        Initial state ``x̂``.
    N : int
        Horizon (positive integer).
    scheme : Scheme or {"i", "ii", "iii"}
    steady_state : SteadyState, optional
    options : OCPOptions, optional
    method : str, optional
        Shorthand for ``options.method``.
    warm_start : OCPSolution or ndarray, optional
    raise_on_failure : bool
    orbit : PeriodicOrbit, optional
        Solve the time-varying scheme along this orbit of ``prob`` instead
        (:func:`lqempc.periodic.solve_periodic_ocp`): (i) ``x_N = x̄_{(k+N) mod P}``,
        (ii) a free end, (iii) ``V_f = λ̄_{(k+N) mod P}ᵀx_N``, warm-started on the orbit.
    phase : int
        The orbit's phase ``k`` at ``x0`` (with ``orbit`` only).

    Returns
    -------
    OCPSolution

    Notes
    -----
    The Euler–Lagrange equations (the paper's eq. (9)) hold at the solution in lqempc's
    multiplier convention: for :math:`k < N`

    .. math:: \lambda_k = f_x^\top \lambda_{k+1} + \ell_x + g_x^\top \mu_k, \qquad
              0 = f_u^\top \lambda_{k+1} + \ell_u + g_u^\top \mu_k,

    and :math:`\lambda_N = \nabla V_f(x_N) + g_x^\top \mu_N` in schemes (ii)
    and (iii) (:math:`\nabla V_f = 0` and :math:`\bar\lambda`), or
    :math:`\lambda_N = \nu + g_x^\top \mu_N` in scheme (i).

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> sol = lq.solve_ocp(prob, ss.x, 10, "iii", steady_state=ss)
    >>> print(sol.u[0], sol.lam[0])              # started at x̄, (iii) stays there
    [12.] [-100. -200.]
    >>> sol = lq.solve_ocp(prob, ss.x, 10, "ii", steady_state=ss)
    >>> print(np.round(sol.u[0], 3), sol.lam[-1])   # (ii) leaves x̄, λ_N = 0
    [12.142] [0. 0.]
    """
    check_state(prob, x0)
    if orbit is not None:
        from ..core.hooks import provided

        return provided("periodic.solve_ocp")(prob, x0, N, scheme, orbit=orbit, phase=phase,
                                              steady_state=steady_state, options=ocp_options(options, method, **legacy), warm_start=warm_start,
                                  raise_on_failure=raise_on_failure)
    solver = ocp_solver(prob, N, scheme, steady_state=steady_state,
                        options=ocp_options(options, method, **legacy))
    return solver.solve(x0, warm_start=warm_start, raise_on_failure=raise_on_failure)


@keyword_only("steady_state")
def ocp_solver(prob: EconomicOCP, N: int, scheme, *, steady_state: Optional[SteadyState] = None,
               options: Optional[OCPOptions] = None, method: Optional[str] = None, **legacy) -> OCPSolver:
    """The :class:`OCPSolver` for these arguments, built once and found again in :mod:`lqempc.core.cache`.

    The key is the steady state (by value), ``N``, the scheme and the
    options' ``key()``; the model is held weakly.  A cached solver keeps its
    state between calls (it stops trying the SQP after repeated failures).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lq.ocp_solver(prob, 10, "ii") is lq.ocp_solver(prob, 10, "ii")
    True
    >>> lq.ocp_solver(prob, 10, "ii") is lq.ocp_solver(prob, 10, "ii", options=lq.OCPOptions(newton=False))
    False
    """
    from ..core.cache import cached, make_key

    if not isinstance(prob, EconomicOCP):
        raise ModelError(f"prob must be an EconomicOCP, got {type(prob).__name__}")
    N = check_horizon(N)
    s = as_scheme(scheme)
    opts = ocp_options(options, method, **legacy)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    key = make_key("OCPSolver", steady_state=ss, N=N, scheme=s, options=opts)
    return cached(prob, key, lambda: OCPSolver(prob, N, s, steady_state=ss, options=opts), "OCPSolver")
