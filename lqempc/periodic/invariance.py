r"""The periodic counterpart of the paper's invariance argument, in its two parts.

**Stationarity.**  At every phase ``k`` the orbit with ``λ̄_k`` satisfies the
Euler–Lagrange equations of time-varying scheme (iii) from ``x̂ = x̄_k``
(``λ_N = λ̄_{k+N}``), and a solve warm-started on it returns it; under
scheme (ii) (``λ_N = 0``) they fail, and ``u_0`` moves unless an active
bound holds it.

**Optimality.**  Whether the orbit is also the *best* horizon-``N``
solution is what periodic strict dissipativity decides: the rotated
objective of scheme (iii) is then minimal on the orbit.  A local certificate
(:func:`lqempc.periodic_certificate`) proves it near the orbit only; solves of
scheme (iii) from other starts (the steady state, sinusoids) that end at a
cheaper KKT point refute it.  A report must say which of the two holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..lq.euler_lagrange import euler_lagrange_residuals, max_residual
from ..model.problem import EconomicOCP, check_horizon
from ..core.results import Result
from ..steady.sop import SteadyState
from .guesses import sinusoidal_guesses
from .orbit import PeriodicOrbit
from .schemes import check_orbit, orbit_cost, orbit_guess, periodic_ocp_solver, solve_periodic_ocp

__all__ = ["PeriodicInvariance", "periodic_invariance", "stationarity_at", "cheaper_solutions"]

#: stationarity holds at a phase when the orbit's NCO residual is below this
NCO_TOL = 1e-8
#: ... and the warm-started solve returns the orbit to this
RETURN_TOL = 1e-6


@dataclass(frozen=True)
class PeriodicInvariance(Result):
    """Stationarity and optimality of an orbit under the time-varying schemes, horizon ``N``.

    Attributes
    ----------
    N, period : int
    phases : tuple of dict
        Per phase ``k``: ``nco_iii`` (largest Euler–Lagrange residual of the
        orbit in scheme iii), ``return_error`` (largest distance of the
        warm-started scheme-(iii) solve to the orbit in ``x``, ``u``, ``λ``),
        ``solver``, ``nco_ii`` (the same residual in scheme ii),
        ``u0_move_ii`` (``|u_0 - ū_k|_∞`` of the scheme-(ii) solve, over the
        input ranges), ``orbit_cost``, ``best_cost`` and ``best_start``
        (the cheapest scheme-(iii) solution of the multistart).
    stationary : bool
        Every phase: ``nco_iii <= 1e-8`` and ``return_error <= 1e-6``.
    ii_moves : bool
        At some phase scheme (ii) moves ``u_0`` (by more than ``1e-6`` of the input range).
    optimal : bool or None
        ``False``: a multistart solve found a cheaper horizon-``N`` solution
        at some phase (``cheaper``); ``True``: ``certificate`` holds and
        nothing cheaper was found (local only, see :attr:`optimality`);
        ``None``: nothing cheaper found, no certificate.
    cheaper : tuple of dict
        The refutations: phase, its cost, the orbit's, the start it came from.
    certificate : dict
        :class:`~lqempc.periodic.PeriodicCertificate` (``to_dict``), when given.
    optimality : str
        One sentence: which part holds.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> inv = lq.periodic_invariance(prob, lq.solve_periodic_orbit(prob, 2), 3)
    >>> inv.stationary, inv.optimal
    (True, None)
    """

    N: int
    period: int
    phases: tuple
    stationary: bool
    ii_moves: bool
    optimal: Optional[bool]
    cheaper: tuple = ()
    certificate: dict = field(default_factory=dict)
    optimality: str = ""

    @property
    def nco_max(self) -> float:
        return max(p["nco_iii"] for p in self.phases)

    @property
    def return_error_max(self) -> float:
        return max(p["return_error"] for p in self.phases)


def _distance(sol, g) -> float:
    return float(max(np.abs(sol.x - g.x).max(), np.abs(sol.u - g.u).max(), np.abs(sol.lam - g.lam).max()))


def stationarity_at(prob: EconomicOCP, orbit: PeriodicOrbit, k: int, N: int, *,
                    steady_state: Optional[SteadyState] = None) -> dict:
    """The stationarity part at phase ``k``: NCO residuals of the orbit in (iii) and (ii), the warm-started
    (iii) solve's distance to it, the (ii) solve's move of ``u_0`` (:class:`PeriodicInvariance`)."""
    xk = orbit.x[k]
    j = orbit.index(k + N)[0]
    g3, g2 = orbit_guess(prob, orbit, k, N, "iii"), orbit_guess(prob, orbit, k, N, "ii")
    nco3 = max_residual(euler_lagrange_residuals(prob, g3, "iii", xk, lam_bar=orbit.lam[j]))
    nco2 = max_residual(euler_lagrange_residuals(prob, g2, "ii", xk))
    s3 = solve_periodic_ocp(prob, xk, N, "iii", orbit=orbit, phase=k, steady_state=steady_state)
    s2 = solve_periodic_ocp(prob, xk, N, "ii", orbit=orbit, phase=k, steady_state=steady_state)
    lo, hi = prob.sampling_box()
    urange = np.maximum(hi[prob.nx:] - lo[prob.nx:], 1e-300)
    return {"phase": int(k), "nco_iii": nco3, "return_error": _distance(s3, g3) if s3.success else float("inf"),
            "solver": s3.solver, "nco_ii": nco2, "ii_success": s2.success,
            "u0_move_ii": float(np.max(np.abs(s2.u[0] - orbit.u[k]) / urange)) if s2.success else float("nan"),
            "orbit_cost": g3.cost}


def _starts(prob, orbit, k: int, N: int, ss, n_sinusoids: int) -> list:
    """Guesses of the horizon-``N`` OCP from ``x̄_k``: the steady state, then sinusoids (states simulated)."""
    out = []
    if ss is not None and ss.success:
        X = np.tile(ss.x, (N + 1, 1))
        X[0] = orbit.x[k]
        out.append(("steady state", np.concatenate([X.ravel(), np.tile(ss.u, N), ss.u if prob.nh else []])))
    for i, (_, U) in enumerate(sinusoidal_guesses(prob, N, orbit.x[k], n_sinusoids) if n_sinusoids else []):
        X = _rollout(prob, orbit.x[k], U)
        out.append((f"sinusoid {i}", np.concatenate([X.ravel(), U.ravel(), U[-1] if prob.nh else []])))
    return out


def _rollout(prob, x0, U) -> np.ndarray:
    """``x_0 = x0``, ``x_{j+1} = f(x_j, u_j)`` clipped to the state bounds: ``(N+1, nx)``."""
    xs = [np.asarray(x0, float)]
    for u in U:
        xs.append(np.clip(np.asarray(prob.f(xs[-1], u), float).ravel(), prob.x_lb, prob.x_ub))
    return np.array(xs)


def cheaper_solutions(prob: EconomicOCP, orbit: PeriodicOrbit, k: int, N: int, *,
                      steady_state: Optional[SteadyState] = None, n_sinusoids: int = 2,
                      rtol: float = 1e-6) -> dict:
    """The optimality part at phase ``k``: scheme (iii) from ``x̄_k`` and other starts; the cheapest KKT point.

    A solution counts only if the chain solved it, its Euler–Lagrange
    residuals are below ``1e-6`` and its constraints hold to ``1e-7``; it
    refutes the orbit's optimality when its cost is below the orbit's by more
    than ``rtol`` relative to ``max(1, |J_orbit|)``, far above what an
    interior-point solution inside ``1e-8`` of its bounds can gain.
    """
    solver = periodic_ocp_solver(prob, N, "iii", orbit, k, steady_state=steady_state)
    j = orbit.index(k + N)[0]
    J_orb = orbit_cost(prob, orbit, k, N, "iii")
    best = {"phase": int(k), "orbit_cost": J_orb, "best_cost": J_orb, "best_start": "orbit", "starts": 0}
    for name, w in _starts(prob, orbit, k, N, steady_state, n_sinusoids):
        sol = solver.solve(orbit.x[k], warm_start=w)
        best["starts"] += 1
        if not sol.success:
            continue
        el = euler_lagrange_residuals(prob, sol, "iii", orbit.x[k], lam_bar=orbit.lam[j])
        res, infeas = max_residual(el), float(np.max(el["primal_infeasibility"], initial=0.0))
        if res <= 1e-6 and infeas <= 1e-7 and sol.cost < best["best_cost"]:
            best.update(best_cost=float(sol.cost), best_start=name, best_u=sol.u.copy(), best_solver=sol.solver,
                        best_kkt=res)
    best["cheaper"] = bool(best["best_cost"] < J_orb - rtol * max(1.0, abs(J_orb)))
    return best


def periodic_invariance(prob: EconomicOCP, orbit: PeriodicOrbit, N: int, *,
                        steady_state: Optional[SteadyState] = None, phases: Optional[Sequence[int]] = None,
                        n_sinusoids: int = 2, certificate=None) -> PeriodicInvariance:
    """Stationarity at every phase and optimality by multistart (:mod:`lqempc.periodic.invariance`).

    Parameters
    ----------
    prob : EconomicOCP
    orbit : PeriodicOrbit
    N : int
        Horizon.
    steady_state : SteadyState, optional
        The steady state, a start of the multistart and the reference of scheme (ii)'s solver.
    phases : sequence of int, optional
        Phases to test (default all).
    n_sinusoids : int
        Sinusoidal starts per phase, besides the steady state.
    certificate : PeriodicCertificate, optional
        A certificate of local periodic strict dissipativity (:func:`lqempc.periodic_certificate`).

    Returns
    -------
    PeriodicInvariance

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> orb = lq.solve_periodic_orbit(prob, 2)
    >>> inv = lq.periodic_invariance(prob, orb, 3, certificate=lq.periodic_certificate(prob, orb))
    >>> inv.stationary, inv.nco_max < 1e-12, inv.optimal
    (True, True, True)
    """
    check_orbit(prob, orbit)
    N = check_horizon(N)
    ks = list(range(orbit.period)) if phases is None else [int(k) % orbit.period for k in phases]
    rows = []
    for k in ks:
        r = stationarity_at(prob, orbit, k, N, steady_state=steady_state)
        r.update({kk: v for kk, v in cheaper_solutions(prob, orbit, k, N, steady_state=steady_state,
                                                       n_sinusoids=n_sinusoids).items() if kk != "phase"})
        rows.append(r)
    stationary = all(r["nco_iii"] <= NCO_TOL and r["return_error"] <= RETURN_TOL for r in rows)
    moves = any(np.isfinite(r["u0_move_ii"]) and r["u0_move_ii"] > 1e-6 for r in rows)
    cheaper = tuple({"phase": r["phase"], "cost": r["best_cost"], "orbit_cost": r["orbit_cost"],
                     "start": r["best_start"], "solver": r.get("best_solver", ""), "u": r.get("best_u")}
                    for r in rows if r["cheaper"])
    cert = certificate.to_dict() if certificate is not None else {}
    optimal, text = _optimality(cheaper, cert, N, len(ks), sum(r["starts"] for r in rows))
    return PeriodicInvariance(N=N, period=orbit.period, phases=tuple(rows), stationary=stationary, ii_moves=moves,
                              optimal=optimal, cheaper=cheaper, certificate=cert, optimality=text)


def _optimality(cheaper: tuple, cert: dict, N: int, n_phases: int, n_starts: int) -> tuple:
    if cheaper:
        c = min(cheaper, key=lambda r: r["cost"] - r["orbit_cost"])
        return False, (f"from x̄_{c['phase']} a horizon-{N} solution of scheme (iii) found from the "
                       f"{c['start']} costs {c['cost']:.6g}, below the {c['orbit_cost']:.6g} of following the orbit "
                       f"({len(cheaper)} of {n_phases} phases); the orbit is stationary there but not optimal, so "
                       "invariance does not follow from stationarity")
    searched = f"{n_starts} multistart solves over {n_phases} phases found nothing cheaper than the orbit"
    if cert.get("holds"):
        return True, (f"the {cert.get('method')} certificate (margin {cert.get('margin', float('nan')):.3g}) and "
                      f"{searched}; this is local: optimality beyond a neighbourhood of the orbit is not certified")
    return None, f"{searched}, and no certificate holds"
