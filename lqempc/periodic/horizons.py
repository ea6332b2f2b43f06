"""Minimal stabilizing horizons of the three time-varying schemes, by closed loops: a periodic Table 1."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..model.problem import EconomicOCP, Scheme, check_horizon
from ..core.results import Result
from ..steady.sop import SteadyState
from .closed_loop import orbit_deviation, simulate_periodic_closed_loop
from .orbit import PeriodicOrbit
from .schemes import check_orbit

__all__ = ["PeriodicHorizons", "periodic_horizons", "TOLERANCES"]

#: eventual deviation from the orbit (max over the last period, over the state ranges) that counts as converged
TOLERANCES = {"i": 1e-6, "ii": 1e-2, "iii": 1e-6}
#: ... or a contraction of the deviation by at least this factor per period, over each of the last three periods
RATE = 0.8


@dataclass(frozen=True)
class PeriodicHorizons(Result):
    """The periodic Table 1: per scheme the minimal stabilizing horizon and the eventual deviation.

    Attributes
    ----------
    horizons : tuple of int
        The horizons tried.
    steps : int
        Closed-loop length.
    initial_states : ndarray
        The initial states.
    start_phases : tuple of int
        The orbit's phase at each initial state: that of the orbit's point
        nearest to it (each state over its range).
    per_scheme : dict
        Scheme → ``N_min`` (the smallest tried ``N`` from which the closed
        loops of every initial state, and of every larger ``N`` tried, end
        within ``tol`` of the orbit; ``None`` if there is none), ``tol``,
        ``deviation`` (per ``N``: the largest eventual deviation over the
        initial states, NaN where a closed loop failed), ``failed`` (per ``N``:
        closed loops that ended with a failed OCP), and per initial state
        ``N_min_per_state``, ``deviation_per_state`` and ``rate_per_state``
        (per ``N``: the largest ratio of the deviations of consecutive
        periods over the last three, NaN with fewer than four periods).
    phase_free : tuple
        Schemes whose deviation is measured to the orbit at its best phase
        (scheme (ii) is time invariant and cannot know the phase).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> tab = lq.periodic_horizons(prob, lq.solve_periodic_orbit(prob, 2), horizons=(1, 2), steps=30)
    >>> tab.per_scheme["iii"]["N_min"], tab.per_scheme["iii"]["deviation"][0] < 1e-6
    (1, True)
    """

    horizons: tuple
    steps: int
    initial_states: np.ndarray
    per_scheme: dict
    start_phases: tuple = ()
    phase_free: tuple = ("ii",)
    notes: dict = field(default_factory=dict)

    def row(self, scheme: str) -> tuple:
        """``(N_min, eventual deviation at N_min)`` of a scheme (``None``, NaN where there is none)."""
        d = self.per_scheme[str(scheme)]
        if d["N_min"] is None:
            return None, float("nan")
        return d["N_min"], d["deviation"][list(self.horizons).index(d["N_min"])]


def _default_states(prob: EconomicOCP, orbit: PeriodicOrbit, ss: Optional[SteadyState]) -> np.ndarray:
    """The steady state (leaving steady-state operation) and the orbit's phase 0 moved by 1 % of the box."""
    lo, hi = prob.sampling_box()
    span = (hi - lo)[:prob.nx]
    near = np.clip(orbit.x[0] + 0.01 * span * np.where(np.arange(prob.nx) % 2, -1.0, 1.0), prob.x_lb, prob.x_ub)
    return np.array(([ss.x] if ss is not None and ss.success else []) + [near])


def periodic_horizons(prob: EconomicOCP, orbit: PeriodicOrbit, *, horizons: Sequence[int] = (1, 2, 3, 5, 8, 10),
                      steps: Optional[int] = None, initial_states=None, steady_state: Optional[SteadyState] = None,
                      tol: Optional[dict] = None) -> PeriodicHorizons:
    """Closed loops of the time-varying schemes (i), (ii), (iii) for each horizon; their minimal stabilizing ``N``.

    Parameters
    ----------
    prob : EconomicOCP
    orbit : PeriodicOrbit
    horizons : sequence of int
    steps : int, optional
        Closed-loop length (default ``6 P + 20``).
    initial_states : array_like, optional
        Rows of initial states (default: the steady state, and the orbit's
        phase 0 moved by 1 % of the state box); each starts at the phase of
        the orbit's point nearest to it.
    steady_state : SteadyState, optional
    tol : dict, optional
        Scheme → eventual deviation that counts as converged (default :data:`TOLERANCES`).

    Returns
    -------
    PeriodicHorizons

    Notes
    -----
    The eventual deviation of a closed loop is
    :math:`\\max_i |\\hat x_i - \\bar x_{i \\bmod P}|_\\infty` over its last
    period, each state over its range; for scheme (ii) to the orbit shifted
    by the phase that fits best (:func:`lqempc.periodic.orbit_deviation`).
    A closed loop converges when its eventual deviation is within the
    tolerance, or when the deviation contracts by at least :data:`RATE` per
    period over each of the last three periods (linear convergence, too slow
    to reach the tolerance in ``steps``).  As the paper's Table 1, a horizon
    counts when the closed loops of every initial state converge for it and
    for every larger horizon tried.  A closed loop stops early once a whole
    period lies within a tenth of the tolerance.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> tab = lq.periodic_horizons(prob, lq.solve_periodic_orbit(prob, 2), horizons=(1, 2), steps=30)
    >>> [tab.row(s)[0] for s in ("i", "ii", "iii")]
    [1, 1, 1]
    """
    check_orbit(prob, orbit)
    Ns = tuple(sorted({check_horizon(N) for N in horizons}))
    T = int(steps) if steps is not None else 6 * orbit.period + 20
    X0 = np.atleast_2d(np.asarray(initial_states, float)) if initial_states is not None else \
        _default_states(prob, orbit, steady_state)
    tols = {**TOLERANCES, **(tol or {})}
    lo, hi = prob.sampling_box()
    span = np.maximum((hi - lo)[:prob.nx], 1e-300)
    phases = tuple(int(np.argmin(np.max(np.abs(orbit.x - x0) / span, axis=1))) for x0 in X0)
    per = {}
    for s in Scheme:
        free, tol_s = s is Scheme.FREE, tols[s.value]
        dev = np.full((len(X0), len(Ns)), np.nan)   # eventual deviation per initial state and horizon
        rate = np.full_like(dev, np.nan)
        for i, (x0, k) in enumerate(zip(X0, phases)):
            for j, N in enumerate(Ns):
                cl = simulate_periodic_closed_loop(prob, x0, N, s, T, orbit=orbit, phase=k, steady_state=steady_state,
                                                   settle_tol=0.1 * tol_s, settle_scale=span, any_phase=free)
                if cl.success:
                    dev[i, j], rate[i, j] = _eventual(orbit_deviation(cl.x, orbit, k, span, any_phase=free),
                                                      orbit.period)
        ok = np.isfinite(dev) & ((dev <= tol_s) | (rate <= RATE))
        per[s.value] = {"N_min": _minimal(Ns, ok.all(axis=0)), "tol": tol_s,
                        "deviation": np.where(np.isnan(dev).any(axis=0), np.nan,
                                              np.max(np.nan_to_num(dev, nan=0.0), axis=0)).tolist(),
                        "failed": np.isnan(dev).sum(axis=0).tolist(),
                        "N_min_per_state": [_minimal(Ns, o) for o in ok],
                        "deviation_per_state": dev.tolist(), "rate_per_state": rate.tolist()}
    return PeriodicHorizons(horizons=Ns, steps=T, initial_states=X0, per_scheme=per, start_phases=phases)


def _eventual(d: np.ndarray, P: int) -> tuple[float, float]:
    """The deviation over the last period and the largest per-period contraction over the last three."""
    m = np.array([d[j - P:j].max() for j in range(len(d), P - 1, -P)])[::-1]   # per period, the last complete ones
    if m.size < 4:
        return float(m[-1]), float("nan")
    return float(m[-1]), float(np.max(m[-3:] / np.maximum(m[-4:-1], 1e-300)))


def _minimal(Ns: tuple, ok) -> Optional[int]:
    """The smallest ``N`` from which this and every larger horizon tried converged."""
    ok = [bool(v) for v in ok]
    return next((N for i, N in enumerate(Ns) if all(ok[i:])), None)
