"""Where the LQ-versus-nonlinear comparison looks, and how it reads its errors.

The directions and radii of the initial states around x̄ (scheme (i)'s directions projected on its reachable
set), and the outcome of one quantity from its errors against the radius: the fitted order, or "exact" at
solver accuracy. Used by :func:`lqempc.compare_lq_nl` (:mod:`lqempc.analysis.compare`).
"""

from __future__ import annotations

import numpy as np

from ..lq.approximation import LQApproximation
from ..lq.riccati.nullspace import recursion_for
from ..model.problem import Scheme

__all__ = ["default_directions", "default_radii", "fit_order", "classify_order", "reachable_directions",
           "OUTCOMES", "ERROR_FLOOR", "ORDER_THRESHOLD", "DIRECTION_BUDGET"]

QUANTITIES = ("x", "u", "lam")
#: the four outcomes of the comparison, per quantity and overall; a quantity may also be "not unique"
OUTCOMES = ("exact", "second order", "not second order", "not computed")
#: scaled errors at or below this are solver accuracy (Ipopt tol 1e-10, Newton–Riccati 1e-9)
ERROR_FLOOR = 1e-9
#: the LQ-KKT residual of a nonlinear solution at or below this is solver accuracy: Ipopt's tol 1e-10 on its
#: scaled NLP leaves residuals up to about 1.5e-9 in the LQ-OCP's scaled rows (the storage tanks' LP)
KKT_FLOOR = 1e-8
#: a fitted slope above this counts as second order
ORDER_THRESHOLD = 1.7


#: directions of the comparison beyond two states: a budget that does not grow with nx
DIRECTION_BUDGET = 16
#: a model whose stages are composed (lqempc.model.evaluation: a real plant's size) gets this many radii and
#: directions by default: 24 nonlinear solves per scheme instead of 128
LARGE_RADII, LARGE_DIRECTIONS = 4, 6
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


def fit_order(radii: np.ndarray, errors: np.ndarray, floor: float = ERROR_FLOOR) -> float:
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


def classify_order(radii: np.ndarray, errors: np.ndarray, floor: float = ERROR_FLOOR) -> tuple[str, float]:
    """One quantity's outcome (:data:`OUTCOMES`) and fitted slope.

    Fewer than two solved radii: ``"not computed"``; no error above the
    floor (solver accuracy): ``"exact"``; one only, at most 100× the floor:
    ``"exact"`` too (the error vanishes below solver accuracy at every
    smaller radius); else the slope decides (``> ORDER_THRESHOLD``).

    Examples
    --------
    >>> import numpy as np
    >>> from lqempc.analysis.directions import classify_order
    >>> r = np.geomspace(1e-1, 1e-3, 5)
    >>> classify_order(r, 2 * r ** 2)[0], classify_order(r, np.full(5, 1e-13))[0]
    ('second order', 'exact')
    >>> classify_order(r, r)[0], classify_order(r, np.full(5, np.nan))[0]
    ('not second order', 'not computed')
    """
    e = np.asarray(errors, float)
    solved = np.isfinite(e)
    if solved.sum() < 2:
        return "not computed", float("nan")
    above = solved & (e > floor)
    if above.sum() == 0 or (above.sum() == 1 and float(e[above].max()) <= 100 * floor):
        return "exact", float("nan")
    slope = fit_order(radii, e, floor)
    if not np.isfinite(slope):
        return "not computed", slope
    return ("second order" if slope > ORDER_THRESHOLD else "not second order"), slope


def _overall(outcomes: dict) -> str:
    """The overall outcome over ``x``, ``u``, ``λ`` and the LQ-KKT error of the nonlinear point; quantities
    that are not unique do not take part (the LQ-KKT error is defined whatever the uniqueness)."""
    vals = [outcomes[k] for k in QUANTITIES + ("kkt",) if k in outcomes and outcomes[k] != "not unique"]
    if "not computed" in vals:
        return "not computed"
    if all(v == "exact" for v in vals):
        return "exact"
    return "not second order" if "not second order" in vals else "second order"


def default_radii(lqa: LQApproximation, n: int = 8) -> np.ndarray:
    """``n`` relative radii from ``r_0`` down by a factor 100, logarithmically spaced.

    ``r_0 = min(0.1, ½ d)`` with ``d`` the scaled distance from ``x̄`` to the
    nearest state bound that is not active there: the initial states stay
    inside the region where the steady state's active set can hold.
    """
    s = lqa.scaled()
    nx = lqa.nx
    act = set(lqa.active_rows().tolist())
    slack = [-s.g_bar[j] for j in range(2 * nx) if j not in act and np.isfinite(s.g_bar[j])]
    r0 = min([0.1] + [0.5 * v for v in slack if v > 0])
    return np.geomspace(r0, r0 / 100, n)


def reachable_directions(lqa: LQApproximation, N: int, D: np.ndarray) -> tuple:
    """Project directions onto the first-order reachable set of scheme (i).

    ``x_N = x̄`` is reachable to first order in ``N`` steps from ``x̄ + r d``
    iff ``D₀ d = 0`` (:class:`lqempc.lq.riccati.RiccatiResult`).  Each direction
    is projected onto that subspace; those that vanish are dropped, the rest
    normalised and deduplicated, and the basis vectors of the subspace added
    with both signs.  Pass the scaled data (:meth:`LQApproximation.scaled`)
    for directions in scaled coordinates.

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
    # the subspace's own basis (both signs) completes the directions, up to their number: a 68-dimensional
    # reachable set (an 82-state column) added 136 directions, and as many failed solves
    cap = max(len(D), min(2 * Z.shape[1], DIRECTION_BUDGET))
    extra = [z * sgn for z in Z.T for sgn in (1, -1)][:cap]
    for d in list(D) + extra:
        p = Z @ (Z.T @ d)
        n = np.linalg.norm(p)
        if n < 1e-8:
            continue
        p = p / n
        if all(np.abs(p - q).max() > 1e-8 for q in kept) and len(kept) < cap:
            kept.append(p)
    moved = sum(1 for d in D if np.linalg.norm(d - Z @ (Z.T @ d)) > 1e-8)
    reason = (f"x_N = x̄ is reachable to first order in N = {N} steps only from a {Z.shape[1]}-dimensional "
              f"subspace of initial states; {moved} of {len(D)} default directions left it and were "
              "projected onto it (or dropped)")
    return (np.array(kept) if kept else np.zeros((0, lqa.nx))), {
        "count": moved, "of": len(D), "reason": reason, "subspace_dim": Z.shape[1]}
