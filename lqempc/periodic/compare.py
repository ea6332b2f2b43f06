r"""The LQ approximation along an orbit against the nonlinear time-varying OCP: errors of second order.

From :math:`\hat x = \bar x_k + \delta` the nonlinear solution of scheme (iii)
or (i) is the orbit plus the solution of the time-varying LQ-OCP of the
stage data :math:`A_{k+j}, B_{k+j}, W_{k+j}` (:func:`lqempc.linearize_orbit`)
with the strongly active rows held, up to :math:`O(|\delta|^2)`.  Scheme (ii)
is not compared: the orbit does not solve it, so there is no expansion point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..exceptions import ModelError
from ..model.problem import EconomicOCP, Scheme, as_scheme, check_horizon
from ..core.results import Result
from ..steady.sop import SteadyState
from .dissipativity import orbit_scaling, stage_active_rows
from .lq import PeriodicLQ, linearize_orbit
from .orbit import PeriodicOrbit
from .schemes import check_orbit, check_phase, orbit_guess, solve_periodic_ocp

__all__ = ["OrbitComparison", "compare_orbit_lq_nl", "orbit_lq_solution"]


@dataclass(frozen=True)
class OrbitComparison(Result):
    """LQ versus nonlinear solutions near an orbit, per radius of the initial deviation.

    Attributes
    ----------
    N, phase : int
    scheme : Scheme
    radii : ndarray
        Radii ``r`` of ``x̂ = x̄_k + r d`` (``d`` of unit max norm in units of the state ranges).
    errors : dict
        ``x``, ``u``, ``lam``: ``max_j |nonlinear - (orbit + LQ)|`` per radius, in
        units of the variables' ranges (``lam`` over its largest entry on the orbit).
    order : dict
        The slope of ``log error`` against ``log r`` (2 for second order).
    outcome : str
        ``"exact"`` (errors at solver accuracy), ``"second order"`` (every slope
        above 1.8), ``"not second order"`` or ``"not computed"``.
    failures : tuple
        Radii whose solve failed or changed the active set (left out).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> cmp = lq.compare_orbit_lq_nl(prob, lq.solve_periodic_orbit(prob, 2), 4)
    >>> cmp.outcome, cmp.order["u"] > 1.8
    ('second order', True)
    """

    N: int
    phase: int
    scheme: Scheme
    radii: np.ndarray
    errors: dict
    order: dict
    outcome: str
    failures: tuple = ()
    direction: Optional[np.ndarray] = field(default=None, repr=False)


def orbit_lq_solution(plq: PeriodicLQ, phase: int, N: int, scheme, delta: np.ndarray, active: list):
    r"""The time-varying LQ-OCP's deviations ``(Δx, Δu, Δλ)`` from ``Δx_0 = δ`` (dense KKT solve).

    Notes
    -----
    :math:`\min \sum_j \tfrac12 \Delta z_j^\top W_{k+j} \Delta z_j` subject to
    :math:`\Delta x_0 = \delta`, :math:`\Delta x_{j+1} = A_{k+j}\Delta x_j + B_{k+j}\Delta u_j`,
    :math:`G_{k+j}\Delta z_j = 0` for the active rows (state rows from
    :math:`j = 1`) and :math:`\Delta x_N = 0` in scheme (i); no terminal
    Hessian (:math:`V_f` is linear).  Its multipliers are :math:`\Delta\lambda_j`
    in lqempc's convention (:math:`\lambda_0` of :math:`\delta - \Delta x_0`).
    """
    s = as_scheme(scheme)
    P, nx, nu = plq.period, plq.nx, plq.nu
    nz = nx + nu
    idx = (phase + np.arange(N + 1)) % P
    nv = N * nz + nx
    cons, rhs = [], []
    xsl = lambda j: slice(j * nz, j * nz + nx) if j < N else slice(N * nz, N * nz + nx)
    E = np.zeros((nx, nv))
    E[:, xsl(0)] = np.eye(nx)
    cons.append(E), rhs.append(delta)
    for j in range(N):
        E = np.zeros((nx, nv))
        E[:, j * nz:(j + 1) * nz] = np.hstack([plq.A[idx[j]], plq.B[idx[j]]])
        E[:, xsl(j + 1)] -= np.eye(nx)
        cons.append(E), rhs.append(np.zeros(nx))
    for j in range(N):
        rows = [r for r in active[idx[j]] if j > 0 or r >= 2 * nx]
        if rows:
            E = np.zeros((len(rows), nv))
            E[:, j * nz:(j + 1) * nz] = np.hstack([plq.C[idx[j]], plq.D[idx[j]]])[rows]
            cons.append(E), rhs.append(np.zeros(len(rows)))
    if s is Scheme.TERMINAL_EQUALITY:
        E = np.zeros((nx, nv))
        E[:, xsl(N)] = np.eye(nx)
        cons.append(E), rhs.append(np.zeros(nx))
    H = np.zeros((nv, nv))
    for j in range(N):
        H[j * nz:(j + 1) * nz, j * nz:(j + 1) * nz] = plq.W[idx[j]]
    G, b = np.vstack(cons), np.concatenate(rhs)
    K = np.block([[H, G.T], [G, np.zeros((G.shape[0], G.shape[0]))]])
    sol = np.linalg.lstsq(K, np.concatenate([np.zeros(nv), b]), rcond=None)[0]
    v, y = sol[:nv], sol[nv:]
    dX = np.vstack([v[j * nz:j * nz + nx] for j in range(N)] + [v[N * nz:]])
    dU = np.vstack([v[j * nz + nx:(j + 1) * nz] for j in range(N)])
    # y of "Δx_0 - δ = 0" is -λ_0; y of "AΔx + BΔu - Δx⁺ = 0" is λ_{j+1} (Lagrangian ½ΔzᵀWΔz + yᵀ(GΔz - b))
    lam = np.vstack([-y[:nx]] + [y[nx * (j + 1):nx * (j + 2)] for j in range(N)])
    return dX, dU, lam


def _direction(prob, orbit, k, sx) -> np.ndarray:
    d = sx * np.where(np.arange(prob.nx) % 2, -1.0, 1.0)
    x = orbit.x[k]
    d = np.where(x + 0.1 * d > prob.x_ub, -d, d)
    return np.where(x + 0.1 * d < prob.x_lb, -d, d)


def compare_orbit_lq_nl(prob: EconomicOCP, orbit: PeriodicOrbit, N: int, scheme="iii", *, phase: int = 0,
                        radii: Sequence[float] = (3e-3, 1e-3, 3e-4, 1e-4), direction=None,
                        steady_state: Optional[SteadyState] = None) -> OrbitComparison:
    """Nonlinear time-varying solutions from ``x̄_k + r d`` against the orbit plus the LQ prediction.

    Parameters
    ----------
    prob, orbit, N
    scheme : {"iii", "i"}
        The schemes the orbit solves (:mod:`lqempc.periodic.compare`).  In
        scheme (i) the adjoints are unique only modulo the unobservable
        subspace of ``(A_kᵀ, B_kᵀ)``, so their error need not vanish there.
    phase : int
    radii : sequence of float
        In units of the state ranges.
    direction : array_like, optional
        ``d`` (default: each state's range, signs alternating, pointing inside the bounds).

    Returns
    -------
    OrbitComparison

    Examples
    --------
    The reactor's period-2 orbit is its steady state twice; the errors fall as ``r²``:

    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> cmp = lq.compare_orbit_lq_nl(prob, lq.solve_periodic_orbit(prob, 2), 3, radii=(1e-2, 1e-3))
    >>> cmp.outcome, round(cmp.order["x"], 1)
    ('second order', 2.0)
    """
    check_orbit(prob, orbit)
    N, s, k = check_horizon(N), as_scheme(scheme), check_phase(orbit, phase)
    if s is Scheme.FREE:
        raise ModelError("scheme (ii) is not compared along an orbit: the orbit does not solve it")
    plq = linearize_orbit(prob, orbit)
    sz, rows, c = orbit_scaling(prob, plq)
    _, strong = stage_active_rows(plq, rows, c)
    sx, su = sz[:prob.nx], sz[prob.nx:]
    d = _direction(prob, orbit, k, sx) if direction is None else np.asarray(direction, float).reshape(prob.nx)
    d = d / np.max(np.abs(d) / sx)
    dX, dU, dL = orbit_lq_solution(plq, k, N, s, d, strong)
    g = orbit_guess(prob, orbit, k, N, s)
    lam_scale = max(1.0, float(np.abs(g.lam).max()))
    errs, used, fails = {"x": [], "u": [], "lam": []}, [], []
    for r in radii:
        sol = solve_periodic_ocp(prob, np.clip(orbit.x[k] + r * d, prob.x_lb, prob.x_ub), N, s, orbit=orbit,
                                 phase=k, steady_state=steady_state)
        same = sol.success and np.array_equal(sol.mu > 1e-9 * max(1.0, np.abs(sol.mu).max()),
                                              g.mu > 1e-9 * max(1.0, np.abs(g.mu).max()))
        if not same:
            fails.append(float(r))
            continue
        used.append(float(r))
        errs["x"].append(float(np.max(np.abs(sol.x - g.x - r * dX) / sx)))
        errs["u"].append(float(np.max(np.abs(sol.u - g.u - r * dU) / su)))
        errs["lam"].append(float(np.max(np.abs(sol.lam - g.lam - r * dL)) / lam_scale))
    return _outcome(N, k, s, np.array(used), errs, tuple(fails), d)


def _outcome(N, k, s, radii, errs, fails, d) -> OrbitComparison:
    order = {}
    for key, e in errs.items():
        e = np.asarray(e)
        ok = e > 1e-11
        order[key] = float(np.polyfit(np.log(radii[ok]), np.log(e[ok]), 1)[0]) if ok.sum() >= 2 else float("nan")
    if radii.size < 2:
        outcome = "not computed"
    elif all(np.max(e) <= 1e-9 for e in errs.values()):
        outcome = "exact"
    elif all(np.isfinite(o) and o >= 1.8 or np.max(errs[key]) <= 1e-9 for key, o in order.items()):
        outcome = "second order"
    else:
        outcome = "not second order"
    return OrbitComparison(N=N, phase=k, scheme=s, radii=radii, errors={kk: np.asarray(v) for kk, v in errs.items()},
                           order=order, outcome=outcome, failures=fails, direction=d)
