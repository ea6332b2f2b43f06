"""The best periodic operation over a range of periods, with the record of what was searched."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Optional

import numpy as np

from ..exceptions import ModelError
from ..model.problem import EconomicOCP
from ..core.results import Result
from ..status import Status
from ..steady.sop import SteadyState
from .guesses import repeated, sinusoidal_guesses
from .orbit import GAIN_TOL, PeriodicOrbit, _steady_state_or_none, check_period, solve_periodic_orbit

__all__ = ["PeriodicSearch", "best_periodic_operation", "as_periods"]


@dataclass(frozen=True)
class PeriodicSearch(Result):
    """The outcome of :func:`best_periodic_operation`: the best orbit and what was tried.

    Attributes
    ----------
    orbit : PeriodicOrbit or None
        The cheapest verified orbit over the periods (``None`` when every
        solve failed); of period 1, the steady state, unless a longer one is
        cheaper by more than ``tol``.
    periods : tuple of int
    records : tuple of dict
        Per period searched: ``period``, ``starts``, ``successes`` (starts
        Ipopt solved), ``verified``, ``average_cost``, ``gain``, ``status``,
        ``minimal_period`` (of the best orbit found at that period).
    starts, successes : int
        Totals over the periods.
    beats : bool
        The best orbit is cheaper than ``ℓ(x̄, ū)`` by a gain above ``tol``.
    tol : float
    success : bool
        At least one orbit was found and verified.
    status : Status
    message : str
    skipped : tuple of int
        Periods not searched: beyond ``max_starts``, or after the first
        witness (``stopped``).
    stopped : bool
        The search stopped at its first orbit cheaper than the steady state.

    Examples
    --------
    >>> import lqempc as lq
    >>> res = lq.best_periodic_operation(lq.models.cstr(), periods=[1, 2, 3])
    >>> res.success, res.beats, res.orbit.period, res.starts
    (True, False, 1, 15)
    """

    orbit: Optional[PeriodicOrbit]
    periods: tuple
    records: tuple
    starts: int
    successes: int
    beats: bool
    tol: float
    success: bool
    status: Status
    message: str
    orbits: tuple = field(default=(), repr=False)
    skipped: tuple = ()
    stopped: bool = False

    _exclude = ("orbits",)

    @property
    def gain(self) -> float:
        return self.orbit.gain if self.orbit is not None else float("nan")

    def searched(self) -> str:
        """One sentence: the periods, starts and successes of the search, and the periods left out."""
        out = (f"{_span(self.periods)}: {self.starts} starts (the steady state, phase-shifted sinusoids over the "
               f"input box and the best orbits of the divisors of P, repeated), {self.successes} converged")
        if self.skipped:
            why = "after the first cheaper orbit" if self.stopped else "beyond the budget of starts"
            out += f"; {_span(self.skipped)} not searched ({why})"
        return out


def _span(periods) -> str:
    """``"P = 2..12"`` for a run of periods, ``"P = 2, 5"`` otherwise (``"no period"`` when empty)."""
    ps = list(periods)
    if not ps:
        return "no period"
    if ps == list(range(ps[0], ps[-1] + 1)) and len(ps) > 2:
        return f"P = {ps[0]}..{ps[-1]}"
    return "P = " + ", ".join(map(str, ps))


def as_periods(periods: Iterable) -> tuple:
    """Sorted distinct positive integers from ``periods`` (a range, a list, or ``"a:b"``)."""
    if isinstance(periods, str):
        try:
            a, b = (int(v) for v in periods.split(":"))
        except ValueError as exc:
            raise ModelError(f"periods must read 'first:last', got {periods!r}") from exc
        periods = range(a, b + 1)
    try:
        ps = sorted({check_period(p, "a period") for p in periods})
    except TypeError as exc:
        raise ModelError(f"periods must be an iterable of positive integers, got {periods!r}") from exc
    if not ps:
        raise ModelError("periods is empty")
    return tuple(ps)


def _seeds(prob, P: int, x0, found: dict, n_phases: int) -> list:
    guesses = [(np.tile(x0, (P, 1)), None)] if x0 is not None else []
    guesses += sinusoidal_guesses(prob, P, x0 if x0 is not None else 0.5 * sum(prob.sampling_box())[:prob.nx],
                                  n_phases)
    for d in sorted(found):
        if d < P and P % d == 0 and found[d].success and d > 1:
            guesses.append(repeated(found[d].x, found[d].u, P // d))
    return guesses


def best_periodic_operation(prob: EconomicOCP, periods: Iterable = range(1, 21), *,
                            steady_state: Optional[SteadyState] = None, n_phases: int = 4,
                            tol: float = GAIN_TOL, max_starts: Optional[int] = None,
                            stop_at_witness: bool = False) -> PeriodicSearch:
    r"""The cheapest periodic operation over ``periods`` (``P = 1`` is the steady-state problem).

    Parameters
    ----------
    prob : EconomicOCP
    periods : iterable of int or str
        Periods to search (``"1:20"`` reads as ``range(1, 21)``).
    steady_state : SteadyState, optional
        The optimal steady state (default: solved once per model).
    n_phases : int
        Sinusoidal starts per period.
    tol : float
        A longer orbit replaces a shorter one, and beats the steady state,
        only with a gain larger by more than ``tol`` (:attr:`PeriodicOrbit.gain`).
    max_starts : int, optional
        A budget of starts (Ipopt solves) over the whole search: periods
        whose starts would exceed it are not searched, and the result says
        which (``skipped``).
    stop_at_witness : bool
        Stop after the first period with an orbit cheaper than the steady
        state (a witness against optimal steady-state operation, not the best).

    Returns
    -------
    PeriodicSearch
        A search in which no orbit converged and verified has
        ``success=False`` and the solvers' status.  Every orbit is reported
        with its minimal period (:meth:`PeriodicOrbit.reduced`): nothing
        cheaper than the steady state gives the period-1 orbit, whatever
        periods were searched.

    Notes
    -----
    Every period gets the steady state, ``n_phases`` phase-shifted sinusoids
    over the input box (:func:`lqempc.periodic.guesses.sinusoidal_guesses`)
    and the best orbit of each divisor ``d > 1`` of ``P`` gone round ``P/d``
    times, so that a period never does worse than its divisors; one shared
    CasADi solver per period (:func:`lqempc.periodic.nlp.orbit_nlp`).  A
    ``P``-solve whose best orbit has a smaller minimal period ``d`` is also a
    ``d``-solve: it replaces the orbit of ``d`` where it is cheaper, and so
    seeds the multiples of ``d`` searched later.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> res = lq.best_periodic_operation(prob, periods=range(1, 4))
    >>> res.beats, res.orbit.period, round(res.orbit.average_cost, 6)
    (True, 2, -2.555556)
    >>> print(res.searched())
    P = 1..3: 15 starts (the steady state, phase-shifted sinusoids over the input box and the best orbits of the divisors of P, repeated), 15 converged
    """
    ps = as_periods(periods)
    ss = steady_state if steady_state is not None else _steady_state_or_none(prob)
    x0 = ss.x if ss is not None and ss.success else None
    found, records, done, skipped, used, stopped = {}, [], [], [], 0, False
    for P in ps:
        guesses = [(X, U if U is not None else np.tile(ss.u, (P, 1))) for X, U in _seeds(prob, P, x0, found,
                                                                                        n_phases)]
        if max_starts is not None and used + len(guesses) > max_starts:
            skipped.append(P)
            continue
        orb = solve_periodic_orbit(prob, P, steady_state=ss, initial_guesses=guesses)
        used += len(orb.starts)
        found[P] = orb
        done.append(P)
        red = orb.reduced()
        if red.period < P and red.success and (red.period not in found or not found[red.period].success
                                               or red.average_cost < found[red.period].average_cost):
            found[red.period] = red  # the P-solve is also a solve of its minimal period
        records.append({"period": P, "starts": len(orb.starts), "successes": sum(s["success"] for s in orb.starts),
                        "verified": orb.success, "average_cost": orb.average_cost, "gain": orb.gain,
                        "status": str(orb.status), "minimal_period": orb.minimal_period or P})
        if stop_at_witness and orb.success and np.isfinite(orb.gain) and orb.gain > tol:
            skipped += [q for q in ps if q > P]
            stopped = True
            break
    return _summary(tuple(done), found, records, tol, tuple(skipped), stopped)


def _summary(ps: tuple, found: dict, records: list, tol: float, skipped: tuple = (),
             stopped: bool = False) -> PeriodicSearch:
    starts, successes = sum(r["starts"] for r in records), sum(r["successes"] for r in records)
    orbits = tuple(found[P] for P in ps)
    good = sorted({id(o): o for o in (found[P].reduced() for P in found) if o.success}.values(),
                  key=lambda o: o.period)
    common = dict(periods=ps, records=tuple(records), starts=starts, successes=successes, tol=tol,
                  orbits=orbits, skipped=skipped, stopped=bool(stopped))
    if not good:
        st = sorted({r["status"] for r in records}) or ["not_computed"]
        return PeriodicSearch(None, beats=False, success=False, status=Status(st[0]) if len(st) == 1 else Status.FAILED,
                              message=f"no orbit converged and verified for P in {list(ps)} ({starts} starts): "
                                      + ", ".join(st), **common)
    best = good[0]
    for o in good[1:]:  # a longer period only if it is cheaper by more than tol (relative)
        ref = o.gain_reference if np.isfinite(o.gain_reference) else max(1.0, abs(best.average_cost))
        if o.average_cost < best.average_cost - tol * ref:
            best = o
    beats = bool(np.isfinite(best.gain) and best.gain > tol)
    msg = (f"a period-{best.period} orbit is cheaper than the steady state by {100 * best.gain:.4g} %"
           if beats else "no orbit is cheaper than the steady state")
    return PeriodicSearch(best, beats=beats, success=True, status=Status.SOLVED, message=msg, **common)
