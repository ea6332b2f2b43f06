"""The dissipativity margin in O(n³) per evaluation, by Riccati equations instead of an SDP.

The storage SDP of :mod:`lqempc.lq.dissipativity` maximises ``t`` subject to
``W - tI + rot(P) ⪰ 0``.  For a fixed ``t`` that LMI is the dissipation
inequality of the Kalman–Yakubovich–Popov lemma with the weights
``W_t = W - tI = [[Q_t, S], [Sᵀ, R_t]]``: it is feasible when the discrete
algebraic Riccati equation

.. math:: X = Q_t + AᵀXA - (S + AᵀXB)(R_t + BᵀXB)^{-1}(Sᵀ + BᵀXA)

has a stabilizing solution with ``R_t + BᵀXB ≻ 0``; then
``W_t + rot(-X) = [[Q_t + AᵀXA - X, S + AᵀXB], [·, R_t + BᵀXB]] ⪰ 0``
because its Schur complement vanishes, so ``P = -X`` is a storage with
margin ``t``.  Bisection on ``t`` with one DARE per step
(:func:`scipy.linalg.solve_discrete_are`, a QZ decomposition of the
symplectic pencil, ``O(n³)``) gives the margin.  The existence of the
stabilizing solution needs the uncontrollable modes inside the unit circle;
where the DARE cannot decide (an uncontrollable mode on or outside it, a
critical cone with state rows), :func:`lqempc.lq.dissipativity.quadratic_storage`
falls back to the SDP.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
from scipy.linalg import solve_discrete_are

from ..approximation import LQApproximation

__all__ = ["riccati_storage", "riccati_margin_at", "frequency_bound"]


def _dare(A, B, W, t):
    nx = A.shape[0]
    Wt = W - t * np.eye(W.shape[0])
    Q, S, R = Wt[:nx, :nx], Wt[:nx, nx:], Wt[nx:, nx:]
    try:
        with np.errstate(all="ignore"):
            X = solve_discrete_are(A, B, Q, R, s=S)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(X)):
        return None
    X = 0.5 * (X + X.T)
    G = R + B.T @ X @ B
    if G.size and np.linalg.eigvalsh(0.5 * (G + G.T)).min() <= 0:
        return None
    # the certificate itself: W_t + rot(-X) ⪰ 0 (a DARE solver can return an X that is not one)
    M = Wt + np.block([[A.T @ X @ A - X, A.T @ X @ B], [B.T @ X @ A, B.T @ X @ B]])
    tol = 1e-9 * max(1.0, float(np.linalg.norm(Wt, 2)), float(np.abs(X).max(initial=0.0)))
    if np.linalg.eigvalsh(0.5 * (M + M.T)).min() < -tol:
        return None
    return X


def riccati_margin_at(A, B, W, t) -> Optional[np.ndarray]:
    """``P = -X`` from the stabilizing DARE solution for ``W - tI``, or ``None`` when there is none."""
    X = _dare(A, B, W, t)
    return None if X is None else -X


def frequency_bound(A, B, W, n_freq: int = 48, refine: int = 24) -> float:
    """An upper bound on the margin from the frequency domain, ``O(n³)`` per frequency.

    Along ``x_k = z^k x``, ``u_k = z^k u`` with ``|z| = 1`` and
    ``x = (zI - A)^{-1} B u`` the rotation by any storage vanishes, so a
    margin ``t`` needs ``M(z)ᴴ W M(z) ⪰ t M(z)ᴴ M(z)`` with
    ``M(z) = [(zI - A)^{-1} B; I]`` (the Kalman–Yakubovich–Popov frequency
    condition).  The smallest generalised eigenvalue over a grid of
    ``ω ∈ [0, π]``, refined around its minimiser by golden sections, bounds
    the margin from above at every sampled ``ω``.
    """
    import scipy.linalg as sla

    nx, nu = B.shape
    if nu == 0:  # every input fixed (a critical cone of active input bounds): no frequency condition
        return np.inf
    I = np.eye(nx)

    def at(omega: float) -> float:
        z = np.exp(1j * omega)
        try:
            G = np.linalg.solve(z * I - A, B)
        except np.linalg.LinAlgError:
            return np.inf
        M = np.vstack([G, np.eye(nu)])
        Phi, Psi = M.conj().T @ W @ M, M.conj().T @ M
        return float(sla.eigh(0.5 * (Phi + Phi.conj().T), 0.5 * (Psi + Psi.conj().T), eigvals_only=True)[0])

    grid = np.linspace(0.0, np.pi, n_freq)
    vals = np.array([at(w) for w in grid])
    j = int(np.argmin(vals))
    a, b = grid[max(j - 1, 0)], grid[min(j + 1, n_freq - 1)]
    g = (np.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = at(c), at(d)
    best = float(vals[j])
    for _ in range(refine):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = at(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = at(d)
        best = min(best, fc, fd)
    return best


def riccati_storage(lqa: LQApproximation, *, inputs=None, t_max: float = 1.0, rtol: float = 1e-6,
                    p_bound: float = 1e4):
    """Largest ``t <= t_max`` with a storage ``P`` (symmetric) such that ``W̃(P) ⪰ tI``, by bisection.

    Parameters
    ----------
    lqa : LQApproximation
    inputs : sequence of int, optional
        Keep only these inputs (a critical cone of active input bounds fixes
        the others: ``Δu_j = 0``).
    t_max : float
        Cap of the margin (the SDP's normalisation ``t <= 1``).
    rtol : float
        Tolerance of the margin relative to ``max(1, ‖W‖₂)``: the returned
        ``t`` has a checked storage, and no storage has a margin above
        ``t + rtol·max(1, ‖W‖₂)`` at the sampled frequencies.
    p_bound : float
        A storage with entries above this is not accepted (the SDP's bound).

    Returns
    -------
    (P, t) or None
        ``None`` when even ``W - tI ≻ 0`` (very negative ``t``) gives no
        stabilizing DARE solution: the Riccati test cannot decide.
    """
    nx = lqa.nx
    keep = np.arange(lqa.nu) if inputs is None else np.asarray(list(inputs), int)
    idx = np.concatenate([np.arange(nx), nx + keep])
    A, B, W = lqa.A, lqa.B[:, keep], lqa.W[np.ix_(idx, idx)]
    scale = max(1.0, float(np.linalg.norm(W, 2)))
    ok = lambda P: P is not None and float(np.abs(P).max(initial=0.0)) <= p_bound
    # The frequency condition bounds the margin from above, and by the strict KYP lemma (which
    # needs no controllability) that bound is the margin itself wherever it is sampled finely
    # enough.  So a storage checked at ``rtol`` below it usually ends the search with one DARE;
    # otherwise the bound was loose, and bisection brackets the margin (about 25 DAREs).
    t_up = frequency_bound(A, B, W)
    hi = min(t_max, t_up) if np.isfinite(t_up) else t_max
    if hi == t_max:  # the cap, not the bound: the margin may lie above it
        P_hi = riccati_margin_at(A, B, W, hi)
        if ok(P_hi):
            return P_hi, hi
    t1 = hi - rtol * scale
    P = riccati_margin_at(A, B, W, t1)
    if ok(P):
        return P, t1
    if P is not None:  # a storage, but above p_bound: the bound sets the margin
        found = _secant_to_bound(A, B, W, t1, P, rtol * scale, p_bound, ok)
        if found is not None:
            return found
    floor = -(scale + 1.0)
    P_floor = riccati_margin_at(A, B, W, floor)
    if not ok(P_floor):  # no stabilizing solution even for W - tI ≻ 0: the test cannot decide
        return None
    lo, P_lo = floor, P_floor
    hi = t1
    for gap in (1e-5, 1e-3):  # a storage just below the bound; else the bound was loose (bisect all)
        P = riccati_margin_at(A, B, W, hi - gap * scale)
        if ok(P):
            lo, P_lo = hi - gap * scale, P
            break
        hi = hi - gap * scale
    return _bisect(A, B, W, lo, P_lo, hi, rtol * scale, ok)


def _secant_to_bound(A, B, W, t1: float, P1: np.ndarray, tol: float, p_bound: float, ok):
    """The margin where ``max|P(t)| = p_bound``, by secant steps on ``max|P|`` (close to linear
    in ``t`` there), then bisection; ``None`` when the steps do not get inside the bound."""
    hi, last = t1, (t1, float(np.abs(P1).max()))
    t = t1 - tol
    for _ in range(4):
        P = riccati_margin_at(A, B, W, t)
        if P is None:
            return None
        m = float(np.abs(P).max())
        if m <= p_bound:
            return _bisect(A, B, W, t, P, hi, tol, ok)
        slope = (last[1] - m) / (last[0] - t)
        if not slope > 0:
            return None
        hi, last = t, (t, m)
        t -= (m - 0.999 * p_bound) / slope
    return None


def _bisect(A, B, W, lo: float, P_lo: np.ndarray, hi: float, tol: float, ok) -> tuple:
    """Bisection on ``t`` between a margin with a storage (``lo``) and one without (``hi``)."""
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        P = riccati_margin_at(A, B, W, mid)
        if ok(P):
            lo, P_lo = mid, P
        else:
            hi = mid
    return P_lo, lo
