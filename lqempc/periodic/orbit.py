"""Periodic orbits of least average cost, verified, in lqempc's multiplier convention."""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..exceptions import ModelError
from ..model.problem import EconomicOCP
from ..core.results import Result
from ..status import Status, ipopt_status
from ..steady.sop import SteadyState, default_steady_state
from .guesses import sinusoidal_guesses
from .nlp import orbit_nlp
from .polish import polish_orbit
from .verify import verify_orbit

__all__ = ["PeriodicOrbit", "OrbitPoint", "solve_periodic_orbit", "check_period", "GAIN_TOL", "VERIFY_TOL"]

#: an orbit beats the steady state when its gain exceeds this (relative, see PeriodicOrbit.gain)
GAIN_TOL = 1e-6
#: an orbit is verified when its closure and KKT residuals are below this (relative to the orbit's scale)
VERIFY_TOL = 1e-6


def check_period(P: object, name: str = "P") -> int:
    """``P`` as an ``int`` if it is a positive integer, else a one-line ``ModelError``."""
    if isinstance(P, bool) or not isinstance(P, numbers.Integral) or int(P) < 1:
        raise ModelError(f"{name} must be a positive integer, got {P!r}")
    return int(P)


@dataclass(frozen=True)
class OrbitPoint(Result):
    """One phase of an orbit, ``(x̄_k, ū_k, λ̄_k, μ̄_k)``: the terminal data of a time-varying scheme.

    It has the attributes of a :class:`lqempc.SteadyState` that an OCP's
    terminal ingredients read (``x`` for scheme (i), ``lam`` for scheme
    (iii)), but it is not a steady state: ``f(x, u)`` is the next point of
    the orbit, not ``x``.

    Examples
    --------
    >>> import lqempc as lq
    >>> orb = lq.solve_periodic_orbit(lq.models.cstr(), 1)
    >>> pt = orb.point(0)
    >>> pt.phase, pt.period, pt.x.round(6).tolist()
    (0, 1, [0.5, 0.5])
    """

    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    cost: float
    phase: int
    period: int
    success: bool = True
    status: Status = Status.SOLVED
    message: str = "a point of a periodic orbit"


@dataclass(frozen=True, eq=False)
class PeriodicOrbit(Result):
    r"""A periodic orbit of a model, with its adjoints, verified by simulation and KKT residuals.

    Attributes
    ----------
    period : int
        ``P``.
    x : ndarray, shape (P, nx)
        ``x̄_0 … x̄_{P-1}``; ``f(x̄_{P-1}, ū_{P-1}) = x̄_0``.
    u : ndarray, shape (P, nu)
    lam : ndarray, shape (P, nx)
        Periodic adjoints ``λ̄_k``: ``λ̄_{k+1}`` multiplies
        ``f(x̄_k, ū_k) - x̄_{k+1}`` (indices modulo ``P``), as ``λ̄`` multiplies
        ``f(x, u) - x`` in :class:`lqempc.SteadyState`; for ``P = 1`` they are
        the steady state's ``λ̄``.
    mu : ndarray, shape (P, ng)
        ``μ̄_k >= 0`` for the rows of ``g`` (order of :meth:`EconomicOCP.g_names`).
    average_cost : float
        ``(1/P) Σ_k ℓ(x̄_k, ū_k)``.
    gain : float
        ``(ℓ(x̄, ū) - average_cost) / gain_reference``, ``ℓ(x̄, ū)`` the cost of
        the optimal steady state: positive when the orbit is cheaper.
    success : bool
        Ipopt converged and the orbit passed its verification.
    status : Status
        ``INEXACT`` when Ipopt converged but the verification failed.
    message : str
    steady_state_cost : float
        ``ℓ(x̄, ū)`` (NaN without a steady state).
    gain_reference : float
        ``|ℓ(x̄, ū)|``, or the model's cost scale (:class:`lqempc.model.scaling.Scaling`)
        where ``|ℓ(x̄, ū)|`` is below ``1e-6`` of it.
    verification : dict
        ``closure`` (``|x_P - x_0|`` simulated from ``x̄_0``), ``simulated_average_cost``,
        ``cost_error``, and the KKT residuals ``stationarity``, ``primal``,
        ``complementarity``, ``dual``, ``kkt`` (max norms), from
        :func:`lqempc.periodic.verify.verify_orbit`.
    starts : tuple of dict
        One entry per start: its kind, Ipopt's status and the average cost.
    model : str
        Fingerprint of the model (:func:`lqempc.core.cache.model_fingerprint`):
        a time-varying scheme refuses an orbit of another model.
    model_name : str
    x_names, u_names : tuple of str
    minimal_period : int
        The least ``d`` dividing ``P`` with ``x̄_{k+d} = x̄_k`` and ``ū_{k+d} = ū_k``
        (to :data:`VERIFY_TOL` of each variable's scale); :meth:`reduced` is the
        orbit over it.

    Notes
    -----
    The orbit solves the periodic problem

    .. math:: \min \sum_{k=0}^{P-1} \ell(x_k, u_k) \quad\text{s.t.}\quad
              x_{k+1} = f(x_k, u_k),\; x_P = x_0,\; g(x_k, u_k) \le 0,

    whose Lagrangian :math:`\sum_k \ell(z_k) + \lambda_{k+1}^\top (f(z_k) - x_{k+1}) +
    \mu_k^\top g(z_k)` is stationary where

    .. math:: \bar\lambda_k = f_x^\top \bar\lambda_{k+1} + \ell_x + g_x^\top \bar\mu_k, \qquad
              0 = f_u^\top \bar\lambda_{k+1} + \ell_u + g_u^\top \bar\mu_k,

    the steady state's conditions for :math:`P = 1` and the Euler–Lagrange
    equations of the OCP along the orbit: the sum, not the average, is
    minimised, so these are the adjoints of time-varying scheme (iii).

    The object compares by identity (``eq=False``) so that solvers built for
    it can be cached on it.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> orb = lq.solve_periodic_orbit(prob, 1, steady_state=ss)
    >>> orb.success, bool(np.allclose(orb.lam[0], ss.lam)), abs(orb.gain) < 1e-9
    (True, True, True)
    """

    period: int
    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    average_cost: float
    gain: float
    success: bool
    status: Status
    message: str
    steady_state_cost: float = float("nan")
    gain_reference: float = float("nan")
    verification: dict = field(default_factory=dict)
    starts: tuple = field(default=(), repr=False)
    model: str = field(default="", repr=False)
    model_name: str = ""
    x_names: tuple = ()
    u_names: tuple = ()
    minimal_period: int = 0

    _exclude = ("starts",)

    def reduced(self) -> "PeriodicOrbit":
        """The orbit over its minimal period (itself where that is ``period``): a steady state solved as a
        period-2 problem is the period-1 orbit, a period-5 orbit found at ``P = 10`` has period 5.

        Examples
        --------
        >>> import lqempc as lq
        >>> orb = lq.solve_periodic_orbit(lq.models.cstr(), 2)
        >>> orb.period, orb.minimal_period, orb.reduced().period
        (2, 1, 1)
        """
        from dataclasses import replace

        d = self.minimal_period
        if not 0 < d < self.period:
            return self
        return replace(self, period=d, x=self.x[:d].copy(), u=self.u[:d].copy(), lam=self.lam[:d].copy(),
                       mu=self.mu[:d].copy(), minimal_period=d,
                       message=f"{self.message}; found as a period-{self.period} orbit, minimal period {d}")

    def index(self, k: int, n: int = 1) -> np.ndarray:
        """Orbit indices ``(k + j) mod P``, ``j = 0..n-1``."""
        return (int(k) + np.arange(n)) % self.period

    def point(self, k: int) -> OrbitPoint:
        """The orbit's point of phase ``k mod P``."""
        i = int(k) % self.period
        return OrbitPoint(self.x[i].copy(), self.u[i].copy(), self.lam[i].copy(), self.mu[i].copy(),
                          float("nan"), i, self.period)

    def shifted(self, k: int) -> "PeriodicOrbit":
        """The same orbit started at phase ``k`` (its index ``0`` is this orbit's ``k``)."""
        from dataclasses import replace

        i = self.index(k, self.period)
        return replace(self, x=self.x[i].copy(), u=self.u[i].copy(), lam=self.lam[i].copy(), mu=self.mu[i].copy())


def gain_of(prob: EconomicOCP, ss: Optional[SteadyState], average: float) -> tuple[float, float, float]:
    """``(gain, reference, ℓ̄)`` of an average cost against the steady state (:attr:`PeriodicOrbit.gain`)."""
    if ss is None or not ss.success:
        return float("nan"), float("nan"), float("nan")
    c = scales(prob, ss)[1]
    ref = abs(ss.cost) if abs(ss.cost) >= 1e-6 * c else c
    return (ss.cost - average) / ref, ref, float(ss.cost)


def scales(prob: EconomicOCP, ss: Optional[SteadyState]) -> tuple[np.ndarray, float]:
    """Row scales of ``g`` and the cost scale of the model at its steady state (ones without one)."""
    if ss is None or not ss.success:
        return np.ones(prob.ng), 1.0
    from ..lq.approximation import linearize

    sc = linearize(prob, ss).scaling
    return sc.rows, float(sc.cost)


def _guesses(prob, P, ss, initial_guesses, n_phases: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    nlp_guess = []
    if initial_guesses is not None:
        for i, g in enumerate(initial_guesses):
            nlp_guess.append((f"given {i}",) + _as_guess(prob, P, g, ss))
        return nlp_guess
    x0 = ss.x if ss is not None and ss.success else 0.5 * sum(prob.sampling_box())[:prob.nx]
    if ss is not None and ss.success:
        nlp_guess.append(("steady state", np.tile(ss.x, (P, 1)), np.tile(ss.u, (P, 1))))
    for i, (X, U) in enumerate(sinusoidal_guesses(prob, P, x0, n_phases)):
        nlp_guess.append((f"sinusoid, phase {i}/{n_phases}", X, U))
    return nlp_guess


def _as_guess(prob, P: int, g, ss) -> tuple[np.ndarray, np.ndarray]:
    """A user's guess: a pair ``(X, U)``, an input sequence ``U`` (states simulated) or a packed vector."""
    from .guesses import simulate_periodic_input

    nx, nu = prob.nx, prob.nu
    if isinstance(g, (tuple, list)) and len(g) == 2 and np.size(g[0]) == P * nx and np.size(g[1]) == P * nu:
        return np.asarray(g[0], float).reshape(P, nx), np.asarray(g[1], float).reshape(P, nu)
    a = np.asarray(g, float).reshape(-1)
    if a.size == P * nu:
        U = a.reshape(P, nu)
        x0 = ss.x if ss is not None and ss.success else 0.5 * sum(prob.sampling_box())[:nx]
        return simulate_periodic_input(prob, x0, U), U
    if a.size == P * (nx + nu):
        return a[:P * nx].reshape(P, nx), a[P * nx:].reshape(P, nu)
    raise ModelError(f"an initial guess of period {P} must be (X, U) of shapes ({P}, {nx}) and ({P}, {nu}), "
                     f"U alone, or a vector of {P * (nx + nu)} entries; got {np.shape(g)}")


def solve_periodic_orbit(prob: EconomicOCP, P: int, *, steady_state: Optional[SteadyState] = None,
                         initial_guesses: Optional[Sequence] = None, n_phases: int = 4) -> PeriodicOrbit:
    r"""The cheapest ``P``-periodic orbit found from several starts, polished and verified.

    Parameters
    ----------
    prob : EconomicOCP
    P : int
        Period (positive integer).
    steady_state : SteadyState, optional
        The optimal steady state: the reference of ``gain`` and one start
        (default: solved once per model).
    initial_guesses : sequence, optional
        Starts replacing the default ones: each a pair ``(X, U)`` of shapes
        ``(P, nx)``, ``(P, nu)``, an input sequence ``U`` alone (states
        simulated from ``x̄``), or a packed vector ``[X; U]``.
    n_phases : int
        Default starts: the steady state and ``n_phases`` phase-shifted
        sinusoids over the input box (:func:`lqempc.periodic.guesses.sinusoidal_guesses`).

    Returns
    -------
    PeriodicOrbit
        The cheapest start that Ipopt solved, polished by Newton's method on
        its active set (:func:`lqempc.periodic.polish.polish_orbit`) and
        verified (:func:`lqempc.periodic.verify.verify_orbit`); when no start
        converges, ``success=False`` with the solver's status.

    Notes
    -----
    One CasADi solver per ``(model, P)`` serves every start (:func:`lqempc.periodic.nlp.orbit_nlp`);
    the problem and the sign convention of its multipliers are those of
    :class:`PeriodicOrbit` (Notes).

    Examples
    --------
    A scalar plant that earns from moving: ``x⁺ = x/2 + u``, ``ℓ = x² - 3u²``.
    Its best steady state is ``x = u = 0`` (cost 0); the period-2 orbit
    ``x = ∓2/3``, ``u = ±1`` costs ``4/9 - 3`` per step, with ``λ̄ = ∓8/9``:

    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> orb = lq.solve_periodic_orbit(prob, 2).shifted(0)
    >>> orb.success, round(orb.average_cost, 9), round(4 / 9 - 3, 9)
    (True, -2.555555556, -2.555555556)
    >>> sorted(zip(orb.x.ravel().round(9).tolist(), orb.u.ravel().round(9).tolist(), orb.lam.ravel().round(9).tolist()))
    [(-0.666666667, 1.0, -0.888888889), (0.666666667, -1.0, 0.888888889)]
    >>> lq.solve_periodic_orbit(prob, 0)
    Traceback (most recent call last):
        ...
    lqempc.exceptions.ModelError: P must be a positive integer, got 0
    """
    from ..core.cache import cached, make_key, model_fingerprint

    if not isinstance(prob, EconomicOCP):
        raise ModelError(f"prob must be an EconomicOCP, got {type(prob).__name__}")
    P = check_period(P)
    ss = steady_state if steady_state is not None else _steady_state_or_none(prob)
    nlp = orbit_nlp(prob, P)
    starts, results = [], []
    for kind, X0, U0 in _guesses(prob, P, ss, initial_guesses, n_phases):
        r = nlp.solve(X0, U0)
        results.append(r)
        starts.append({"kind": kind, "success": r["success"], "status": r["return_status"],
                       "average_cost": r["cost"] / P, "iterations": r["iterations"]})
    fingerprint = cached(prob, make_key("ModelFingerprint"), lambda: model_fingerprint(prob), "ModelFingerprint")
    common = dict(period=P, starts=tuple(starts), model=fingerprint, model_name=prob.name,
                  x_names=tuple(prob.x_names), u_names=tuple(prob.u_names))
    return _best(prob, nlp, ss, results, common)


def _steady_state_or_none(prob: EconomicOCP) -> Optional[SteadyState]:
    from ..exceptions import SolverError

    try:
        return default_steady_state(prob)
    except SolverError:  # no steady state: the orbit has no reference, its gain is NaN
        return None


def _best(prob, nlp, ss, results: list, common: dict) -> PeriodicOrbit:
    P = common["period"]
    good = [r for r in results if r["success"] and np.isfinite(r["cost"])]
    if not good:
        statuses = sorted({r["return_status"] for r in results})
        best = min(results, key=lambda r: r["cost"] if np.isfinite(r["cost"]) else np.inf)
        return PeriodicOrbit(x=best["X"], u=best["U"], lam=best["lam"], mu=best["mu"],
                             average_cost=best["cost"] / P, gain=float("nan"), success=False,
                             status=ipopt_status(best["return_status"], False),
                             message=f"no start of period {P} converged ({len(results)} tried): " + "; ".join(statuses),
                             **common)
    r = min(good, key=lambda r: r["cost"])
    rows, c = scales(prob, ss)
    X, U, lam, mu = r["X"], r["U"], r["lam"], r["mu"]
    pol = polish_orbit(nlp.stages, X, U, lam, mu, rows, c)
    note = "polished by Newton on its active set" if pol is not None else "not polished"
    if pol is not None:
        X, U, lam, mu = pol
    ver = verify_orbit(nlp.stages, X, U, lam, mu)
    avg = float(np.mean([float(prob.ell(X[k], U[k])) for k in range(P)]))
    gain, ref, ell_bar = gain_of(prob, ss, avg)
    size = max(1.0, float(np.abs(X).max()))
    kkt_scale = max(1.0, float(np.abs(lam).max()), c)
    ok = ver["closure"] <= VERIFY_TOL * size and ver["kkt"] <= VERIFY_TOL * kkt_scale
    msg = (f"{sum(s['success'] for s in common['starts'])} of {len(results)} starts converged (Ipopt: "
           f"{r['return_status']}); {note}; closure {ver['closure']:.1e}, KKT residual {ver['kkt']:.1e}")
    if not ok:
        msg += f"; verification failed (tolerance {VERIFY_TOL:g} of the orbit's scale)"
    return PeriodicOrbit(x=X, u=U, lam=lam, mu=mu, average_cost=avg, gain=gain, success=ok,
                         status=Status.SOLVED if ok else Status.INEXACT, message=msg, steady_state_cost=ell_bar,
                         gain_reference=ref, verification=ver, minimal_period=minimal_period(prob, ss, X, U),
                         **common)


def minimal_period(prob: EconomicOCP, ss: Optional[SteadyState], X: np.ndarray, U: np.ndarray) -> int:
    """The least divisor ``d`` of ``P = len(X)`` with ``X``, ``U`` ``d``-periodic, to :data:`VERIFY_TOL` of
    each variable's scale (:mod:`lqempc.model.scaling`; ones without a steady state)."""
    P = X.shape[0]
    if ss is not None and ss.success:
        from ..lq.approximation import linearize

        sc = linearize(prob, ss).scaling
        sx, su = sc.x, sc.u
    else:
        sx, su = np.ones(prob.nx), np.ones(prob.nu)
    for d in range(1, P):
        if P % d == 0 and np.all(np.abs(np.roll(X, -d, axis=0) - X) <= VERIFY_TOL * sx) and np.all(
                np.abs(np.roll(U, -d, axis=0) - U) <= VERIFY_TOL * su):
            return d
    return P
