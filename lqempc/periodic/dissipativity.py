r"""Periodic strict dissipativity along an orbit: a P-periodic quadratic storage, or the lifted certificate.

A storage :math:`S_k(x) = -\bar\lambda_k^\top x + \tfrac12 \Delta x^\top P_k \Delta x`
(:math:`\Delta x = x - \bar x_k`, :math:`P_{k+P} = P_k`) rotates stage :math:`k`
of the orbit to

.. math:: \tilde W_k = W_k + \begin{bmatrix} P_k & 0 \\ 0 & 0 \end{bmatrix}
          - \begin{bmatrix} A_k^\top \\ B_k^\top \end{bmatrix} P_{k+1} \begin{bmatrix} A_k & B_k \end{bmatrix},

and :math:`Z_k^\top \tilde W_k Z_k \succ 0` for every :math:`k` (:math:`Z_k` a basis of
the critical subspace of the stage's active rows) is the local,
second-order form of periodic strict dissipativity at the orbit (Zanon,
Grüne & Diehl 2017): the orbit is then a strict local optimum of periodic
operation, and nothing more is certified.  The lifted certificate is the
steady-state test of :func:`lqempc.quadratic_storage` on ``lift_model(prob, P)`` at
the orbit, which certifies the same locally for the ``P``-step system.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..model.problem import EconomicOCP
from ..core.results import Result
from ..model.scaling import variable_scales
from .lift import lift_model
from .lq import PeriodicLQ, linearize_orbit
from .orbit import PeriodicOrbit

__all__ = ["PeriodicCertificate", "periodic_certificate", "periodic_storage", "lifted_certificate",
           "orbit_scaling", "stage_active_rows"]


@dataclass(frozen=True)
class PeriodicCertificate(Result):
    """A certificate of local periodic strict dissipativity at an orbit.

    Attributes
    ----------
    method : str
        ``"periodic storage"`` (the P-periodic quadratic storage SDP) or
        ``"lifted storage"`` (:func:`lqempc.quadratic_storage` on the lift).
    holds : bool or None
        ``margin > 0``; ``None`` when the test does not apply (an active row
        without strict complementarity) or its SDP failed.
    margin : float
        Smallest eigenvalue of the rotated stage Hessians on their critical
        subspaces, units-free (each variable over its range, relative to the
        largest curvature), at most 1.
    storage : ndarray or None
        ``P_k`` (``(P, nx, nx)``, model units) or the lifted storage (``(nx, nx)``).
    active : tuple of tuple
        The active rows of ``g`` at each stage (empty for none).
    status : str
    detail : str
        One sentence: what was certified, and that it is local.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> cert = lq.periodic_certificate(prob, lq.solve_periodic_orbit(prob, 2))
    >>> cert.method, cert.holds
    ('periodic storage', True)
    """

    method: str
    holds: Optional[bool]
    margin: float
    storage: Optional[np.ndarray]
    active: tuple
    status: str
    detail: str
    data: dict = field(default_factory=dict)


def orbit_scaling(prob: EconomicOCP, plq: PeriodicLQ) -> tuple[np.ndarray, np.ndarray, float]:
    """``(z scales, row scales, cost scale)`` of an orbit, as :func:`lqempc.model.scaling.scaling_of` at a steady state."""
    lb, ub = np.concatenate([prob.x_lb, prob.u_lb]), np.concatenate([prob.x_ub, prob.u_ub])
    blo, bhi = prob._box
    z = np.abs(np.hstack([plq.x, plq.u])).max(axis=0)
    sz, _ = variable_scales(lb, ub, blo, bhi, z)
    G = np.concatenate([plq.C, plq.D], axis=2)
    rows = np.max(np.abs(G) * sz[None, None, :], axis=(0, 2))
    rows = np.where(rows > 0, rows, 1.0)
    c = float(np.max(np.abs(plq.w) * sz, initial=0.0))
    if not c > 0:
        c = float(np.max(np.abs(plq.W) * np.outer(sz, sz), initial=0.0))
    return sz, rows, c if c > 0 and np.isfinite(c) else 1.0


def stage_active_rows(plq: PeriodicLQ, rows: np.ndarray, c: float) -> tuple[list, list]:
    """Active rows per stage (scaled ``g̃ >= -1e-6``, or ``>= -1e-4`` with ``μ̃ >= 1e-8``), and those of them
    whose scaled multiplier exceeds ``1e-3`` (strongly active, as at a steady state)."""
    fin = np.isfinite(plq.g)
    gs = np.where(fin, plq.g, -np.inf) / rows
    ms = plq.mu * rows / c
    act = fin & ((gs >= -1e-6) | ((gs >= -1e-4) & (ms >= 1e-8)))
    return [np.nonzero(a)[0] for a in act], [np.nonzero(a & (m > 1e-3))[0] for a, m in zip(act, ms)]


def _critical_subspaces(A, B, G: list) -> list:
    """Bases ``Z_k`` of the periodic critical subspaces: ``G_k Δz = 0``, ``Δx ∈ X_k``, successor in ``X_{k+1}``."""
    from scipy.linalg import null_space, orth

    P, nx, nu = A.shape[0], A.shape[1], B.shape[2]
    nz = nx + nu
    Xs = [np.eye(nx) for _ in range(P)]
    for _ in range(P * nx + 1):
        Z, changed = [], False
        for k in range(P):
            perp = lambda X: null_space(X.T, rcond=1e-10) if X.shape[1] < nx else np.zeros((nx, 0))
            Xp, Xn = perp(Xs[k]), perp(Xs[(k + 1) % P])
            M = np.vstack([G[k], np.hstack([Xp.T, np.zeros((Xp.shape[1], nu))]), Xn.T @ np.hstack([A[k], B[k]])])
            Z.append(null_space(M, rcond=1e-10) if M.size else np.eye(nz))
        for k in range(P):
            Xk = orth(Z[k][:nx], rcond=1e-10) if Z[k].size else np.zeros((nx, 0))
            if Xk.shape[1] != Xs[k].shape[1]:
                Xs[k], changed = Xk, True
        if not changed:
            return Z
    return Z


def periodic_storage(plq: PeriodicLQ, sz: np.ndarray, rows: np.ndarray, c: float, active: list,
                     p_bound: float = 1e4) -> tuple:
    """The SDP ``max t`` s.t. ``Z_kᵀ W̃_k(P_k, P_{k+1}) Z_k ⪰ t I``, ``|P_k| <= p_bound``, ``t <= 1``, in scaled
    units; returns ``(P_k in model units or None, margin, status)``."""
    import cvxpy as cp

    Pn, nx = plq.period, plq.nx
    sx, su = sz[:nx], sz[nx:]
    A = plq.A * sx[None, None, :] / sx[None, :, None]
    B = plq.B * su[None, None, :] / sx[None, :, None]
    W = plq.W * np.outer(sz, sz)[None] / c
    kappa = max(float(np.linalg.norm(Wk, 2)) for Wk in W) or 1.0
    W = W / kappa
    G = [np.hstack([plq.C[k], plq.D[k]])[active[k]] * sz[None, :] for k in range(Pn)]
    Z = _critical_subspaces(A, B, G)
    Ps = [cp.Variable((nx, nx), symmetric=True) for _ in range(Pn)]
    t = cp.Variable()
    cons = [t <= 1.0]
    for k in range(Pn):
        if Z[k].shape[1] == 0:
            continue
        AB = np.hstack([A[k], B[k]])
        E = np.eye(nx, nx + plq.nu)
        Wt = Z[k].T @ (W[k] + E.T @ Ps[k] @ E - AB.T @ Ps[(k + 1) % Pn] @ AB) @ Z[k]
        cons.append(0.5 * (Wt + Wt.T) >> t * np.eye(Z[k].shape[1]))
    cons += [Pk << p_bound * np.eye(nx) for Pk in Ps] + [Pk >> -p_bound * np.eye(nx) for Pk in Ps]
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        with warnings.catch_warnings():  # "solution may be inaccurate": the status says so, and the margin is recomputed
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return None, float("nan"), f"solver error: {exc}"
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or any(Pk.value is None for Pk in Ps):
        return None, float("nan"), str(prob.status)
    Pv = [0.5 * (Pk.value + Pk.value.T) for Pk in Ps]
    margins = []
    for k in range(Pn):
        if Z[k].shape[1]:
            AB = np.hstack([A[k], B[k]])
            E = np.eye(nx, nx + plq.nu)
            Wt = Z[k].T @ (W[k] + E.T @ Pv[k] @ E - AB.T @ Pv[(k + 1) % Pn] @ AB) @ Z[k]
            margins.append(float(np.linalg.eigvalsh(0.5 * (Wt + Wt.T)).min()))
    margin = min(min(margins), 1.0) if margins else float("inf")  # t <= 1 normalises: 1 reads "at least 1"
    return np.array([c * kappa * Pk / np.outer(sx, sx) for Pk in Pv]), margin, str(prob.status)


def lifted_certificate(prob: EconomicOCP, orbit: PeriodicOrbit) -> PeriodicCertificate:
    """The steady-state storage test (:func:`lqempc.storage_for`) on ``lift_model(prob, P)`` at the orbit."""
    from ..lq.dissipativity import storage_for
    from ..lq.approximation import linearize
    from .lift import lifted_steady_state

    lifted = lift_model(prob, orbit.period)
    lqa = linearize(lifted, lifted_steady_state(prob, lifted, orbit, 0))
    act = lqa.active_rows()
    names = lifted.g_names()
    if act.size and not lqa.strictly_complementary(act):
        return PeriodicCertificate("lifted storage", None, float("nan"), None, (tuple(act.tolist()),), "not applicable",
                                   "an active row of the lifted model has no strictly positive multiplier: the "
                                   "quadratic test does not apply; inconclusive.", {"active_names": [names[i] for i in act]})
    st = storage_for(lqa, psd=False, active=act if act.size else None)
    holds = bool(st.margin > 1e-9) if st.success else None
    return PeriodicCertificate("lifted storage", holds, float(st.margin), st.P, (tuple(act.tolist()),), st.status,
                               _detail("lifted storage", holds, st.margin, orbit.period),
                               {"active_names": [names[i] for i in act]})


def _detail(method: str, holds, margin: float, P: int) -> str:
    what = ("a P-periodic quadratic storage −λ̄_kᵀx + ½Δxᵀ P_k Δx" if method == "periodic storage"
            else f"a quadratic storage of the {P}-step (lifted) model")
    if holds is None:
        return f"{what}: the SDP did not solve; inconclusive."
    if holds:
        return (f"{what} makes every rotated stage Hessian positive definite on its critical subspace (margin "
                f"{margin:.3g}, scaled): locally strictly dissipative at the orbit, so the orbit is a strict local "
                "optimum of periodic operation; this is local only and does not exclude a cheaper solution elsewhere.")
    return (f"no {what.split(' ', 1)[1]} makes the rotated stage Hessians positive definite (best margin "
            f"{margin:.3g}, scaled): not strictly dissipative at the orbit, even locally.")


def periodic_certificate(prob: EconomicOCP, orbit: PeriodicOrbit, *, method: str = "auto") -> PeriodicCertificate:
    """Local periodic strict dissipativity at ``orbit``: the P-periodic storage, or the lifted certificate.

    Parameters
    ----------
    prob : EconomicOCP
    orbit : PeriodicOrbit
    method : {"auto", "periodic", "lifted"}
        ``"auto"``: the periodic storage, and the lifted certificate where its SDP fails.

    Returns
    -------
    PeriodicCertificate
        Its ``method`` says which was used.

    Examples
    --------
    The period-2 orbit of a scalar plant holds both inputs on their bounds;
    what is left of each stage is ``Δx``, with ``W̃_k = 2 + P_k - P_{k+1}/4``:

    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> orb = lq.solve_periodic_orbit(prob, 2)
    >>> [(c.method, c.holds) for c in (lq.periodic_certificate(prob, orb),
    ...                                 lq.periodic_certificate(prob, orb, method="lifted"))]
    [('periodic storage', True), ('lifted storage', True)]
    """
    from ..exceptions import ModelError

    if method not in ("auto", "periodic", "lifted"):
        raise ModelError(f"unknown method {method!r}: expected 'auto', 'periodic' or 'lifted'")
    if method == "lifted":
        return lifted_certificate(prob, orbit)
    plq = linearize_orbit(prob, orbit)
    sz, rows, c = orbit_scaling(prob, plq)
    active, strong = stage_active_rows(plq, rows, c)
    act = tuple(tuple(a.tolist()) for a in active)
    names = prob.g_names()
    weak = [[names[i] for i in a if i not in b] for a, b in zip(active, strong)]
    data = {"active_names": [[names[i] for i in a] for a in active], "weakly_active": weak}
    Ps, margin, status = periodic_storage(plq, sz, rows, c, strong)
    if Ps is None and method == "auto":
        return lifted_certificate(prob, orbit)
    holds = None if Ps is None else bool(margin > 1e-9)
    detail = _detail("periodic storage", holds, margin, orbit.period)
    if any(weak):
        # the subspace of the strongly active rows contains the critical cone: positive definite there is
        # sufficient, not necessary
        detail += (" Weakly active rows (multiplier ≈ 0: " + ", ".join(sorted({n for w in weak for n in w}))
                   + ") were left out of the subspace, which contains the critical cone: the test is sufficient only.")
        if holds is False:
            holds, detail = None, detail.replace("not strictly dissipative at the orbit, even locally",
                                                 "inconclusive (the test is sufficient only)")
    return PeriodicCertificate("periodic storage", holds, margin, Ps, act, status, detail, data)
