r"""The time-varying terminal schemes along a periodic orbit: one OCP solver per terminal phase.

From the orbit's phase ``k`` with horizon ``N`` the terminal phase is
``j = (k + N) mod P``, and the schemes read

- (i) ``x_N = x̄_j``;
- (ii) no terminal ingredient (the plain scheme (ii) solver, warm-started on the orbit);
- (iii) ``V_f(x) = λ̄_jᵀ x``, the paper's open time-varying counterpart of ``λ̄ᵀx``.

The OCP is the nonlinear OCP of :class:`lqempc.OCPSolver` with an
:class:`~lqempc.periodic.OrbitPoint` as its terminal data (every backend of
the chain reads only ``x`` and ``lam`` of it, and Newton–Riccati its ``u``
and ``μ`` as guesses; none assumes ``f(x̄, ū) = x̄``); the SQP, whose storage
rotates about the steady state, is left out.
"""

from __future__ import annotations

import numbers
from typing import Optional

import numpy as np

from ..core.hooks import provide
from ..exceptions import ModelError
from ..options import OCPOptions
from ..model.problem import EconomicOCP, Scheme, as_scheme, check_horizon, check_state
from ..model.solution import OCPSolution
from ..status import Status
from ..steady.sop import SteadyState
from .orbit import PeriodicOrbit

__all__ = ["check_orbit", "check_phase", "orbit_guess", "orbit_cost", "periodic_ocp_solver", "solve_periodic_ocp",
           "shift_on_orbit"]


def check_orbit(prob: EconomicOCP, orbit: object) -> PeriodicOrbit:
    """``orbit`` if it is a successful :class:`PeriodicOrbit` of ``prob``, else a one-line ``ModelError``."""
    from ..core.cache import cached, make_key, model_fingerprint

    if not isinstance(orbit, PeriodicOrbit):
        raise ModelError(f"orbit must be an lqempc.PeriodicOrbit, got {type(orbit).__name__}")
    if not orbit.success:
        raise ModelError(f"the orbit of period {orbit.period} is a failed solve ({orbit.status})")
    if orbit.x.shape[1] != prob.nx or orbit.u.shape[1] != prob.nu:
        raise ModelError(f"the orbit has nx = {orbit.x.shape[1]}, nu = {orbit.u.shape[1]}; the model "
                         f"{prob.name!r} has nx = {prob.nx}, nu = {prob.nu}")
    fp = cached(prob, make_key("ModelFingerprint"), lambda: model_fingerprint(prob), "ModelFingerprint")
    if orbit.model and orbit.model != fp:
        raise ModelError(f"the orbit was computed for the model {orbit.model_name!r} (fingerprint "
                         f"{orbit.model[:12]}), not for {prob.name!r} ({fp[:12]})")
    return orbit


def check_phase(orbit: PeriodicOrbit, phase: object) -> int:
    """``phase`` as an ``int`` in ``0..P-1``, else a one-line ``ModelError``."""
    if isinstance(phase, bool) or not isinstance(phase, numbers.Integral) or not 0 <= int(phase) < orbit.period:
        raise ModelError(f"phase must be an integer in 0..{orbit.period - 1} (the orbit's period is "
                         f"{orbit.period}), got {phase!r}")
    return int(phase)


def orbit_cost(prob: EconomicOCP, orbit: PeriodicOrbit, phase: int, N: int, scheme) -> float:
    """The objective of following the orbit from ``phase`` for ``N`` steps in ``scheme`` (``λ̄_jᵀx̄_j`` in iii)."""
    s, i = as_scheme(scheme), orbit.index(phase, N + 1)
    J = float(sum(float(prob.ell(orbit.x[a], orbit.u[a])) for a in i[:-1]))
    return J + (float(orbit.lam[i[-1]] @ orbit.x[i[-1]]) if s is Scheme.LINEAR_PENALTY else 0.0)


def orbit_guess(prob: EconomicOCP, orbit: PeriodicOrbit, phase: int, N: int, scheme, x0=None) -> OCPSolution:
    r"""The orbit from ``phase`` as a primal-dual point of the horizon-``N`` OCP (its warm start).

    Notes
    -----
    ``x_j = x̄_{k+j}``, ``u_j = ū_{k+j}``, ``λ_j = λ̄_{k+j}``, ``μ_j = μ̄_{k+j}``
    (indices modulo ``P``), except where the OCP differs from the periodic
    problem: ``x_0 = x̂`` is fixed, so the bound multipliers of ``x̄_k`` join
    ``λ_0 = λ̄_k - (μ̄_{x,ub} - μ̄_{x,lb})``; at ``k = N`` no row carries a
    multiplier (``λ_N = λ̄_{k+N}`` already holds the stage's adjoint); in
    scheme (i) ``ν = λ̄_{k+N}``.  At ``x̂ = x̄_k`` this point satisfies the
    Euler–Lagrange equations of scheme (iii) exactly (the periodic problem's
    KKT conditions, rearranged).
    """
    s, nx = as_scheme(scheme), prob.nx
    i = orbit.index(phase, N + 1)
    X, U = orbit.x[i].copy(), orbit.u[i[:-1]].copy()
    if x0 is not None:
        X[0] = np.asarray(x0, float).reshape(-1)
    lam, mu = orbit.lam[i].copy(), orbit.mu[i].copy()
    lam[0] -= mu[0, :nx] - mu[0, nx:2 * nx]
    mu[0, :2 * nx] = 0.0
    mu[N] = 0.0
    return OCPSolution(x=X, u=U, lam=lam, mu=mu, cost=orbit_cost(prob, orbit, phase, N, s), success=True,
                       status=Status.SOLVED, message=f"the period-{orbit.period} orbit from phase {phase}",
                       solver="orbit", solve_time=0.0, scheme=s,
                       terminal_multiplier=lam[N].copy() if s is Scheme.TERMINAL_EQUALITY else None,
                       u_terminal=orbit.u[i[-1]].copy() if prob.nh else None)


def shift_on_orbit(sol: OCPSolution, orbit: PeriodicOrbit, phase: int) -> OCPSolution:
    """Shift ``sol`` one step for the OCP of ``phase`` (the previous phase plus one), the orbit appended at the end."""
    from dataclasses import replace

    N, nx = sol.N, orbit.x.shape[1]
    j, jm = orbit.index(phase + N)[0], orbit.index(phase + N - 1)[0]
    mu = np.vstack([sol.mu[1:N], orbit.mu[jm:jm + 1], np.zeros((1, sol.mu.shape[1]))])
    mu[0, :2 * nx] = 0.0
    return replace(sol, x=np.vstack([sol.x[1:], orbit.x[j]]), u=np.vstack([sol.u[1:], orbit.u[jm]]),
                   lam=np.vstack([sol.lam[1:], orbit.lam[j]]), mu=mu,
                   terminal_multiplier=orbit.lam[j].copy() if sol.terminal_multiplier is not None else None,
                   u_terminal=orbit.u[j].copy() if sol.u_terminal is not None else None)


def periodic_ocp_solver(prob: EconomicOCP, N: int, scheme, orbit: PeriodicOrbit, phase: int = 0, *,
                        steady_state: Optional[SteadyState] = None, options: Optional[OCPOptions] = None,
                        method: Optional[str] = None):
    """The :class:`lqempc.OCPSolver` of the time-varying scheme at ``phase``, built once per terminal phase.

    Schemes (i) and (iii) get the orbit's point of phase ``(phase + N) mod P``
    as terminal data (cached on the orbit); scheme (ii) has none and is the
    plain solver of :func:`lqempc.ocp_solver`.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> orb = lq.solve_periodic_orbit(prob, 1)
    >>> s = lq.periodic_ocp_solver(prob, 5, "iii", orb)
    >>> s is lq.periodic_ocp_solver(prob, 5, "iii", orb), s.terminal.phase
    (True, 0)
    """
    from ..core.cache import cached, make_key
    from ..ocp.solver import OCPSolver, ocp_options, ocp_solver

    N, s = check_horizon(N), as_scheme(scheme)
    check_orbit(prob, orbit)
    phase = check_phase(orbit, phase)
    opts = ocp_options(options, method)
    if s is Scheme.FREE:
        return ocp_solver(prob, N, s, steady_state=steady_state, options=opts)
    pt = orbit.point(phase + N)
    key = make_key("PeriodicOCPSolver", model=orbit.model, N=N, scheme=s, options=opts, extra=(pt.phase,))
    return cached(orbit, key, lambda: OCPSolver(prob, N, s, steady_state=steady_state, options=opts, terminal=pt),
                  "PeriodicOCPSolver")


def solve_periodic_ocp(prob: EconomicOCP, x0, N: int, scheme, *, orbit: PeriodicOrbit, phase: int = 0,
                       steady_state: Optional[SteadyState] = None, options: Optional[OCPOptions] = None,
                       method: Optional[str] = None, warm_start=None, raise_on_failure: bool = False) -> OCPSolution:
    r"""The OCP of a time-varying scheme along ``orbit`` from ``x̂ = x0`` at ``phase`` (``solve_ocp(..., orbit=)``).

    Parameters
    ----------
    prob, x0, N, scheme
        As in :func:`lqempc.solve_ocp`.
    orbit : PeriodicOrbit
        An orbit of ``prob`` (refused, with one line, if it is of another model).
    phase : int
        The orbit's phase ``k`` at ``x̂``, ``0 <= k < P``.
    warm_start : OCPSolution or ndarray, optional
        Default: the orbit from ``phase`` (:func:`orbit_guess`, with ``x_0 = x̂``).

    Notes
    -----
    With :math:`j = (k + N) \bmod P` the schemes are (i) :math:`x_N = \bar x_j`,
    (ii) a free end, (iii) :math:`V_f(x) = \bar\lambda_j^\top x`; the
    Euler–Lagrange equations are those of :func:`lqempc.solve_ocp` with
    :math:`\lambda_N = \bar\lambda_j` in (iii).  From :math:`\hat x = \bar x_k`
    the orbit satisfies them (:func:`orbit_guess`), the periodic counterpart
    of the paper's invariance argument.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> orb = lq.solve_periodic_orbit(prob, 2)
    >>> sol = lq.solve_ocp(prob, orb.x[0], 4, "iii", orbit=orb, phase=0)
    >>> bool(np.allclose(sol.u.ravel(), orb.u[[0, 1, 0, 1]].ravel())), bool(np.allclose(sol.lam[-1], orb.lam[0]))
    (True, True)
    >>> lq.solve_ocp(prob, orb.x[0], 4, "iii", orbit=orb, phase=2)
    Traceback (most recent call last):
        ...
    lqempc.exceptions.ModelError: phase must be an integer in 0..1 (the orbit's period is 2), got 2
    """
    x0 = check_state(prob, x0)
    N, s = check_horizon(N), as_scheme(scheme)
    check_orbit(prob, orbit)
    phase = check_phase(orbit, phase)
    solver = periodic_ocp_solver(prob, N, s, orbit, phase, steady_state=steady_state, options=options, method=method)
    guess = warm_start if warm_start is not None else orbit_guess(prob, orbit, phase, N, s, x0)
    return solver.solve(x0, warm_start=guess, raise_on_failure=raise_on_failure)


provide("periodic.solve_ocp", solve_periodic_ocp)  # lqempc.solve_ocp(..., orbit=)
