"""LQ versus nonlinear primal-dual solutions: the numerical test of Assumption 3(iii).

Initial states, radii and errors are measured in the units-free coordinates of
:mod:`lqempc.model.scaling` (each state over its range, multipliers over the cost
scale), so the fitted orders and the verdict do not depend on the model's
units.  Four outcomes are kept apart: ``"exact"`` (every error at solver
accuracy: the LQ-OCP is the model there), ``"second order"``, ``"not second
order"`` and ``"not computed"`` (too few solves succeeded).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

from .._compat import keyword_only, warn_renamed
from ..lq.dissipativity import storage_for
from ..exceptions import ModelError, SolverError
from ..lq.approximation import LQApproximation, linearize
from ..ocp.solver import ocp_solver
from ..options import OCPOptions
from ..model.problem import EconomicOCP, Scheme, as_scheme, check_horizon
from ..lq.qp.solver import lq_solver
from ..core.results import Result
from ..lq.riccati import recursion_for, riccati_solution
from ..status import Status
from ..steady.sop import SteadyState, default_steady_state
from ..core.systems import unobservable_subspace
from ..lq.uniqueness import lq_kkt_error, lq_uniqueness
from .directions import (AXES_CAP, DIRECTION_BUDGET, ERROR_FLOOR, KKT_FLOOR, LARGE_DIRECTIONS, LARGE_RADII,  # noqa: F401
                         ORDER_THRESHOLD, OUTCOMES, QUANTITIES, _overall, classify_order, default_directions,
                         default_radii, fit_order, reachable_directions)

__all__ = ["LQComparison", "compare_lq_nl", "default_directions", "fit_order", "reachable_directions",
           "classify_order", "OUTCOMES", "ERROR_FLOOR", "ORDER_THRESHOLD"]



@dataclass(frozen=True)
class LQComparison(Result):
    """Errors between LQ and nonlinear solutions at ``x̂ = x̄ + r S_x d``.

    Attributes
    ----------
    radii : ndarray
        The radii ``r`` (decreasing), relative: ``S_x`` holds the states'
        scales (:mod:`lqempc.model.scaling`), ``d`` is a unit vector.
    errors : dict
        ``x``, ``u``, ``lam`` (and ``mu``) → array over radii of the worst (over
        directions that both problems solved) max-norm error over the whole
        trajectory, in the model's units; NaN where no direction was solved;
        ``kkt``: the largest scaled KKT residual of the nonlinear solution in
        the LQ-OCP (:func:`lqempc.lq.uniqueness.lq_kkt_error`), zero iff it
        solves the LQ-OCP, whether or not that solution is unique.
    scaled_errors : dict
        The same in the units-free coordinates of :mod:`lqempc.model.scaling`
        (states and inputs over their ranges, multipliers over the cost
        scale): the outcomes and orders are decided on these.
    order : dict
        Fitted log-log slope of each scaled error against ``r`` (NaN where
        the errors are at solver accuracy or too few radii were solved).
    outcomes : dict
        Per quantity (``x``, ``u``, ``lam``, ``mu``, ``kkt``) one of
        :data:`OUTCOMES`, or ``"not unique"`` where the differences are the
        LQ-OCP's own non-uniqueness (another optimal point or multiplier, see
        :mod:`lqempc.lq.uniqueness`), not approximation errors.
    outcome : str
        Overall, over ``x``, ``u``, ``λ`` and ``kkt`` that are unique:
        ``"not computed"`` if any is, ``"exact"`` if all are, ``"not second
        order"`` if any is, else ``"second order"``; :meth:`describe` adds
        what is not unique.
    unique : bool
        No quantity is ``"not unique"``.
    solves : int
        Nonlinear OCP solves made (at most two per radius and direction).
    scheme : Scheme
    N : int
    directions : ndarray
        Unit directions ``d`` used (rows, scaled coordinates).
    failures : list of dict
        ``{radius, direction, problem, status}`` for every failed solve.
    samples : list of dict
        One entry per (radius, direction) with the per-quantity errors and
        whether the active set differs from the one nearest to ``x̄``.
    excluded : dict
        Scheme (i): how many of the default directions were left out because
        ``x_N = x̄`` is not reachable from them to first order, and why.
    active_set_changed : list of float
        Radii at which some nonlinear solution has another active set than
        the one at the smallest radius in the same direction: they are left
        out of the fit.
    unobservable_basis : ndarray, shape (nx, m)
        Scheme (i): the unobservable subspace of ``(Aᵀ, Bᵀ)``; ``errors["lam"]``
        is then measured modulo it (``errors["lam_raw"]`` without).

    Examples
    --------
    >>> import lqempc as lq
    >>> c = lq.compare_lq_nl(lq.models.cstr(), 10, "iii")
    >>> c.radii.shape, sorted(c.errors), c.outcome
    ((8,), ['kkt', 'lam', 'mu', 'u', 'x'], 'second order')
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
    outcomes: dict = field(default_factory=dict)
    outcome: str = "not computed"
    active_set_changed: list = field(default_factory=list)
    scaled_errors: dict = field(default_factory=dict)
    unique: bool = True
    solves: int = 0

    _exclude = ("samples", "unobservable_basis")

    def describe(self) -> str:
        """The outcome with what is not unique: ``"exact (solution not unique)"``."""
        what = [w for w, keys in (("solution", ("x", "u")), ("multipliers", ("lam", "mu")))
                if any(self.outcomes.get(k) == "not unique" for k in keys)]
        return self.outcome + (f" ({' and '.join(what)} not unique)" if what else "")

    def to_dataframe(self):
        """One row per (radius, direction) as a pandas ``DataFrame`` (:func:`lqempc.interop.frames.to_dataframe`)."""
        from ..core.frames import comparison_frame, pandas

        return comparison_frame(pandas(), self)

    @property
    def max_error(self) -> float:
        """Largest scaled error of ``x``, ``u``, ``λ`` and the LQ-KKT residual over the solved radii (NaN if
        none); quantities that are not unique are left out."""
        e = self.scaled_errors or self.errors
        vals = [float(np.nanmax(e[k])) for k in QUANTITIES + ("kkt",) if k in e and np.isfinite(e[k]).any()
                and self.outcomes.get(k) != "not unique"]
        return max(vals) if vals else float("nan")


def _active_pattern(sol, lqs: LQApproximation, c: float, rows: np.ndarray) -> np.ndarray:
    """Rows of ``g`` with a scaled multiplier above 1e-6, stage by stage (strongly active)."""
    return (sol.mu * rows[None, :] / c) > 1e-6


def _lq_method(method: Optional[str], solver) -> str:
    if solver is not None:
        warn_renamed("compare_lq_nl(solver='<name>')", "method='<name>'", stacklevel=4)
        method = solver
    method = "auto" if method is None else method
    if method not in ("auto", "clarabel", "osqp"):
        raise ModelError(f"unknown method {method!r}: expected 'auto', 'clarabel' or 'osqp'")
    return method


class _LQSolutions:
    """The LQ side, the first that applies: the exact Riccati solution (no inequality active), the
    exact active-set solution from the steady state's active rows (:mod:`lqempc.lq.active_set`), and the
    convexified QP (built on first need; where it cannot be built, its reason is the failure)."""

    def __init__(self, lqa: LQApproximation, N: int, s: Scheme, method: str):
        self.lqa, self.N, self.s, self.method = lqa, N, s, method
        auto = method == "auto"
        self.fast = auto and recursion_for(lqa, N, s).strictly_convex
        self.rows = lqa.active_rows()
        self.face = auto and self.rows.size > 0
        self._qp, self._qp_error = None, None
        if not (self.fast or self.face):
            self.qp()  # NotConvexError now: the comparison is not defined for this scheme and N

    def qp(self):
        if self._qp is None and self._qp_error is None:
            try:
                self._qp = lq_solver(self.lqa, self.N, self.s,
                                     method="clarabel" if self.method == "auto" else self.method)
            except SolverError as exc:
                if not (self.fast or self.face):
                    raise
                self._qp_error = exc
        return self._qp

    def solve(self, x0: np.ndarray):
        from ..lq.active_set import active_set_solution

        last = None
        if self.fast:
            try:
                last = riccati_solution(self.lqa, x0, self.N, self.s)
                if last.success:
                    return last
            except (SolverError, np.linalg.LinAlgError):
                pass
        if self.face or (last is not None and last.status is Status.DECLINED):
            last = active_set_solution(self.lqa, x0, self.N, self.s)
            if last.success:
                return last
        qp = self.qp()
        if qp is None:
            return replace(last, message=f"{last.message}; and no QP: {self._qp_error}")
        return qp.solve(x0)


@keyword_only("steady_state")
def compare_lq_nl(prob: EconomicOCP, N: int, scheme, *, steady_state: Optional[SteadyState] = None,
                  radii: Optional[Sequence[float]] = None, directions: Optional[np.ndarray] = None,
                  method: Optional[str] = None, lqa: Optional[LQApproximation] = None,
                  solver: Optional[str] = None) -> LQComparison:
    r"""Compare LQ-OCP and nonlinear OCP solutions for shrinking ``|x̂ - x̄|``.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
    scheme : Scheme or str
    steady_state : SteadyState, optional
    radii : sequence of float, optional
        Relative radii (``x̂ = x̄ + r S_x d``, ``S_x`` the states' scales);
        default :func:`default_radii`: 8 radii from ``min(0.1, half the
        scaled distance to the nearest inactive state bound)`` down by 100.
    directions : array_like, optional
        Rows are directions in scaled coordinates (normalised here); default
        :func:`default_directions`.
    method : {"auto", "clarabel", "osqp"}
        Solver of the LQ-OCP.  ``"auto"`` (default): the exact Riccati
        solution wherever it certifies that no inequality is active
        (:func:`lqempc.riccati_solution`), Clarabel on the convexified QP
        (rotation, augmented Lagrangian or critical cone) elsewhere.

    Returns
    -------
    LQComparison

    Raises
    ------
    NotConvexError
        When the LQ-OCP of this scheme and ``N`` is not convex and no
        critical-cone reformulation applies: the comparison is not defined.

    Notes
    -----
    Assumption 3(iii) of the paper asks

    .. math:: \| \xi_{LQ}(\hat x) - \xi(\hat x) \| = O(\| \hat x - \bar x \|^2),
              \qquad \xi \in \{x, u, \lambda, \mu\};

    the fitted slope ``order`` estimates the exponent.  Initial states that
    leave the state bounds are skipped; initial states for which either
    problem fails (scheme (i) from states that cannot reach :math:`\bar x`)
    are listed in ``failures`` and left out of the errors, and so are radii at
    which the active set changes along a direction.  The LQ-OCP is solved
    first: where it fails, the nonlinear OCP is not solved (there would be
    nothing to compare), and the failure lists the LQ-OCP's status.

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
    method = _lq_method(method, solver)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    lqa = lqa if lqa is not None else linearize(prob, ss)
    lqs, sc = lqa.scaled(), lqa.scaling
    large = prob.evaluation == "compose"  # each solve costs a real plant's OCP: fewer of them
    radii = np.asarray(radii if radii is not None else default_radii(lqa, LARGE_RADII if large else 8), float)
    D = np.asarray(directions if directions is not None else
                   default_directions(prob.nx, LARGE_DIRECTIONS if large else DIRECTION_BUDGET), float)
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    excluded, V, Vs = {}, None, None
    if s is Scheme.TERMINAL_EQUALITY:
        D, excluded = reachable_directions(lqs, N, D)
        V, Vs = unobservable_subspace(lqa.A, lqa.B), unobservable_subspace(lqs.A, lqs.B)
    lq_side = _LQSolutions(lqa, N, s, method)
    nl = ocp_solver(prob, N, s, steady_state=ss, options=OCPOptions(storage=storage_for(lqa, psd=True)))
    proj = np.eye(prob.nx) - Vs @ Vs.T if Vs is not None and Vs.shape[1] else None
    proj_raw = np.eye(prob.nx) - V @ V.T if V is not None and V.shape[1] else None
    run = _Sweep(prob, ss, lqa, sc, nl, lq_side, s, proj, proj_raw)
    for j, d in enumerate(D):
        run.direction(j, d, radii)
    return run.result(radii, N, D, excluded, V)


class _Sweep:
    """The samples of one comparison: solves along each direction, scaled errors, active sets."""

    def __init__(self, prob, ss, lqa, sc, nl, lq_side, s, proj, proj_raw):
        self.prob, self.ss, self.lqa, self.sc, self.nl, self.lq, self.s = prob, ss, lqa, sc, nl, lq_side, s
        self.proj, self.proj_raw = proj, proj_raw
        self.keys = QUANTITIES + ("mu", "kkt") + (("lam_raw",) if proj is not None else ())
        self.failures, self.samples = [], []
        self.lq_dead = 0  # directions whose LQ-OCP failed at their smallest radius
        self.solves = 0  # nonlinear OCP solves made

    def direction(self, j: int, d: np.ndarray, radii: np.ndarray) -> None:
        """Along ``d`` from the smallest radius up, each nonlinear solve warm-started from the previous
        one; the first from the steady state, an excellent guess that close to x̄ (Newton–Riccati converges
        there where from the largest radius it could not: an 82-state column)."""
        prob, ss, sc = self.prob, self.ss, self.sc
        prev, rows, first = None, [], True
        for i, r in sorted(enumerate(radii), key=lambda ir: ir[1]):
            x0 = ss.x + r * sc.x * d
            if np.any(x0 < prob.x_lb) or np.any(x0 > prob.x_ub):
                continue
            if self.lq_dead >= 2:  # the LQ-OCP failed nearest to x̄ along two directions: it is structural
                self._failed(i, j, r, d, "lq", None, "not tried: the LQ-OCP failed at the smallest radius of "
                             "two directions")
                continue
            b = self.lq.solve(x0)
            if not b.success:  # nothing to compare: the nonlinear OCP is not solved here
                self._failed(i, j, r, d, "lq", b, "; the nonlinear OCP was not solved (nothing to compare)")
                if first:
                    self.lq_dead += 1
                    first = False
                    if self.lq_dead >= 2:
                        continue
                continue
            first = False
            # not in scheme (i): its x_N = x̄ is rank-deficient wherever (A, B) has uncontrollable
            # modes, and a failing warm-started SQP there spends seconds in qrqp before Ipopt takes over
            a = self.nl.solve(x0, warm_start=prev if self.s is not Scheme.TERMINAL_EQUALITY else None)
            self.solves += 1
            if not a.success and prev is not None:
                a = self.nl.solve(x0)
                self.solves += 1
            prev = a if a.success else None
            if a.success:
                rows.append((i, r, d, a, b))
            else:
                self._failed(i, j, r, d, "nonlinear", a, "")
        self._record(j, rows)

    def _failed(self, i: int, j: int, r: float, d: np.ndarray, name: str, sol, note: str) -> None:
        self.failures.append({"radius": float(r), "direction": d.tolist(), "problem": name,
                              "status": str(sol.status) if sol is not None else "not tried",
                              "message": (sol.message if sol is not None else "") + note, "order": (i, j)})

    def _record(self, j: int, rows: list) -> None:
        if not rows:
            return
        sc, lqa = self.sc, self.lqa
        ref = _active_pattern(min(rows, key=lambda row: row[1])[3], lqa, sc.cost, sc.rows)  # nearest to x̄
        for i, r, d, a, b in rows:
            e = _errors(a, b, np.ones(lqa.nx), np.ones(lqa.nu), np.ones(sc.rows.size), 1.0, self.proj_raw)
            es = _errors(a, b, sc.x, sc.u, sc.rows, sc.cost, self.proj)
            e["kkt"] = es["kkt"] = lq_kkt_error(lqa, a, self.s, self.ss.x + r * sc.x * d, prob=self.prob)
            # a sample whose nonlinear point solves the LQ-OCP (kkt at solver accuracy) has no approximation
            # error to protect from a kink, whatever its multipliers (an LP's are not unique)
            changed = bool(np.any(_active_pattern(a, lqa, sc.cost, sc.rows) != ref)) and es["kkt"] > KKT_FLOOR
            self.samples.append({"radius": float(r), "direction": d.tolist(), "order": (i, j),
                                 "active_set_changed": changed, "solvers": [a.solver, b.solver],
                                 "unique_primal": True if self.lq.fast else None, "unique_dual": None, "_lq": b,
                                 **{k: float(v) for k, v in e.items()},
                                 **{f"scaled_{k}": float(v) for k, v in es.items()}})

    def _decide_uniqueness(self, changed) -> None:
        """The exact uniqueness test (:func:`lqempc.lq.uniqueness.lq_uniqueness`) of every compared sample
        whose LQ solution is not known to be unique; run only where some error is large."""
        for row in self.samples:
            if row["radius"] in changed or None not in (row["unique_primal"], row["unique_dual"]):
                continue
            u = lq_uniqueness(self.lqa, row["_lq"], self.s)
            row["unique_primal"] = u.primal if row["unique_primal"] is None else row["unique_primal"]
            row["unique_dual"] = u.dual

    def result(self, radii, N, D, excluded, V) -> LQComparison:
        changed = sorted({row["radius"] for row in self.samples if row["active_set_changed"]}, reverse=True)
        errors = _worst(self.samples, self.keys, radii, "", changed)
        scaled = _worst(self.samples, self.keys, radii, "scaled_", changed)
        for rows in (self.failures, self.samples):  # radius by radius
            rows.sort(key=lambda row: row.pop("order"))
        outcomes, order = {}, {}
        for k in self.keys:
            outcomes[k], order[k] = classify_order(radii, scaled[k], KKT_FLOOR if k == "kkt" else ERROR_FLOOR)
        kkt_exact = outcomes["kkt"] == "exact"
        for k in _UNIQUE_FLAG:
            if k not in outcomes or outcomes[k] == "exact":
                continue
            if kkt_exact:  # the nonlinear point solves the LQ-OCP: the difference is another solution
                outcomes[k], order[k] = "not unique", float("nan")
                continue
            if outcomes[k] == "second order":
                continue  # the errors of every sample, the non-unique ones included, are small
            self._decide_uniqueness(changed)
            errors[k] = _worst(self.samples, (k,), radii, "", changed, unique_only=True)[k]
            scaled[k] = _worst(self.samples, (k,), radii, "scaled_", changed, unique_only=True)[k]
            if _some_not_unique(self.samples, k, changed):
                outcomes[k], order[k] = classify_order(radii, scaled[k])
                if not np.isfinite(scaled[k]).any():
                    outcomes[k] = "not unique"
        for row in self.samples:
            row.pop("_lq")
        order = {k: v if np.isfinite(v) else fit_order(radii, scaled[k], KKT_FLOOR if k == "kkt" else ERROR_FLOOR)
                 for k, v in order.items()}
        order = {k: float("nan") if outcomes[k] == "not unique" else v for k, v in order.items()}
        unique = "not unique" not in outcomes.values()
        return LQComparison(radii=radii, errors=errors, order=order, scheme=self.s, N=N, directions=D,
                            failures=self.failures, samples=self.samples, excluded=excluded,
                            unobservable_basis=V, outcomes=outcomes, outcome=_overall(outcomes),
                            active_set_changed=changed, scaled_errors=scaled, unique=unique, solves=self.solves)


#: the uniqueness flag of each compared quantity's samples
_UNIQUE_FLAG = {"x": "unique_primal", "u": "unique_primal", "lam": "unique_dual", "mu": "unique_dual",
                "lam_raw": "unique_dual"}


def _some_not_unique(samples: list, k: str, changed) -> bool:
    """Some compared sample's LQ solution is not unique in ``k`` (primal or multipliers; None, not
    decided, counts as unique)."""
    return any(row[_UNIQUE_FLAG[k]] is False for row in samples if row["radius"] not in changed)


def _errors(a, b, sx, su, rows, c, proj) -> dict:
    """Largest differences of one nonlinear/LQ pair, in the scales given (λ projected when ``proj``)."""
    dlam = (a.lam - b.lam) * sx / c
    e = {"x": np.abs((a.x - b.x) / sx).max(), "u": np.abs((a.u - b.u) / su).max(), "lam": np.abs(dlam).max(),
         "mu": np.abs((a.mu - b.mu) * rows / c).max()}
    if proj is not None:
        e["lam_raw"] = e["lam"]
        e["lam"] = np.abs(dlam @ proj.T).max()
    return e

def _worst(samples: list, keys: tuple, radii, prefix: str, changed, unique_only: bool = False) -> dict:
    """Per radius, the worst error of each quantity over the samples whose active set did not change and,
    with ``unique_only``, whose LQ solution is unique in that quantity (primal for ``x``, ``u``;
    multipliers for ``λ``, ``μ``)."""
    errors = {k: np.full(radii.size, np.nan) for k in keys}
    radius_index = {float(r): i for i, r in enumerate(radii)}
    for row in samples:
        if row["radius"] in changed:
            continue
        i = radius_index[row["radius"]]
        for k in keys:
            if unique_only and row.get(_UNIQUE_FLAG.get(k, ""), True) is False:
                continue
            v = row[prefix + k]
            errors[k][i] = v if np.isnan(errors[k][i]) else max(errors[k][i], v)
    return errors
