"""Local strict dissipativity via a quadratic storage function (an SDP).

A symmetric ``P`` rotates the LQ stage cost by the storage ``½ΔxᵀPΔx``:

.. math::

    \\tilde W(P) = W + \\begin{bmatrix} P - AᵀPA & -AᵀPB \\\\ -BᵀPA & -BᵀPB \\end{bmatrix}.

``W̃(P) ≻ 0`` is the quadratic (local) form of the strict dissipation
inequality, the paper's eq. (4b), with storage ``λ̄ᵀx + ½ΔxᵀPΔx`` (Zanon, Gros & Diehl
2016); with ``P ⪰ 0`` as well, the rotated LQ-OCP is a convex QP.

Local strict dissipativity needs only a symmetric ``P`` (every quadratic is
bounded on a bounded ``X``).  When constraints are active at the optimal
steady state with strict complementarity, the dissipation inequality needs
to hold only on the critical cone ``{Δz : C_act Δx + D_act Δu = 0}``: the
LMI is then restricted to that subspace.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .approximation import LQApproximation
from ..core.results import Result

__all__ = ["QuadraticStorage", "rotation_hessian", "quadratic_storage", "storage_for", "critical_cone_basis"]


@dataclass(frozen=True)
class QuadraticStorage(Result):
    """Result of the storage SDP.

    Attributes
    ----------
    P : ndarray or None
        Storage matrix (``None`` when the SDP failed).
    margin : float
        Smallest eigenvalue of ``W̃(P)`` (recomputed with numpy, not the
        solver's own value); ``> 0`` certifies local strict dissipativity.
        The search is normalised by ``t <= 1``: values of 1 and more only say
        "at least 1", and the SDP and the Riccati test may differ there.
    terminal_margin : float
        Smallest eigenvalue of ``P`` (terminal Hessian of the rotated QP).
    success : bool
        The SDP solver reported an optimal solution.
    status, solver : str
    active_rows : tuple of int
        Rows of ``g`` whose critical cone the LMI was restricted to (empty:
        all of ``R^{nx+nu}``); ``margin`` is then the smallest eigenvalue of
        ``W̃(P)`` on that cone.
    psd : bool
        ``P ⪰ 0`` was required.
    max_margin : float
        The largest margin found (equal to ``margin`` unless a central storage
        was asked for, :func:`quadratic_storage`).
    scaled : bool
        ``margin`` and ``terminal_margin`` are in the units-free coordinates
        of :mod:`lqempc.model.scaling` (each variable over its range) and relative
        to the largest curvature ``‖W̃‖₂`` there, so they do not change with
        the units of the model or the cost, and the margin is at most 1;
        ``P`` is always in the model's own units.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> st = lq.quadratic_storage(lq.linearize(prob, lq.solve_steady_state(prob)))
    >>> st.strictly_dissipative, st.convexifies, st.psd
    (True, True, True)
    """

    P: "np.ndarray | None"
    margin: float
    terminal_margin: float
    success: bool
    status: str
    solver: str = "CLARABEL"
    active_rows: tuple = ()
    psd: bool = True
    scaled: bool = False
    max_margin: float = float("nan")

    @property
    def strictly_dissipative(self) -> bool:
        return bool(self.success and self.margin > 0)

    @property
    def convexifies(self) -> bool:
        """``W̃(P) ⪰ 0`` and ``P ⪰ 0`` (up to 1e-9): the rotated LQ-OCP is convex."""
        return bool(self.success and self.margin > -1e-9 and self.terminal_margin > -1e-9)


def rotation_hessian(lqa: LQApproximation, P: np.ndarray) -> np.ndarray:
    """``W̃(P)``, the stage Hessian after rotation by ``½ΔxᵀPΔx``."""
    A, B = lqa.A, lqa.B
    M = np.block([[P - A.T @ P @ A, -A.T @ P @ B], [-B.T @ P @ A, -B.T @ P @ B]])
    W = lqa.W + M
    return 0.5 * (W + W.T)


def critical_cone_basis(lqa: LQApproximation, active) -> np.ndarray:
    r"""Orthonormal basis (columns) of the critical subspace of the active rows (all of ``R^{nz}`` if none).

    Notes
    -----
    With the active set fixed, every stage of a trajectory near the steady
    state satisfies :math:`G\Delta z_k = 0` (:math:`G = [C\;D]_{act}`), and so
    does the next one: a pair :math:`\Delta z` whose successor
    :math:`\Delta x^+ = A\Delta x + B\Delta u` admits no feasible next stage
    never occurs, and the dissipation inequality need not hold for it.  The
    subspace is therefore the fixed point of

    .. math:: \mathcal Z_i = \{\Delta z : G\Delta z = 0,\; \Delta x \in \mathcal X_i,\;
              A\Delta x + B\Delta u \in \mathcal X_i\}, \qquad
              \mathcal X_{i+1} = \Pi_x \mathcal Z_i, \quad \mathcal X_0 = \mathbb R^{n_x},

    reached in at most :math:`n_x` steps: for active input bounds only it is
    :math:`\ker G` itself; an active state bound adds that the successor stays
    on it.  Imposing the LMI on :math:`\ker G` alone would also ask for pairs
    that leave the active face, a stronger (and, for state rows, unbounded)
    requirement.
    """
    from scipy.linalg import null_space, orth

    nx, nz = lqa.nx, lqa.nx + lqa.nu
    rows = np.asarray(list(active), int)
    if rows.size == 0:
        return np.eye(nz)
    G = np.hstack([lqa.C, lqa.D])[rows]
    AB = np.hstack([lqa.A, lqa.B])
    X = np.eye(nx)
    for _ in range(nx + 1):
        Xp = null_space(X.T, rcond=1e-10) if X.shape[1] < nx else np.zeros((nx, 0))
        M = np.vstack([G, Xp.T @ AB, np.hstack([Xp.T, np.zeros((Xp.shape[1], nz - nx))])])
        Z = null_space(M, rcond=1e-10)
        Xn = orth(Z[:nx], rcond=1e-10) if Z.size else np.zeros((nx, 0))
        if Xn.shape[1] == X.shape[1]:
            return Z
        X = Xn
    return Z


def quadratic_storage(lqa: LQApproximation, *, psd: bool = True, p_bound: float = 1e4,
                      active=None, method: str = "auto", scaled: bool = True,
                      central: bool = False) -> QuadraticStorage:
    r"""Find ``P`` maximising the margin ``t`` with ``W̃(P) ⪰ t I`` (and ``P ⪰ 0``).

    Parameters
    ----------
    lqa : LQApproximation
    psd : bool
        Require ``P ⪰ 0``, which the rotated QP of schemes (ii)/(iii) needs
        (its terminal Hessian is ``P``).  Local strict dissipativity itself,
        and the rotation of scheme (i), need only a symmetric ``P``.
    p_bound : float
        ``-p_bound·I ⪯ P̃ ⪯ p_bound·I`` keeps the SDP bounded, on the storage
        ``P̃`` of the scaled problem, so that no change of units can make the
        bound bind.
    active : sequence of int, optional
        Rows of ``g`` active at the optimum (with strict complementarity):
        the LMI is imposed on their critical cone only, ``ZᵀW̃(P)Z ⪰ tI``
        with ``Z`` from :func:`critical_cone_basis`.
    method : {"auto", "riccati", "sdp"}
        ``"riccati"``: bisection on the margin with one DARE per step
        (:mod:`lqempc.lq.riccati.dare`, ``O(n³)``); ``"sdp"``: cvxpy + Clarabel.
        ``"auto"`` (default) uses the Riccati test where it applies (active
        rows only on input bounds; with ``psd=True`` only above
        :data:`SDP_PSD_MAX_NX` states and when its ``P`` is positive
        semidefinite) and the SDP otherwise.  With ``psd=True`` the
        Riccati storage is taken at half the margin (better conditioned for
        the rotated QP), so its ``margin`` is about half the largest one.

    Returns
    -------
    QuadraticStorage

    Notes
    -----
    A quadratic storage :math:`\tfrac12 \Delta x^\top P \Delta x` added to the
    storage :math:`-\bar\lambda^\top x` rotates the Lagrangian Hessian to

    .. math:: \tilde W(P) = W + \begin{bmatrix} P & 0 \\ 0 & 0 \end{bmatrix}
              - \begin{bmatrix} A^\top \\ B^\top \end{bmatrix} P \begin{bmatrix} A & B \end{bmatrix},

    and the margin is the largest :math:`\varepsilon` with
    :math:`Z^\top \tilde W(P) Z \succeq \varepsilon I` (:math:`Z` a basis of
    the critical cone, the identity without active rows).  The Riccati method
    bisects on :math:`\varepsilon` with one discrete algebraic Riccati
    equation per step (:math:`O(n^3)`); the SDP (cvxpy with Clarabel) is
    normalised by :math:`t \le 1` so that a strictly feasible :math:`P` is
    not pushed to huge norms, and the reported margin is the smallest
    eigenvalue of :math:`Z^\top \tilde W(P) Z` recomputed in numpy at the
    returned :math:`P`.

    Examples
    --------
    The reactor is strictly dissipative near its steady state; the Riccati
    bisection and the SDP find the same margin:

    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> a = lq.quadratic_storage(lqa, psd=False, method="riccati")
    >>> b = lq.quadratic_storage(lqa, psd=False, method="sdp")
    >>> round(a.margin, 3), round(b.margin, 3)          # units-free, relative to the curvature
    (0.847, 0.847)
    >>> round(lq.quadratic_storage(lqa, psd=False, scaled=False).margin, 3)   # in the model's units
    0.194

    The scaled margin does not change when a state is written in other units:

    >>> import casadi as ca
    >>> si = lambda x: ca.vertcat(x[0] / 1e3, x[1])                  # x_A in thousandths
    >>> mm = lq.EconomicOCP(lambda x, u: ca.diag(ca.DM([1e3, 1])) @ prob.f(si(x), u),
    ...                     lambda x, u: prob.ell(si(x), u), 2, 1,
    ...                     x_bounds=([0, 0], [1e3, 1]), u_bounds=([0], [20]))
    >>> lqm = lq.linearize(mm, lq.solve_steady_state(mm))
    >>> round(lq.quadratic_storage(lqm, psd=False).margin, 3)
    0.847

    A model that is dissipative only with an indefinite storage:

    >>> m = lq.models.indefinite_storage()
    >>> lqm = lq.linearize(m, lq.solve_steady_state(m))
    >>> lq.quadratic_storage(lqm, psd=False).margin > 0, lq.quadratic_storage(lqm, psd=True).margin > 0
    (True, False)
    """
    rows = tuple(int(i) for i in (active if active is not None else ()))
    if method not in ("auto", "riccati", "sdp"):
        from ..exceptions import ModelError

        raise ModelError(f"unknown method {method!r}: expected 'auto', 'riccati' or 'sdp'")
    if scaled and lqa.scaling is not None:
        lqs = lqa.scaled()
        kappa = float(np.linalg.norm(lqs.W, 2)) or 1.0
        norm = replace(lqs, Q=lqs.Q / kappa, S=lqs.S / kappa, R=lqs.R / kappa, q=lqs.q / kappa, r=lqs.r / kappa)
        st = quadratic_storage(norm, psd=psd, p_bound=p_bound, active=rows, method=method, scaled=False,
                               central=central)
        return _unscaled(st, lqa.scaling, kappa)
    if rows and critical_cone_basis(lqa, rows).shape[1] == 0:
        # the active rows fix every stage near the steady state: nothing is left to dissipate
        zero = np.zeros((lqa.nx, lqa.nx))
        return QuadraticStorage(zero, float("inf"), 0.0, True, "the critical subspace is {0}", "none", rows, psd,
                                max_margin=float("inf"))
    if method == "riccati" or (method == "auto" and (not psd or lqa.nx > SDP_PSD_MAX_NX)):
        why = "the Riccati test does not apply or found no storage"
        try:  # a fast path may decline, never crash: the SDP takes over
            st = _riccati(lqa, rows, psd, p_bound, central)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
            st, why = None, f"the Riccati test failed ({type(exc).__name__}: {exc})"
        if st is not None or method == "riccati":
            return st if st is not None else QuadraticStorage(
                None, float("nan"), float("nan"), False, why, "DARE", rows, psd)
        if method == "auto" and lqa.nx > SDP_MAX_NX:
            return QuadraticStorage(None, float("nan"), float("nan"), False,
                                    f"not computed: {why}, and the dense SDP is not used above nx = {SDP_MAX_NX} "
                                    f"(this model has {lqa.nx} states; at 82 it took 9 minutes)", "none", rows, psd)
    st = _sdp(lqa, rows, psd, p_bound)
    if central and st.success and st.margin > 0:
        st = _sdp(lqa, rows, psd, p_bound, at=0.5 * min(st.margin, 1.0), max_margin=st.margin)
    return st


#: with ``psd=True`` (a storage for the rotated QP and SQP), "auto" keeps the SDP up to this many
#: states: its maximal-margin ``P`` conditions OSQP far better (reactor, x̂ = 0: 1 900 iterations
#: against 27 400 with the Riccati storage at half the margin), and it is cheap there
SDP_PSD_MAX_NX = 16
#: "auto" never solves the dense storage SDP above this many states (its cost grows like nx⁶): where the
#: O(n³) Riccati certificate does not apply (state rows in the critical cone) the storage is "not computed"
SDP_MAX_NX = 24


def _riccati(lqa: LQApproximation, rows: tuple, psd: bool, p_bound: float,
             central: bool = False) -> "QuadraticStorage | None":
    """The O(n³) certificate of :mod:`lqempc.lq.riccati.dare`, or ``None`` where it does not apply."""
    from .riccati.dare import riccati_storage

    nx, nu = lqa.nx, lqa.nu
    r = np.asarray(rows, int)
    if np.any((r < 2 * nx) | (r >= 2 * nx + 2 * nu)):
        return None  # state or h rows in the cone: not a reduced system
    fixed = set(((r - 2 * nx) % nu).tolist())
    inputs = [j for j in range(nu) if j not in fixed]
    res = riccati_storage(lqa, inputs=inputs, p_bound=p_bound)
    if res is None:
        return None
    P, t = res
    if (psd or central) and t > 0:
        # a storage for the QP rotation: at half the margin the DARE solution is far better
        # conditioned than at the margin itself, where it grows without bound
        from .riccati.dare import riccati_margin_at

        keep = np.concatenate([np.arange(nx), nx + np.asarray(inputs, int)])
        P = riccati_margin_at(lqa.A, lqa.B[:, inputs], lqa.W[np.ix_(keep, keep)], 0.5 * t)
        if P is None:
            return None
    tmargin = float(np.linalg.eigvalsh(P).min())
    if psd and tmargin < -1e-9 * max(1.0, float(np.abs(P).max())):
        return None
    Z = critical_cone_basis(lqa, rows)
    Wv = Z.T @ rotation_hessian(lqa, P) @ Z
    margin = float(np.linalg.eigvalsh(0.5 * (Wv + Wv.T)).min()) if Wv.size else float("inf")
    return QuadraticStorage(P, margin, tmargin, True, "optimal", "DARE", rows, psd, max_margin=float(t))


def _sdp(lqa: LQApproximation, rows: tuple, psd: bool, p_bound: float, at: "float | None" = None,
         max_margin: float = float("nan")) -> QuadraticStorage:
    """The storage SDP: the largest margin ``t`` (``at=None``), or the storage of smallest norm with margin ``at``."""
    import cvxpy as cp

    nx = lqa.nx
    Z = critical_cone_basis(lqa, rows)
    P = cp.Variable((nx, nx), symmetric=True)
    t = cp.Variable()
    A, B = lqa.A, lqa.B
    M = cp.bmat([[P - A.T @ P @ A, -A.T @ P @ B], [-B.T @ P @ A, -B.T @ P @ B]])
    Wt = Z.T @ (lqa.W + M) @ Z
    Wt = 0.5 * (Wt + Wt.T)
    n = Wt.shape[0]
    if at is None:
        cons = [Wt >> t * np.eye(n), P << p_bound * np.eye(nx), t <= 1.0]
        cons.append(P >> 0 if psd else P >> -p_bound * np.eye(nx))
        prob = cp.Problem(cp.Maximize(t), cons)
    else:  # t is the bound on |P| here
        cons = [Wt >> at * np.eye(n), P << t * np.eye(nx), P >> (0 * np.eye(nx) if psd else -t * np.eye(nx))]
        prob = cp.Problem(cp.Minimize(t), cons)
    fail = dict(active_rows=rows, psd=psd)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return QuadraticStorage(None, float("nan"), float("nan"), False, f"solver error: {exc}", **fail)
    status = str(prob.status)
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or P.value is None:
        return QuadraticStorage(None, float("nan"), float("nan"), False, status, **fail)
    Pv = 0.5 * (P.value + P.value.T)
    Wv = Z.T @ rotation_hessian(lqa, Pv) @ Z
    margin = float(np.linalg.eigvalsh(0.5 * (Wv + Wv.T)).min()) if Wv.size else float("inf")
    tmargin = float(np.linalg.eigvalsh(Pv).min())
    return QuadraticStorage(Pv, margin, tmargin, status == cp.OPTIMAL, status, max_margin=max_margin if at
                            else margin, **fail)


def _unscaled(st: QuadraticStorage, sc, kappa: float) -> QuadraticStorage:
    """A storage of the scaled problem in the model's units: ``P = c κ S_x⁻¹ P̃ S_x⁻¹`` (margins stay scaled)."""
    P = None if st.P is None else sc.cost * kappa * st.P / np.outer(sc.x, sc.x)
    return replace(st, P=P, scaled=True)


def storage_for(lqa: LQApproximation, *, psd: bool = True, active=None, central: bool = False) -> QuadraticStorage:
    """:func:`quadratic_storage`, computed once per ``(lqa, psd, active)`` (:mod:`lqempc.core.cache`).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> lq.storage_for(lqa) is lq.storage_for(lqa)
    True
    """
    from ..core.cache import cached, make_key

    rows = tuple(int(i) for i in (active if active is not None else ()))
    return cached(lqa, make_key("QuadraticStorage", extra=(bool(psd), rows, bool(central))),
                  lambda: quadratic_storage(lqa, psd=psd, active=rows, central=central), "QuadraticStorage")
