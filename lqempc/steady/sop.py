"""The steady-state optimisation problem (SOP, the paper's equation (5)) and its multipliers."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import casadi as ca
import numpy as np

from ..exceptions import SolverError
from ..core.multipliers import bound_multipliers
from ..noise import quiet
from ..status import Status, ipopt_status
from ..model.problem import EconomicOCP
from ..core.results import Result
from ..core.wording import plural

__all__ = ["SteadyState", "solve_steady_state", "default_steady_state", "polish"]


@dataclass(frozen=True)
class SteadyState(Result):
    """Primal-dual optimum of the SOP.

    Attributes
    ----------
    x, u : ndarray
        Optimal steady state ``x̄`` and input ``ū``.
    lam : ndarray
        ``λ̄``, multiplier of ``f(x, u) - x = 0`` in the Lagrangian
        ``ℓ + λᵀ(f(x, u) - x) + μᵀg`` (README, "Multiplier convention").
    mu : ndarray
        ``μ̄ >= 0`` for the rows of ``g`` (see :meth:`EconomicOCP.g_names`).
    cost : float
        ``ℓ(x̄, ū)``.
    success, status, message
        Solver outcome: ``status`` one of :class:`lqempc.Status`, ``message`` the
        solver's own words and whether the starts agreed.
    starts : tuple of dict
        One entry per start: initial guess, status, cost and optimum.

    Examples
    --------
    >>> import lqempc as lq
    >>> ss = lq.solve_steady_state(lq.models.cstr())
    >>> ss.success, round(ss.cost, 9)
    (True, -6.0)
    >>> sorted(ss.to_dict())[:4]
    ['cost', 'lam', 'message', 'mu']
    """

    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    cost: float
    success: bool
    status: Status
    message: str
    starts: tuple = field(default=(), repr=False)

    _exclude = ("starts",)


def _initial_guesses(prob: EconomicOCP, n_starts: int, sample_box=None) -> list[np.ndarray]:
    """Deterministic starts: box centre, then a Halton sequence over the sampling box.

    The box is :meth:`EconomicOCP.sampling_box` (bounds where finite, else the
    model's or the call's ``sample_box``, else a unit interval).
    """
    from scipy.stats import qmc

    lo, hi = (prob.replace(sample_box=sample_box) if sample_box is not None else prob).sampling_box()
    pts = [0.5 * (lo + hi)]
    if n_starts > 1:
        sample = qmc.Halton(d=lo.size, scramble=False).random(n_starts)[1:]
        # keep starts away from the bounds, where Ipopt's barrier pushes anyway
        pts += [lo + (0.05 + 0.9 * s) * (hi - lo) for s in sample]
    return pts[:n_starts]


def solve_steady_state(
    prob: EconomicOCP,
    *,
    n_starts: int = 8,
    initial_guesses: Optional[Sequence] = None,
    tol: float = 1e-10,
    agree_tol: float = 1e-5,
    raise_on_failure: bool = False,
    sample_box=None,
    polish_kkt: bool = True,
    budget: Optional[float] = 10.0,
    progress=None,
) -> SteadyState:
    r"""Solve the steady-state problem (SOP) with multi-start Ipopt.

    The SOP is :math:`\min_{x,u} \ell(x,u)` subject to :math:`x = f(x,u)`
    and :math:`g(x,u) \le 0`; its solution gives :math:`\bar x, \bar u` and
    the multipliers :math:`\bar\lambda, \bar\mu`.

    Parameters
    ----------
    prob : EconomicOCP
    n_starts : int
        Number of deterministic starts (box centre plus Halton points).
    initial_guesses : sequence of array_like, optional
        Explicit starts, each a vector ``[x; u]`` of length ``nx + nu``; they
        replace the automatic ones (box centre plus Halton points).
    tol : float
        Ipopt tolerance.
    agree_tol : float
        Two successful starts "agree" when their optima differ by less than
        this (max norm); otherwise ``message`` says so.
    raise_on_failure : bool
        Raise :class:`SolverError` when no start succeeds.
    sample_box : pair of array_like, optional
        Box for the automatic starts where variables are unbounded (see
        :class:`EconomicOCP`); overrides the model's.
    polish_kkt : bool
        Polish the best start by Newton's method on the KKT equations of its
        active set (:func:`polish`), to round-off.
    budget : float or None
        Starts after the first run only while the time spent is below
        ``budget`` times the first start's (and at least 2 s): many starts
        where they are cheap, few where one solve is expensive (an 82-state
        column: a start that fails costs ten successful ones).  ``None``:
        every start.  The message says where the budget stopped the starts.
    progress : callable, optional
        Called after each start as ``progress(i, n, status, cost)``.

    Returns
    -------
    SteadyState
        The best successful start (lowest cost).

    Notes
    -----
    The Lagrangian is the paper's eq. (7)

    .. math:: \bar L(x, u, \lambda, \mu) = \ell(x,u) + \lambda^\top (f(x,u) - x) + \mu^\top g(x,u),

    so CasADi's multiplier of the constraint :math:`f(x,u) - x = 0` is
    :math:`\bar\lambda` with no sign change, and stationarity reads

    .. math:: \bar\lambda = f_x^\top \bar\lambda + \ell_x + g_x^\top \bar\mu, \qquad
              0 = f_u^\top \bar\lambda + \ell_u + g_u^\top \bar\mu.

    Examples
    --------
    The paper's reactor (with the sign correction, see the README):

    >>> import lqempc as lq
    >>> ss = lq.solve_steady_state(lq.models.cstr())
    >>> print(ss.x, ss.u, ss.lam)
    [0.5 0.5] [12.] [-100. -200.]
    """
    guesses = ([np.asarray(g, dtype=float).reshape(-1) for g in initial_guesses] if initial_guesses is not None
               else _initial_guesses(prob, n_starts, sample_box))
    starts = _run_starts(prob, guesses, tol, budget, progress)
    good = [s for s in starts if s["success"]]
    if not good:
        msg = "no start converged: " + "; ".join(sorted({s["status"] for s in starts}))
        if raise_on_failure:
            raise SolverError(f"steady-state problem of {prob.name}: {msg}", ipopt_status(starts[0]["status"], False))
        best = min(starts, key=lambda s: s["cost"])
        success, status = False, ipopt_status(best["status"], False)
    else:
        best = min(good, key=lambda s: s["cost"])
        success, status = True, Status.SOLVED
        msg = f"Ipopt: {best['status']}; " + _agreement(starts, good, best, agree_tol)
        if len(starts) < len(guesses):
            msg += (f"; {len(guesses) - len(starts)} of {len(guesses)} starts not run (they would exceed "
                    f"{budget:g}× the first start's time)")
    nx, zb = prob.nx, best["z"]
    mu = np.concatenate([bound_multipliers(best["lam_x"][:nx], best["lam_x"][nx:]),
                         np.maximum(best["lam_g"][nx:], 0.0)])
    public = tuple({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                    for k, v in s.items() if k in ("guess", "success", "status", "cost", "z")} for s in starts)
    ss = SteadyState(x=zb[:nx].copy(), u=zb[nx:].copy(), lam=best["lam_g"][:nx].copy(), mu=mu,
                     cost=float(best["cost"]), success=success, status=status, message=msg, starts=public)
    return polish(prob, ss) if success and polish_kkt else ss


def _run_starts(prob: EconomicOCP, guesses: list, tol: float, budget: Optional[float] = None,
                progress=None) -> list:
    """One Ipopt solve of the SOP per start (within ``budget`` times the first's time): its status, cost,
    point and multipliers."""
    import time
    nx = prob.nx
    ipopt = {"print_level": 0, "tol": tol, "sb": "yes", "max_iter": 3000, "bound_relax_factor": 0.0}
    make = lambda opts: _sop_solver(prob, opts)
    solver = make(ipopt)
    bounds = dict(lbx=np.concatenate([prob.x_lb, prob.u_lb]), ubx=np.concatenate([prob.x_ub, prob.u_ub]),
                  lbg=np.concatenate([np.zeros(nx), np.full(prob.nh, -np.inf)]), ubg=np.zeros(nx + prob.nh))
    starts, t0, first = [], time.perf_counter(), None
    for i, z0 in enumerate(guesses):
        spent = time.perf_counter() - t0
        if budget is not None and first is not None and spent > max(2.0, budget * first):
            break
        with quiet():  # NaN warnings where a start or a line search leaves the model's domain
            res = solver(x0=z0, **bounds)
        st = solver.stats()
        if first is None:
            first = time.perf_counter() - t0
            if budget is not None and first > 0.2:  # the other starts may not take more than a few firsts
                solver = make({**ipopt, "max_cpu_time": max(1.0, 3.0 * first)})
        starts.append({"guess": z0.tolist(), "success": bool(st["success"]), "status": st["return_status"],
                       "cost": float(res["f"]), "z": np.asarray(res["x"]).reshape(-1),
                       "lam_g": np.asarray(res["lam_g"]).reshape(-1), "lam_x": np.asarray(res["lam_x"]).reshape(-1)})
        if progress is not None:
            progress(i + 1, len(guesses), st["return_status"], float(res["f"]))
    return starts


def _sop_solver(prob: EconomicOCP, ipopt: dict):
    """Ipopt of the SOP: in SX, or, for a composed model, on its stage evaluator (:func:`sop_stage_nlp`)."""
    nx, nu = prob.nx, prob.nu
    if prob.evaluation == "compose":  # derivatives from the composed stages, nothing written out
        return sop_stage_nlp(prob).solver("sop", ipopt)
    z = ca.SX.sym("z", nx + nu)
    x, u = z[:nx], z[nx:]
    nlp = {"x": z, "f": prob.ell(x, u), "g": ca.vertcat(prob.f(x, u) - x, prob.h(x, u))}
    return ca.nlpsol("sop", "ipopt", nlp, {"ipopt": ipopt, "print_time": False, "error_on_fail": False})


def sop_stage_nlp(prob: EconomicOCP):
    """The SOP as a :class:`lqempc.model.stage_nlp.StageNLP`: one point ``z = (x, u)``, rows ``f(z) - x`` and
    ``h(z)``."""
    from ..model.stage_nlp import Block, StageNLP

    nx, nu = prob.nx, prob.nu
    xi, ui = np.arange(nx), np.arange(nx, nx + nu)
    blocks = [Block("dynamics", points=(0,), nxt=(xi,))] + ([Block("path", points=(0,))] if prob.nh else [])
    return StageNLP(prob, nx + nu, 0, [(xi, ui)], blocks, [1.0])


def _agreement(starts: list, good: list, best: dict, agree_tol: float) -> str:
    """What the starts did: how many converged, to the same point or not, and which failed."""
    far = [s for s in good if np.max(np.abs(s["z"] - best["z"])) > agree_tol]
    if far:
        msg = (f"{len(good)} of {len(starts)} starts converged; {len(far)} of them reached a different point "
               f"(worst cost {max(s['cost'] for s in far):.6g} vs best {best['cost']:.6g}); the best is kept")
    else:
        msg = (f"{len(good)} of {plural(len(starts), 'start')} converged, "
               + ("all to the same point" if len(good) > 1 else "to this point"))
    bad = [(i, s) for i, s in enumerate(starts) if not s["success"]]
    if bad:
        msg += "; failed: " + ", ".join(f"start {i} ({s['status']}, cost {s['cost']:.3g})" for i, s in bad)
    return msg


def polish(prob: EconomicOCP, ss: SteadyState, *, max_iter: int = 6) -> SteadyState:
    r"""Newton steps on the KKT equations of the SOP with its active rows as equalities.

    An interior-point solution stops at a distance of order ``tol/μ̄`` from an
    active bound, and with the small multipliers of economic costs that is
    far from round-off (``1e-7`` on the Williams–Otto reactor): the LQ
    approximation would then be expanded about a point that is not quite a
    steady state.  Newton's method on

    .. math:: 
abla\ell + (f_z - [I\; 0])^	op \lambda + G_A^	op \mu_A = 0, \quad
              f(ar x, ar u) - ar x = 0, \quad g_A = 0

    converges quadratically from there.  The polished point is kept only if
    the residual reaches round-off, the active multipliers stay
    non-negative, the other rows hold and the point moved by no more than
    the solver's tolerance allowed; otherwise the solver's point is returned
    unchanged.
    """
    from dataclasses import replace

    from ..model.expansion import expand  # the active set, decided as everywhere else

    nx, nu = prob.nx, prob.nu
    act = expand(prob, ss).active_rows()
    fun = _kkt_function(prob, act)
    w0 = np.concatenate([ss.x, ss.u, ss.lam, ss.mu[act]])
    wk = w0.copy()
    try:
        for _ in range(max_iter):
            Fk, Jk, _, _ = (np.asarray(v, float) for v in fun(wk))
            Fk = Fk.ravel()
            scale = max(1.0, float(np.abs(wk).max()))
            if np.abs(Fk).max() <= 1e-13 * scale:
                break
            wk = wk + np.linalg.lstsq(Jk, -Fk, rcond=None)[0]
        Fk, _, g, ell = (np.asarray(v, float) for v in fun(wk))
    except (RuntimeError, np.linalg.LinAlgError):
        return ss
    zk, mk = wk[:nx + nu], wk[2 * nx + nu:]
    span = np.maximum(1.0, np.abs(np.concatenate([ss.x, ss.u])))
    ok = (np.all(np.isfinite(wk)) and np.abs(Fk).max() <= 1e-11 * max(1.0, float(np.abs(wk).max()))
          and np.all(mk >= -1e-9 * max(1.0, float(np.abs(mk).max(initial=0.0))))
          and np.all(np.delete(g.ravel(), act) <= 1e-12 * max(1.0, float(np.abs(zk).max())))
          and np.abs(zk - np.concatenate([ss.x, ss.u])).max() <= 1e-4 * span.max())
    if not ok:
        return ss
    mu = np.zeros(prob.ng)
    mu[act] = np.maximum(mk, 0.0)
    return replace(ss, x=zk[:nx].copy(), u=zk[nx:].copy(), lam=wk[nx + nu:2 * nx + nu].copy(), mu=mu,
                   cost=float(ell.ravel()[0]), message=ss.message + "; polished by Newton on the KKT equations of its active set")


def _kkt_function(prob: EconomicOCP, act: np.ndarray):
    """``w = (z, λ, μ_A) ↦ (F, ∂F/∂w, g, ℓ)`` of the SOP's KKT equations on the active rows ``act``: in SX, or,
    for a composed model, assembled from its stage evaluator (:mod:`lqempc.model.evaluation`)."""
    nx, nu, na = prob.nx, prob.nu, act.size
    if prob.evaluation != "compose":
        z, lam_s, mu_s = ca.SX.sym("z", nx + nu), ca.SX.sym("lam", nx), ca.SX.sym("mu", na)
        x, u = z[:nx], z[nx:]
        gA = prob.g(x, u)[act.tolist()] if na else ca.SX(0, 1)
        Lag = prob.ell(x, u) + ca.dot(lam_s, prob.f(x, u) - x) + ca.dot(mu_s, gA)
        w = ca.vertcat(z, lam_s, mu_s)
        F = ca.vertcat(ca.gradient(Lag, z), prob.f(x, u) - x, gA)
        return ca.Function("sop_kkt", [w], [F, ca.jacobian(F, w), prob.g(x, u), prob.ell(x, u)])
    from ..model.evaluation import stages_of

    st = stages_of(prob)
    z = ca.SX.sym("z", nx + nu)
    g = prob.g(z[:nx], z[nx:])
    rows = ca.Function("sop_rows", [z], [g, ca.jacobian(g, z)])
    nz, ng, nh = nx + nu, prob.ng, prob.nh
    E = np.hstack([np.eye(nx), np.zeros((nx, nu))])

    def fun(wk):
        zk, lam, mA = wk[:nz], wk[nz:nz + nx], wk[nz + nx:]
        mu = np.zeros(ng)
        mu[act] = mA
        d = st.second(zk[None, :nx], zk[None, nx:], lam[None, :], mu[None, ng - nh:])
        gv, Gz = (np.array(v, float) for v in rows(zk))
        GA = Gz[act]
        Jf = d.J[0] - E
        F = np.concatenate([d.G[0] + Jf.T @ lam + GA.T @ mA, d.F[0] - zk[:nx], gv.ravel()[act]])
        K = np.block([[d.H[0], Jf.T, GA.T], [Jf, np.zeros((nx, nx + na))], [GA, np.zeros((na, nx + na))]])
        return F, K, gv, np.array([d.ell[0]])

    return fun


def default_steady_state(prob: EconomicOCP) -> SteadyState:
    """``solve_steady_state(prob, raise_on_failure=True)``, solved once per model (:mod:`lqempc.core.cache`)."""
    from ..core.cache import cached, make_key

    return cached(prob, make_key("SteadyState", extra="default"), lambda: solve_steady_state(prob, raise_on_failure=True),
                  "SteadyState")
