"""LQ versus nonlinear primal-dual solutions: the numerical test of Assumption 3(iii)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .dissipativity import storage_for
from .lq import LQApproximation, linearize
from .riccati import recursion_for
from .systems import unobservable_subspace
from .ocp import ocp_solver
from .problem import EconomicOCP, Scheme, as_scheme, check_horizon
from .qp import lq_solver, riccati_solution
from .steady_state import SteadyState, default_steady_state

__all__ = ["LQComparison", "compare_lq_nl", "default_directions", "fit_order", "reachable_directions"]

QUANTITIES = ("x", "u", "lam")


@dataclass(frozen=True)
class LQComparison:
    """Errors between LQ and nonlinear solutions at ``x̂ = x̄ + r d``.

    Attributes
    ----------
    radii : ndarray
        The radii ``r`` (decreasing).
    errors : dict
        ``x``, ``u``, ``lam`` (and ``mu``) → array over radii of the worst (over
        directions that both problems solved) max-norm error over the whole
        trajectory; NaN where no direction was solved.
    order : dict
        Fitted log-log slope of each error against ``r``.
    scheme : Scheme
    N : int
    directions : ndarray
        Unit directions ``d`` used (rows).
    failures : list of dict
        ``{radius, direction, problem, status}`` for every failed solve.
    samples : list of dict
        One entry per (radius, direction) with the per-quantity errors.
    excluded : dict
        Scheme (i): how many of the default directions were left out because
        ``x_N = x̄`` is not reachable from them to first order, and why.
    unobservable_basis : ndarray, shape (nx, m)
        Scheme (i): the unobservable subspace of ``(Aᵀ, Bᵀ)``; ``errors["lam"]``
        is then measured modulo it (``errors["lam_raw"]`` without).

    Examples
    --------
    >>> import lqempc as lq
    >>> c = lq.compare_lq_nl(lq.models.cstr(), 10, "iii")
    >>> c.radii.shape, sorted(c.errors)
    ((8,), ['lam', 'mu', 'u', 'x'])
    """

    radii: np.ndarray
    errors: dict
    order: dict
    scheme: Scheme
    N: int
    directions: np.ndarray
    failures: list = field(default_factory=list)
    samples: list = field(default_factory=list, repr=False)
    excluded: dict = field(default_factory=dict)
    unobservable_basis: Optional[np.ndarray] = None

    def to_dict(self) -> dict:
        return {"scheme": str(self.scheme), "N": self.N, "radii": self.radii.tolist(),
                "errors": {k: [None if not np.isfinite(e) else float(e) for e in v]
                           for k, v in self.errors.items()},
                "order": {k: (None if not np.isfinite(v) else float(v)) for k, v in self.order.items()},
                "directions": self.directions.tolist(), "failures": self.failures,
                "excluded": self.excluded}


#: directions of the comparison beyond two states: a budget that does not grow with nx
DIRECTION_BUDGET = 16
#: coordinate axes included (both signs) before the Sobol points on the sphere
AXES_CAP = 4


def default_directions(nx: int, budget: int = DIRECTION_BUDGET, seed: int = 0) -> np.ndarray:
    """Deterministic unit directions of the LQ-vs-nonlinear comparison.

    Up to two states: ``±e_i`` and the normalised ``±(1, …, 1)``,
    ``±(1, -1, …)`` (8 for ``nx = 2``).  Beyond, a fixed budget: ``±e_i`` for
    the first :data:`AXES_CAP` states, then scrambled Sobol points mapped to
    the sphere (normalised Gaussian quantiles) up to ``budget`` directions,
    so that the number of solves does not grow with ``nx``.
    """
    if nx <= 2:
        d = [np.eye(nx)[i] * s for i in range(nx) for s in (1, -1)]
        if nx > 1:
            one = np.ones(nx) / np.sqrt(nx)
            alt = np.array([(-1) ** i for i in range(nx)], float) / np.sqrt(nx)
            d += [one, -one, alt, -alt]
        return np.array(d)
    import warnings

    from scipy.stats import norm, qmc

    d = [np.eye(nx)[i] * s for i in range(min(nx, AXES_CAP)) for s in (1, -1)]
    rest = max(0, int(budget) - len(d))
    if rest:
        with warnings.catch_warnings():  # the count need not be a power of 2
            warnings.simplefilter("ignore", UserWarning)
            pts = qmc.Sobol(d=nx, scramble=True, seed=seed).random(rest)
        g = norm.ppf(np.clip(pts, 1e-12, 1 - 1e-12))
        d += list(g / np.linalg.norm(g, axis=1, keepdims=True))
    return np.array(d)


def fit_order(radii: np.ndarray, errors: np.ndarray, floor: float = 1e-9) -> float:
    """Least-squares slope of ``log(error)`` against ``log(r)``.

    Points with an error below ``floor`` (solver accuracy) or NaN are left out;
    NaN when fewer than two points remain.
    """
    r = np.asarray(radii, float)
    e = np.asarray(errors, float)
    ok = np.isfinite(e) & (e > floor)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(r[ok]), np.log(e[ok]), 1)[0])


def compare_lq_nl(prob: EconomicOCP, N: int, scheme, steady_state: Optional[SteadyState] = None, *,
                  radii: Optional[Sequence[float]] = None, directions: Optional[np.ndarray] = None,
                  solver: str = "auto", lqa: Optional[LQApproximation] = None) -> LQComparison:
    r"""Compare LQ-OCP and nonlinear OCP solutions for shrinking ``|x̂ - x̄|``.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
    scheme : Scheme or str
    steady_state : SteadyState, optional
    radii : sequence of float, optional
        Default: 8 radii from 10 % of the smallest finite state range down by
        a factor 100, logarithmically spaced.
    directions : array_like, optional
        Rows are directions (normalised here); default :func:`default_directions`.
    solver : {"auto", "clarabel", "osqp"}
        Solver of the LQ-OCP.  ``"auto"``: the exact Riccati solution
        wherever it certifies that no inequality is active
        (:func:`solve_lq_ocp` with ``solver="riccati"``), Clarabel elsewhere.

    Returns
    -------
    LQComparison

    Notes
    -----
    Assumption 3(iii) of the paper asks

    .. math:: \| \xi_{LQ}(\hat x) - \xi(\hat x) \| = O(\| \hat x - \bar x \|^2),
              \qquad \xi \in \{x, u, \lambda, \mu\};

    the fitted slope ``order`` estimates the exponent.  Initial states that
    leave the state bounds are skipped; initial states for which either
    problem fails (scheme (i) from states that cannot reach :math:`\bar x`)
    are listed in ``failures`` and left out of the errors.

    Examples
    --------
    Assumption 3(iii) on the reactor: the LQ solution is second-order
    accurate for scheme (iii):

    >>> import lqempc as lq
    >>> c = lq.compare_lq_nl(lq.models.cstr(), 10, "iii")
    >>> round(c.order["x"], 1), round(c.order["u"], 1), round(c.order["lam"], 1)
    (2.0, 2.0, 2.0)
    """
    N = check_horizon(N)
    s = as_scheme(scheme)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    lqa = lqa if lqa is not None else linearize(prob, ss)
    span = prob.x_ub - prob.x_lb
    span = span[np.isfinite(span)]
    r0 = 0.1 * (float(span.min()) if span.size else 1.0)
    radii = np.asarray(radii if radii is not None else np.geomspace(r0, r0 / 100, 8), float)
    D = np.asarray(directions if directions is not None else default_directions(prob.nx), float)
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    excluded, V = {}, None
    if s is Scheme.TERMINAL_EQUALITY:
        D, excluded = reachable_directions(lqa, N, D)
        V = unobservable_subspace(lqa.A, lqa.B)
    auto = solver == "auto"
    lqs = lq_solver(lqa, N, s, "clarabel" if auto else solver)  # SolverError when the LQ-OCP is not convex
    fast = auto
    nl = ocp_solver(prob, N, s, ss, storage=storage_for(lqa, psd=True))
    proj = np.eye(prob.nx) - V @ V.T if V is not None and V.shape[1] else None
    keys = QUANTITIES + ("mu",) + (("lam_raw",) if proj is not None else ())
    errors = {k: np.full(radii.size, np.nan) for k in keys}
    failures, samples = [], []
    # along each direction from the largest radius down, each nonlinear solve warm-started
    # from the previous one (a far better guess than the steady state, and than the LQ solution)
    for j, d in enumerate(D):
        prev = None
        for i, r in enumerate(radii):
            x0 = ss.x + r * d
            if np.any(x0 < prob.x_lb) or np.any(x0 > prob.x_ub):
                continue
            # not in scheme (i): its x_N = x̄ is rank-deficient wherever (A, B) has uncontrollable
            # modes, and a failing warm-started SQP there spends seconds in qrqp before Ipopt takes over
            a = nl.solve(x0, warm_start=prev if s is not Scheme.TERMINAL_EQUALITY else None)
            if not a.success and prev is not None:
                a = nl.solve(x0)
            prev = a if a.success else None
            b = riccati_solution(lqa, x0, N, s) if fast else None
            if b is None or not b.success:  # an inequality is active: the QP
                b = lqs.solve(x0)
            bad = [(name, sol) for name, sol in (("nonlinear", a), ("lq", b)) if not sol.success]
            if bad:
                for name, sol in bad:
                    failures.append({"radius": float(r), "direction": d.tolist(), "problem": name,
                                     "status": sol.status, "order": (i, j)})
                continue
            dlam = a.lam - b.lam
            e = {"x": np.abs(a.x - b.x).max(), "u": np.abs(a.u - b.u).max(), "lam": np.abs(dlam).max(),
                 "mu": np.abs(a.mu - b.mu).max()}
            if proj is not None:
                e["lam_raw"] = e["lam"]
                e["lam"] = np.abs(dlam @ proj.T).max()
            samples.append({"radius": float(r), "direction": d.tolist(), "order": (i, j),
                            **{k: float(v) for k, v in e.items()}})
            for k in keys:
                errors[k][i] = e[k] if np.isnan(errors[k][i]) else max(errors[k][i], e[k])
    for rows in (failures, samples):  # radius by radius, as before
        rows.sort(key=lambda row: row.pop("order"))
    order = {k: fit_order(radii, errors[k]) for k in keys}
    return LQComparison(radii=radii, errors=errors, order=order, scheme=s, N=N, directions=D,
                        failures=failures, samples=samples, excluded=excluded, unobservable_basis=V)


def reachable_directions(lqa: LQApproximation, N: int, D: np.ndarray) -> tuple:
    """Project directions onto the first-order reachable set of scheme (i).

    ``x_N = x̄`` is reachable to first order in ``N`` steps from ``x̄ + r d``
    iff ``D₀ d = 0`` (:class:`lqempc.riccati.RiccatiResult`).  Each direction
    is projected onto that subspace; those that vanish are dropped, the rest
    normalised and deduplicated, and the basis vectors of the subspace added
    with both signs.

    Returns
    -------
    directions : ndarray
    excluded : dict
        ``{"count", "of", "reason", "subspace_dim"}``.
    """
    rr = recursion_for(lqa, N, Scheme.TERMINAL_EQUALITY)
    Z = rr.reachable_basis()
    if Z.shape[1] == lqa.nx:
        return D, {"count": 0, "of": len(D), "reason": "x̄ is reachable from every direction",
                   "subspace_dim": lqa.nx}
    kept = []
    for d in list(D) + [z * sgn for z in Z.T for sgn in (1, -1)]:
        p = Z @ (Z.T @ d)
        n = np.linalg.norm(p)
        if n < 1e-8:
            continue
        p = p / n
        if all(np.abs(p - q).max() > 1e-8 for q in kept):
            kept.append(p)
    moved = sum(1 for d in D if np.linalg.norm(d - Z @ (Z.T @ d)) > 1e-8)
    reason = (f"x_N = x̄ is reachable to first order in N = {N} steps only from a {Z.shape[1]}-dimensional "
              f"subspace of initial states; {moved} of {len(D)} default directions left it and were "
              "projected onto it (or dropped)")
    return (np.array(kept) if kept else np.zeros((0, lqa.nx))), {
        "count": moved, "of": len(D), "reason": reason, "subspace_dim": Z.shape[1]}
