"""Closed loops of the time-varying schemes along an orbit: the phase advances by one each step."""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..core.hooks import provide
from ..loops.closed_loop import ClosedLoop
from ..options import OCPOptions
from ..model.problem import EconomicOCP, as_scheme, check_horizon, check_state, check_steps
from ..steady.sop import SteadyState
from .orbit import PeriodicOrbit
from .schemes import check_orbit, check_phase, orbit_guess, periodic_ocp_solver, shift_on_orbit

__all__ = ["simulate_periodic_closed_loop", "orbit_deviation"]


def orbit_deviation(x: np.ndarray, orbit: PeriodicOrbit, phase: int, scale: Optional[np.ndarray] = None,
                    any_phase: bool = False) -> np.ndarray:
    """``|x̂_i - x̄_{(phase+i) mod P}|_∞`` along a closed loop ``x`` (``(T+1, nx)``), each state over ``scale``.

    With ``any_phase`` the distance to the orbit shifted by the phase that fits
    the last period best: a closed loop that settles on the orbit a few
    phases late is on the orbit all the same (scheme (ii) does not know the phase).
    """
    x = np.asarray(x, float)
    s = np.ones(x.shape[1]) if scale is None else np.asarray(scale, float)
    shifts = range(orbit.period) if any_phase else [0]
    tail = slice(max(0, x.shape[0] - orbit.period), x.shape[0])
    best = None
    for d in shifts:
        ref = orbit.x[orbit.index(phase + d, x.shape[0])]
        dev = np.max(np.abs(x - ref) / s, axis=1)
        if best is None or dev[tail].max() < best[tail].max():
            best = dev
    return best


def simulate_periodic_closed_loop(prob: EconomicOCP, x0, N: int, scheme, steps: int, *, orbit: PeriodicOrbit,
                                  phase: int = 0, steady_state: Optional[SteadyState] = None,
                                  options: Optional[OCPOptions] = None, method: Optional[str] = None,
                                  warm_start: bool = True, settle_tol: Optional[float] = None,
                                  settle_scale=None, any_phase: bool = False) -> ClosedLoop:
    """The closed loop ``x̂_{i+1} = f(x̂_i, κ_{(phase+i) mod P}(x̂_i))`` (``simulate_closed_loop(..., orbit=)``).

    Step ``i`` solves the OCP of phase ``(phase + i) mod P``
    (:func:`lqempc.periodic.solve_periodic_ocp`), warm-started on the previous
    solution shifted with the orbit appended (:func:`~lqempc.periodic.schemes.shift_on_orbit`),
    the first on the orbit itself.  ``deviation`` of the result is
    ``|x̂_T - x̄_{(phase+T) mod P}|`` (Euclidean), the distance to the orbit's
    point of the final phase.  With ``settle_tol`` the run stops early (``stopped_early``) once a whole
    period lies within ``settle_tol`` of the orbit (:func:`orbit_deviation` with ``settle_scale`` and
    ``any_phase``); without it, every step is taken (a periodic closed loop has no fixed point).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> orb = lq.solve_periodic_orbit(prob, 2)
    >>> cl = lq.simulate_closed_loop(prob, [0.0], 3, "iii", 40, orbit=orb)
    >>> cl.success, cl.deviation < 1e-9
    (True, True)
    """
    N, s = check_horizon(N), as_scheme(scheme)
    x = check_state(prob, x0)
    check_orbit(prob, orbit)
    phase = check_phase(orbit, phase)
    steps = check_steps(steps)
    xs, us, statuses, solvers, times = [x.copy()], [], [], [], []
    guess, failed, early = None, None, False
    for i in range(int(steps)):
        k = (phase + i) % orbit.period
        solver = periodic_ocp_solver(prob, N, s, orbit, k, steady_state=steady_state, options=options,
                                     method=method)
        if guess is None:
            guess = orbit_guess(prob, orbit, k, N, s, x)
        sol = solver.solve(x, warm_start=guess)
        statuses.append(sol.status)
        solvers.append(sol.solver)
        times.append(sol.solve_time)
        if not sol.success:
            failed = i
            break
        x = np.clip(np.asarray(prob.f(x, sol.u[0]), float).reshape(-1), prob.x_lb, prob.x_ub)
        us.append(sol.u[0].copy())
        xs.append(x)
        guess = shift_on_orbit(sol, orbit, (k + 1) % orbit.period) if warm_start else None
        if settle_tol is not None and len(xs) > orbit.period:
            tail = orbit_deviation(np.array(xs[-orbit.period:]), orbit, phase + len(xs) - orbit.period,
                                   settle_scale, any_phase)
            if tail.max() <= settle_tol:
                early = True
                break
    X = np.array(xs)
    end = orbit.x[(phase + X.shape[0] - 1) % orbit.period]
    return ClosedLoop(x=X, u=np.array(us).reshape(-1, prob.nu), success=failed is None,
                      deviation=float(np.linalg.norm(X[-1] - end)), statuses=tuple(statuses), solvers=tuple(solvers),
                      failed_step=failed, stopped_early=early, solve_times=np.array(times), scheme=s, N=N)


provide("periodic.closed_loop", simulate_periodic_closed_loop)  # lqempc.simulate_closed_loop(..., orbit=)
