"""Minimum-time horizon of scheme (i) (the paper's problem (16)), decided robustly."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Optional

import casadi as ca
import numpy as np

from .._compat import keyword_only, warn_renamed
from ..exceptions import ModelError
from ..noise import quiet as quiet_solvers
from ..options import MinTimeOptions
from ..model.problem import EconomicOCP, check_horizon, check_state
from ..core.results import Result
from ..steady.sop import SteadyState, default_steady_state

__all__ = ["MinTimeSolver", "min_time_horizon", "min_time_map", "min_time_maps", "phase1_nlp", "min_time_solver", "MinTimeResult", "DEFAULT_TOL"]

#: default reachability tolerance on max_i |x_N,i - x̄_i| / s_i (each state over its scale, :mod:`lqempc.model.scaling`)
DEFAULT_TOL = 1e-6


@dataclass(frozen=True)
class MinTimeResult(Result):
    """``N`` (or None) with the phase-1 distances that decided it.

    Attributes
    ----------
    N : int or None
        Smallest ``N <= N_max`` with ``d(N) <= tol``.
    distances : dict
        ``{N: d(N)}`` for every horizon solved, ``d(N) = min max_i |x_N,i - x̄_i| / s_i``
        with ``s`` the states' scales (:mod:`lqempc.model.scaling`): units-free.
    tol : float
    statuses : dict
        Ipopt status per horizon.
    excluded_below : int
        Every ``N < excluded_below`` is proved out of reach by an invariant
        hyperplane (:func:`lqempc.analysis.invariant_planes`), without a phase-1
        solve; ``N_max + 1`` when all of them are.

    Examples
    --------
    >>> import lqempc as lq
    >>> res = lq.MinTimeSolver(lq.models.cstr()).min_time([0.3, 0.7], N_max=10)
    >>> res.N, res.distances[res.N] <= res.tol < res.distances[res.N - 1]
    (3, True)
    """

    N: Optional[int]
    distances: dict
    tol: float
    statuses: dict
    excluded_below: int = 0


class MinTimeSolver:
    r"""Phase-1 problems ``d(N) = min max_i |x_N,i - x̄_i| / s_i`` subject to the dynamics and path constraints.

    Parameters
    ----------
    prob : EconomicOCP
    steady_state : SteadyState, optional
        Supplies ``x̄``; solved if omitted.
    ipopt_options : dict, optional
        Extra Ipopt options (merged over lqempc's defaults).

    Notes
    -----
    Instead of asking Ipopt whether :math:`x_N = \bar x` is feasible (it can
    report local infeasibility on a feasible problem, and stop at a nearly
    feasible point of an infeasible one), lqempc solves the always-feasible
    phase-1 problem

    .. math:: d(N) = \min_{x,u,t}\; t \quad\text{s.t.}\quad -t\,s \le x_N - \bar x \le t\,s,\;
              x_{k+1} = f(x_k,u_k),\; g(x_k,u_k) \le 0,

    whose optimal value is a distance, and declares :math:`\bar x` reachable
    in :math:`N` steps when :math:`d(N) \le` ``tol``.  The distance is
    measured in each state's scale :math:`s_i` (:mod:`lqempc.model.scaling`, its
    range), and the NLP is written in the scaled variables
    :math:`(x - \bar x)/s_x`, :math:`(u - \bar u)/s_u` with its dynamics rows
    over :math:`s_x`: the same NLP, the same Ipopt iterates and the same
    verdict whatever units the model is written in.  Exact reachability is
    monotone in :math:`N` (stay at :math:`\bar x` with :math:`\bar u`); within
    a tolerance it is monotone too whenever
    :math:`|f(x, \bar u) - \bar x|_\infty \le |x - \bar x|_\infty` near
    :math:`\bar x` (for the reactor :math:`\|A\|_\infty = 1`, the
    uncontrollable direction contracts by 0.88).  :func:`min_time_horizon`
    therefore bisects over :math:`N` and checks the bracket
    :math:`d(N) \le \mathrm{tol} < d(N-1)` it returns.  The answer depends on
    ``tol`` wherever :math:`\bar x` is reached only asymptotically (the
    reactor's :math:`x_A + x_B - 1` contracts by at most 0.8 per step, so off
    the line :math:`x_A + x_B = 1` the minimal :math:`N` grows like
    :math:`\log(\mathrm{tol})/\log 0.8`).  Each :math:`N` gets one NLP, built
    once and cached.

    Examples
    --------
    >>> import lqempc as lq
    >>> solver = lq.MinTimeSolver(lq.models.cstr())
    >>> d, status = solver.distance([1.0, 0.0], 2)      # not reachable in 2 steps
    >>> round(d, 4), status
    (0.2744, 'Solve_Succeeded')
    >>> solver.min_time([1.0, 0.0], N_max=10).N
    6
    """

    @keyword_only("steady_state")
    def __init__(self, prob: EconomicOCP, *, steady_state: Optional[SteadyState] = None,
                 options: Optional[MinTimeOptions] = None, ipopt_options: Optional[dict] = None):
        if not isinstance(prob, EconomicOCP):
            raise ModelError(f"prob must be an EconomicOCP, got {type(prob).__name__}")
        if ipopt_options is not None:
            warn_renamed("ipopt_options=", "options=lq.MinTimeOptions(ipopt=...)")
            options = (options or MinTimeOptions()).replace(ipopt=ipopt_options)
        self.prob = prob
        self.ss = steady_state if steady_state is not None else default_steady_state(prob)
        self.options = options if options is not None else MinTimeOptions()
        self._opts = {"print_level": 0, "sb": "yes", "tol": 1e-12, "max_iter": 1000,
                      "bound_relax_factor": 0.0}
        self._opts.update(self.options.ipopt)
        self._simulators: dict = {}

    @cached_property
    def certificate(self):
        """The model's invariant hyperplanes (:func:`lqempc.analysis.invariant_planes`), found once; none when
        ``options.certify`` is off."""
        from ..analysis.invariant_planes import InvariantPlanes, invariant_planes

        return invariant_planes(self.prob, self.ss) if self.options.certify else InvariantPlanes((), ())

    def _solver(self, N: int):
        """The phase-1 NLP of horizon ``N``, built once per solver object (:mod:`lqempc.core.cache`)."""
        from ..core.cache import cached, make_key

        return cached(self, make_key("MinTimeNLP", N=N),
                      lambda: phase1_nlp(self.prob, self.ss.x, N, self._opts, self.scales, self.ss.u),
                      "MinTimeNLP")

    @cached_property
    def scales(self) -> tuple:
        """``(s_x, s_u, s_h)``: the states', inputs' and path rows' scales (:mod:`lqempc.model.scaling`); the
        distance is measured in the first."""
        from ..lq.approximation import linearize

        sc = linearize(self.prob, self.ss).scaling
        return sc.x.copy(), sc.u.copy(), sc.rows[2 * (self.prob.nx + self.prob.nu):].copy()

    def _simulator(self, N: int) -> ca.Function:
        """``(x0, U) -> (x_1 .. x_N)``: ``f`` applied ``N`` times (a ``mapaccum``: the same arithmetic as
        ``N`` calls of ``f``, in one)."""
        if N not in self._simulators:  # beside the NLPs, not in their LRU store: N_max of them are cheap
            self._simulators[N] = self.prob.f.mapaccum(f"simulate_{N}", N)
        return self._simulators[N]

    def distance(self, x0: np.ndarray, N: int) -> tuple[float, str]:
        """``d(N)`` from ``x0`` and Ipopt's status (``inf`` when the solve fails)."""
        S, lbx, ubx, lbg, ubg = self._solver(N)
        prob, ss = self.prob, self.ss
        sx, su, _ = self.scales
        x0 = np.asarray(x0, float)
        X0 = np.zeros((N + 1, prob.nx)); X0[0] = (x0 - ss.x) / sx
        w0 = np.concatenate([X0.reshape(-1), np.zeros(N * prob.nu), [np.max(np.abs(X0[0]))]])
        with quiet_solvers():
            res = S(x0=w0, p=X0[0], lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        st = S.stats()
        w = np.asarray(res["x"]).reshape(-1)
        if not st["success"] and st["return_status"] != "Solved_To_Acceptable_Level":
            return float("inf"), st["return_status"]
        # the distance attained by re-simulating the returned inputs from x0 (not the slack), in one call
        U = ss.u + su * w[(N + 1) * prob.nx:(N + 1) * prob.nx + N * prob.nu].reshape(N, prob.nu)
        U = np.clip(U, prob.u_lb, prob.u_ub)  # the scaled bounds, unscaled: round-off only
        x = np.asarray(self._simulator(N)(x0, U.T), float)[:, -1]
        d = max(float(np.max(np.abs(x - ss.x) / sx)), 0.0)
        return d, st["return_status"]

    def min_time(self, x0, N_max: int = 30, tol: float = DEFAULT_TOL) -> MinTimeResult:
        """Smallest ``N <= N_max`` with ``d(N) <= tol`` by bisection (see class Notes)."""
        return self.min_times(x0, N_max, (tol,))[0]

    def min_times(self, x0, N_max: int = 30, tols=(DEFAULT_TOL,)) -> list[MinTimeResult]:
        """:meth:`min_time` for several tolerances, sharing the distances ``d(N)`` (they do not depend on ``tol``).

        From a state off the reachable set one phase-1 solve at ``N_max``
        answers every tolerance below ``d(N_max)``; the bisections of the
        others reuse every ``d(N)`` already computed.
        """
        x0 = check_state(self.prob, x0)
        N_max = check_horizon(N_max, "N_max")
        for tol in tols:
            if not (tol > 0 and np.isfinite(tol)):
                raise ModelError(f"tol must be a positive number, got {tol!r}")
        dist, stat = {}, {}
        cert, d0 = self.certificate, float(np.max(np.abs(x0 - self.ss.x) / self.scales[0]))
        return [_bisect(lambda N: self.distance(x0, N), d0, N_max, tol, dist, stat,
                        cert.first_horizon(x0, tol, N_max, self.ss.x, self.scales[0]) if cert.planes and d0 > tol
                        else 0)
                for tol in tols]


def _bisect(distance, d0: float, N_max: int, tol: float, dist: dict, stat: dict, first: int = 0) -> MinTimeResult:
    """Bisection over ``N`` for ``d(N) <= tol``, filling (and reusing) ``dist`` and ``stat``.

    Every ``N < first`` is known to be out of reach (a certificate); the
    search then steps up from ``first + 1`` (then 2, 4, … horizons further)
    instead of solving ``N_max`` first: a certificate's bound is usually one
    or two steps short of the answer.
    """

    def reach(N):
        if N not in dist:
            dist[N], stat[N] = distance(N)
        return dist[N] <= tol

    def result(N):
        return MinTimeResult(N, dict(dist), tol, dict(stat), first)

    if d0 <= tol:
        return MinTimeResult(0, {0: d0}, tol, {})
    if first > N_max:
        return result(None)
    if not any(d <= tol for d in dist.values()):
        failed = False
        if first == 0 and not reach(N_max):
            # a distance solved above tol proves nothing is reached by N_max (d is monotone); a failed solve
            # (inf) proves nothing: then the horizons are stepped up from 1 (the jacketed CSTR with T in mK:
            # d(30) ran out of iterations, d(5) = 0)
            if np.isfinite(dist[N_max]):
                return result(None)
            failed = True
        known = max([first] + [n + 1 for n, d in dist.items() if np.isfinite(d) and not d <= tol])
        step, N = 1, min(known + 1, N_max)
        while (first > 0 or failed) and not reach(N):
            if N == N_max:
                return result(None)
            N, step = min(N_max, N + step), 2 * step
    # the bracket from the distances known (another tolerance's search): d(N) is monotone in N
    hi = min(n for n, d in dist.items() if d <= tol)
    lo = max([max(first - 1, 0)] + [n for n, d in dist.items() if n < hi and not d <= tol])
    # invariant: not reachable at lo (or lo = 0), reachable at hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if reach(mid):
            hi = mid
        else:
            lo = mid
    return result(hi)


def phase1_nlp(prob: EconomicOCP, x_bar: np.ndarray, N: int, ipopt: dict, scales=None, u_bar=None) -> tuple:
    """The phase-1 NLP of :class:`MinTimeSolver` for horizon ``N``: the Ipopt solver and its bounds.

    In the scaled variables ``x̃ = (x - x̄)/s_x``, ``ũ = (u - ū)/s_u`` (``scales = (s_x, s_u, s_h)``; ones
    and ``ū = 0`` by default), with the dynamics rows over ``s_x`` and the path rows over ``s_h``; its
    parameter is the scaled initial state ``x̃_0``.
    """
    nx, nu, nh = prob.nx, prob.nu, prob.nh
    sx, su, sh = ((np.ones(nx), np.ones(nu), np.ones(nh)) if scales is None else
                  tuple(np.asarray(v, float) for v in scales))
    ub_ = np.zeros(nu) if u_bar is None else np.asarray(u_bar, float)
    if prob.evaluation == "compose":
        S = _phase1_stage_nlp(prob, np.asarray(x_bar, float), N, sx, su, sh, ub_).solver(f"mintime_{N}", ipopt)
        return (S,) + _phase1_bounds(prob, np.asarray(x_bar, float), N, sx, su, ub_)
    Xs = ca.SX.sym("X", nx, N + 1)
    Us = ca.SX.sym("U", nu, N)
    t = ca.SX.sym("t")
    xhat = ca.SX.sym("xhat", nx)
    X = ca.DM(x_bar) + ca.diag(ca.DM(sx)) @ Xs
    U = ca.DM(ub_) + ca.diag(ca.DM(su)) @ Us
    g = [xhat - Xs[:, 0]]
    for k in range(N):
        g.append((prob.f(X[:, k], U[:, k]) - X[:, k + 1]) / ca.DM(sx))
    hs = [prob.h(X[:, k], U[:, k]) / ca.DM(sh) for k in range(N)] if nh else []
    e = Xs[:, N]
    g += [e - t, -e - t] + hs
    w = ca.vertcat(ca.vec(Xs), ca.vec(Us), t)
    nlp = {"x": w, "p": xhat, "f": t, "g": ca.vertcat(*g)}
    S = ca.nlpsol(f"mintime_{N}", "ipopt", nlp, {"ipopt": ipopt, "print_time": False, "error_on_fail": False})
    return (S,) + _phase1_bounds(prob, x_bar, N, sx, su, ub_)


def _phase1_bounds(prob: EconomicOCP, x_bar, N: int, sx, su, ub_) -> tuple:
    """``(lbx, ubx, lbg, ubg)`` of the phase-1 NLP in its scaled variables."""
    nx, nh = prob.nx, prob.nh
    n_eq = nx * (N + 1)
    lbg = np.concatenate([np.zeros(n_eq), np.full(2 * nx + N * nh, -np.inf)])
    ubg = np.zeros(n_eq + 2 * nx + N * nh)
    inf = np.full(nx, np.inf)
    with np.errstate(invalid="ignore"):  # infinite bounds stay infinite
        xl, xu = (prob.x_lb - x_bar) / sx, (prob.x_ub - x_bar) / sx
        ul, uu = (prob.u_lb - ub_) / su, (prob.u_ub - ub_) / su
    lbx = np.concatenate([np.concatenate([-inf] + [xl] * N), np.tile(ul, N), [0.0]])
    ubx = np.concatenate([np.concatenate([inf] + [xu] * N), np.tile(uu, N), [np.inf]])
    return lbx, ubx, lbg, ubg


def _phase1_stage_nlp(prob: EconomicOCP, x_bar, N: int, sx, su, sh, ub_):
    """The phase-1 NLP of :func:`phase1_nlp` as a :class:`lqempc.model.stage_nlp.StageNLP` on the composed stages,
    in the same scaled variables ``w̃ = (w - o) / d``, rows and order."""
    import scipy.sparse as spm

    from ..model.stage_nlp import Block, StageNLP

    nx, nu, nh = prob.nx, prob.nu, prob.nh
    nX, nU = (N + 1) * nx, N * nu
    n_w = nX + nU + 1
    xi = lambda k: np.arange(k * nx, (k + 1) * nx)
    ui = lambda k: nX + np.arange(k * nu, (k + 1) * nu)
    it = n_w - 1
    d = np.concatenate([np.tile(sx, N + 1), np.tile(su, N), [1.0]])
    o = np.concatenate([np.tile(x_bar, N + 1), np.tile(ub_, N), [0.0]])
    rng = np.arange(nx)
    first = spm.csr_matrix((-1.0 / sx, (rng, xi(0))), shape=(nx, n_w))  # x̃̂ - (x_0 - x̄)/s
    term = spm.csr_matrix((np.concatenate([1.0 / sx, -np.ones(nx), -1.0 / sx, -np.ones(nx)]),
                           (np.concatenate([rng, rng, nx + rng, nx + rng]),
                            np.concatenate([xi(N), np.full(nx, it), xi(N), np.full(nx, it)]))), shape=(2 * nx, n_w))
    blocks = [Block("linear", A=first, Ap=spm.identity(nx, format="csr"), b=x_bar / sx),
              Block("dynamics", points=tuple(range(N)), nxt=tuple(xi(k + 1) for k in range(N))),
              Block("linear", A=term, b=np.concatenate([-x_bar / sx, x_bar / sx]))]
    if nh:
        blocks.append(Block("path", points=tuple(range(N))))
    r = np.concatenate([np.ones(nx), np.tile(sx, N), np.ones(2 * nx), np.tile(sh, N) if nh else np.zeros(0)])
    c = np.zeros(n_w)
    c[it] = 1.0
    return StageNLP(prob, n_w, nx, [(xi(k), ui(k)) for k in range(N)], blocks, [0.0] * N, c=c,
                    scales=(d, r, 1.0, o))


@keyword_only("steady_state")
def min_time_horizon(prob: EconomicOCP, x0, N_max: int = 30, *, steady_state: Optional[SteadyState] = None,
                     tol: float = DEFAULT_TOL, solver: Optional[MinTimeSolver] = None,
                     options: Optional[MinTimeOptions] = None, full: bool = False) -> Optional[int]:
    """The minimal horizon ``N_x̄⁰(x̂)`` of scheme (i) (the paper's problem (16)), or ``None``.

    Parameters
    ----------
    prob : EconomicOCP
    x0 : array_like
    N_max : int
        Largest horizon tried; ``None`` is returned when ``d(N_max) > tol``.
    steady_state : SteadyState, optional
    tol : float
        ``x̄`` counts as reached when ``max_i |x_N,i - x̄_i| / s_i <= tol``
        (each state over its scale, :mod:`lqempc.model.scaling`: the same horizon
        in any units) along the re-simulated phase-1 trajectory.
    solver : MinTimeSolver, optional
        Reuse its cached NLPs across initial states.
    options : MinTimeOptions, optional
    full : bool
        Deprecated: use :meth:`MinTimeSolver.min_time`, which returns the
        :class:`MinTimeResult` with the distances.

    Returns
    -------
    int or None
        ``0`` when ``x̂`` is already within ``tol`` of ``x̄``.

    Examples
    --------
    The worst state of the paper's grid on the line ``x_A + x_B = 1``:

    >>> import lqempc as lq
    >>> lq.min_time_horizon(lq.models.cstr(), [1.0, 0.0], N_max=10)
    6
    >>> lq.min_time_horizon(lq.models.cstr(), [0.3, 0.6], N_max=10) is None   # off the line
    True
    """
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    if solver is None:
        solver = min_time_solver(prob, steady_state=ss, options=options)
    res = solver.min_time(x0, N_max, tol)
    if full:
        warn_renamed("min_time_horizon(..., full=True)", "MinTimeSolver.min_time(...), which returns the result")
        return res
    return res.N


def min_time_solver(prob: EconomicOCP, *, steady_state: Optional[SteadyState] = None,
                    options: Optional[MinTimeOptions] = None) -> MinTimeSolver:
    """The :class:`MinTimeSolver` of these arguments, built once per model (:mod:`lqempc.core.cache`).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lq.loops.horizon.min_time_solver(prob) is lq.loops.horizon.min_time_solver(prob)
    True
    """
    from ..core.cache import cached, make_key

    ss = steady_state if steady_state is not None else default_steady_state(prob)
    opts = options if options is not None else MinTimeOptions()
    return cached(prob, make_key("MinTimeSolver", steady_state=ss, options=opts),
                  lambda: MinTimeSolver(prob, steady_state=ss, options=opts), "MinTimeSolver")


def _min_time_task(payload: dict) -> list:
    """A chunk of initial states; runs in a worker process (or inline), its solver found again by value."""
    from ..core.cache import cached_by_value, make_key
    from .parallel import worker_model

    key, ss, opts = payload["model_key"], payload["steady_state"], payload["options"]
    prob = worker_model(payload["model"], key)
    S = cached_by_value(make_key("MinTimeSolver", model=key, steady_state=ss, options=opts),
                        lambda: MinTimeSolver(prob, steady_state=ss, options=opts), "MinTimeSolver")
    return [(i, S.min_times(x, payload["N_max"], payload["tols"])) for i, x in payload["states"]]


@keyword_only("steady_state")
def min_time_map(prob: EconomicOCP, states, N_max: int = 30, *, steady_state: Optional[SteadyState] = None,
                 tol: float = DEFAULT_TOL, options: Optional[MinTimeOptions] = None, executor=None,
                 serial: bool = False, quiet: bool = True, chunk: int = 8) -> list:
    """:func:`min_time_horizon` for many initial states, on an executor.

    Returns
    -------
    list of MinTimeResult
        In the order of ``states``.  The model reaches the workers by pickling
        (see :mod:`lqempc.loops.parallel`); each worker builds its phase-1 NLPs once
        per model, steady state and options.

    Examples
    --------
    >>> import lqempc as lq
    >>> res = lq.min_time_map(lq.models.cstr(), [[1.0, 0.0], [0.3, 0.6]], 10, serial=True)
    >>> [r.N for r in res]                  # the second state is off the reachable line
    [6, None]
    """
    return min_time_maps(prob, states, N_max, (tol,), steady_state=steady_state, options=options,
                         executor=executor, serial=serial, quiet=quiet, chunk=chunk)[float(tol)]


@keyword_only("steady_state")
def min_time_maps(prob: EconomicOCP, states, N_max: int = 30, tols=(DEFAULT_TOL,), *,
                  steady_state: Optional[SteadyState] = None, options: Optional[MinTimeOptions] = None,
                  executor=None, serial: bool = False, quiet: bool = True, chunk: int = 8) -> dict:
    r""":func:`min_time_map` for several tolerances at once, each state's distances shared between them.

    Returns
    -------
    dict
        ``{tol: list of MinTimeResult}``, each list in the order of ``states``.

    Notes
    -----
    The distances :math:`d(N)` do not depend on the tolerance, so each state
    is one sequence of phase-1 solves (:meth:`MinTimeSolver.min_times`): from
    a state off the reachable set, the single solve at ``N_max`` decides every
    tolerance below :math:`d(N_\mathrm{max})`.

    Examples
    --------
    >>> import lqempc as lq
    >>> maps = lq.min_time_maps(lq.models.cstr(), [[1.0, 0.0]], 10, (1e-6, 0.05), serial=True)
    >>> maps[1e-6][0].N, maps[0.05][0].N
    (6, 5)
    """
    from .parallel import model_payload, run_tasks

    X = np.atleast_2d(np.asarray(states, float))
    for x in X:
        check_state(prob, x, "initial state")
    tols = tuple(float(t) for t in tols)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    b, key = model_payload(prob)
    items = list(enumerate(X))
    opts = options if options is not None else MinTimeOptions()
    payloads = [{"model": b, "model_key": key, "steady_state": ss, "options": opts, "N_max": int(N_max),
                 "tols": tols, "states": items[j:j + chunk]} for j in range(0, len(items), chunk)]
    out: dict = {t: [None] * len(X) for t in tols}

    def record(res: list) -> None:
        for i, rs in res:
            for t, r in zip(tols, rs):
                out[t][i] = r

    run_tasks(_min_time_task, payloads, record, executor=executor, serial=serial, desc="min-time (i)",
              quiet=quiet, weight=lambda p: len(p["states"]))
    return out
