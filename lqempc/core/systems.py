"""System-theoretic tests on ``(A, B)``: PBH controllability and the unobservable
subspace of the adjoint system ``(Aᵀ, Bᵀ)``, the paper's equation (12)."""

from __future__ import annotations

import numpy as np

__all__ = ["pbh_modes", "unobservable_subspace", "observable_mismatch", "canonical_adjoint",
           "controllability_staircase", "uncontrollable_part", "oriented"]


def oriented(V: np.ndarray) -> np.ndarray:
    """``V`` with each column's sign fixed: its entry of largest magnitude has a positive real part.

    A null-space or eigenvector basis is defined up to sign (a complex unit
    factor for complex vectors); fixing it makes every printed vector of
    lqempc the same whichever routine computed it.  Complex columns are first
    rotated so that that entry is real.

    Examples
    --------
    >>> import numpy as np
    >>> oriented(np.array([[-0.6], [-0.8]])).ravel().tolist()
    [0.6, 0.8]
    """
    V = np.array(V, copy=True)
    if V.ndim == 1:
        return oriented(V[:, None])[:, 0]
    for j in range(V.shape[1]):
        col = V[:, j]
        if col.size == 0:
            continue
        i = int(np.argmax(np.abs(col)))
        if abs(col[i]) == 0:
            continue
        V[:, j] = col * (abs(col[i]) / col[i]) if np.iscomplexobj(V) else col * np.sign(col[i])
    return V


def pbh_modes(A: np.ndarray, B: np.ndarray, rtol: float = 1e-8) -> list[dict]:
    """Popov–Belevitch–Hautus test at every eigenvalue of ``A``.

    Parameters
    ----------
    A, B : ndarray
    rtol : float
        A mode is uncontrollable when ``σ_min([A - λI, B]) <= rtol·max(1, ‖[A, B]‖₂)``.

    Returns
    -------
    list of dict
        One entry per distinct eigenvalue: ``eigenvalue``, ``sigma_min``,
        ``controllable`` and ``left_vector`` (the ``w`` with ``wᵀ[A - λI, B] ≈ 0``).

    Notes
    -----
    ``(A, B)`` is controllable (equivalently ``n_x``-step reachable) iff
    ``rank [A - λI, B] = n_x`` for every eigenvalue ``λ`` of ``A``.  The SVD
    of the ``n_x × (n_x + n_u)`` matrix is well conditioned, unlike the rank of
    the controllability matrix, whose columns ``A^k B`` scale like ``|λ|^k``.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    scale = max(1.0, np.linalg.norm(np.hstack([A, B]), 2))
    eig = np.linalg.eigvals(A)
    distinct: list[complex] = []
    for e in eig:
        if all(abs(e - d) > 1e-9 * max(1.0, abs(e)) for d in distinct):
            distinct.append(complex(e))
    out = []
    for lam in distinct:
        M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        u, sv, vt = np.linalg.svd(M)
        smin = float(sv[-1]) if sv.size == n else 0.0
        w = oriented(u[:, -1].conj())
        out.append({"eigenvalue": lam, "sigma_min": smin, "controllable": smin > rtol * scale,
                    "left_vector": w})
    return out


def unobservable_subspace(A: np.ndarray, B: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis (columns) of the unobservable subspace of ``(Aᵀ, Bᵀ)``.

    Notes
    -----
    The largest ``Aᵀ``-invariant subspace in ``ker Bᵀ``, by the classical
    fixed-point iteration ``V_0 = ker Bᵀ``,
    ``V_{j+1} = {v ∈ V_j : Aᵀ v ∈ V_j}``, each step an SVD null space
    (it stops after at most ``n_x`` steps).  Adjoint perturbations ``δ`` in
    this subspace never reach the control condition ``Bᵀλ + … = 0``, so
    they do not move ``u``.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    V = _null(B.T, rtol)
    for _ in range(n + 1):
        if V.shape[1] == 0:
            break
        P = np.eye(n) - V @ V.T
        C = _null(P @ A.T @ V, rtol)
        if C.shape[1] == V.shape[1]:
            break
        V = V @ C
        V, _ = np.linalg.qr(V) if V.shape[1] else (V, None)
    return oriented(V)


def observable_mismatch(A: np.ndarray, B: np.ndarray, delta: np.ndarray, N: int) -> float:
    """``max_j |Bᵀ (Aᵀ)^j δ|`` for ``j = 0..N-1``: how much a terminal adjoint mismatch
    ``δ = λ_N - λ̄`` moves the LQ control condition anywhere on the horizon."""
    v = np.asarray(delta, float)
    worst = 0.0
    for _ in range(N):
        worst = max(worst, float(np.max(np.abs(B.T @ v))))
        v = A.T @ v
    return worst


def _null(M: np.ndarray, rtol: float) -> np.ndarray:
    n = M.shape[1]
    if M.size == 0:
        return np.eye(n)
    u, sv, vt = np.linalg.svd(M)
    scale = max(1.0, sv.max() if sv.size else 0.0)
    rank = int((sv > rtol * scale).sum())
    return vt[rank:].T


def canonical_adjoint(lam: np.ndarray, V: np.ndarray, lam_bar: np.ndarray) -> np.ndarray:
    """The representative of ``λ`` modulo ``span V`` whose component in ``span V`` is ``λ̄``'s.

    ``λ_can = (I - VVᵀ)λ + VVᵀλ̄`` for every row of ``lam`` (``V`` orthonormal
    columns, e.g. :func:`unobservable_subspace`).  Scheme (i)'s adjoint is
    unique only modulo the unobservable subspace of ``(Aᵀ, Bᵀ)``; this picks
    the one that agrees with the steady state there.

    Examples
    --------
    The reactor's ``(Aᵀ, Bᵀ)`` has the unobservable direction ``[1, 1]/√2``;
    only the component of ``λ`` outside it is unique in scheme (i):

    >>> import numpy as np
    >>> import lqempc as lq
    >>> V = np.array([[1.0], [1.0]]) / np.sqrt(2)
    >>> lam_bar = np.array([-100.0, -200.0])
    >>> lam = np.array([[-90.0, -190.0], [-100.0, -200.0]])   # λ̄ + 10·[1, 1] at k = 0
    >>> print(lq.canonical_adjoint(lam, V, lam_bar))
    [[-100. -200.]
     [-100. -200.]]
    """
    lam = np.asarray(lam, float)
    V = np.asarray(V, float).reshape(lam.shape[-1], -1)
    if V.shape[1] == 0:
        return lam.copy()
    Pv = V @ V.T
    return lam - (lam - np.asarray(lam_bar, float)) @ Pv.T


def controllability_staircase(A: np.ndarray, B: np.ndarray, rtol: float = 1e-12) -> dict:
    """The controllable subspace by an orthogonal staircase (block Arnoldi) reduction.

    Parameters
    ----------
    A, B : ndarray
    rtol : float
        A new direction counts when its orthogonalised norm exceeds
        ``rtol·max(1, ‖[A, B]‖₂)``: the accuracy of ``A`` and ``B`` (round-off
        for exact derivatives, the integrator's tolerance for an embedded
        integrator).

    Returns
    -------
    dict
        ``dim`` (controllable subspace), ``controllable`` (``dim == n``),
        ``basis`` (orthonormal columns spanning it), ``margin`` (smallest
        singular value kept at any step, relative to the scale: how close the
        staircase came to stopping), ``dropped`` (largest singular value
        judged zero, relative; 0 when none was), ``gap`` (``margin /
        dropped``, the singular-value gap the rank was decided on; ``inf``
        when nothing was dropped), ``steps`` and ``tolerance``.

    Notes
    -----
    ``V_0 = orth(B)``, ``V_{j+1} = orth((I - ΠΠᵀ) A V_j)`` with ``Π`` the
    basis so far, each step an SVD with the rank tolerance above (twice
    orthogonalised).  Unlike the rank of ``[B, AB, …]``, whose columns scale
    like ``|λ|^k``, every step is normalised; unlike the PBH test at computed
    eigenvalues, it does not depend on how accurately clustered or defective
    eigenvalues are computed.  The orthogonal complement of ``basis`` is the
    unobservable subspace of the dual pair ``(Aᵀ, Bᵀ)``, so one decision
    serves both (:func:`uncontrollable_part`).  Written by hand: neither
    SciPy nor python-control (without slycot) offers a staircase form.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(np.hstack([A, B]), 2)))
    tol = rtol * scale
    dropped = [0.0]

    def orth(M):
        if M.size == 0:
            return np.zeros((n, 0)), np.zeros(0)
        u, sv, _ = np.linalg.svd(M, full_matrices=False)
        k = int((sv > tol).sum())
        if k < sv.size:
            dropped.append(float(sv[k]))
        return u[:, :k], sv[:k]

    basis, sv = orth(B)
    kept = list(sv)
    W, steps = basis, 0
    while basis.shape[1] < n and W.shape[1]:
        Z = A @ W
        for _ in range(2):
            Z = Z - basis @ (basis.T @ Z)
        W, sv = orth(Z)
        kept += list(sv)
        basis = np.hstack([basis, W])
        steps += 1
    dim = basis.shape[1]
    margin = float(min(kept) / scale) if kept else 0.0
    drop = max(dropped) / scale
    return {"dim": int(dim), "controllable": bool(dim == n), "steps": steps, "tolerance": tol,
            "margin": margin, "dropped": drop, "gap": (margin / drop) if drop > 0 else float("inf"),
            "basis": basis}


def uncontrollable_part(A: np.ndarray, basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Uncontrollable modes and their left eigenvectors from the controllable subspace ``basis``.

    With ``V₂`` an orthonormal basis of its orthogonal complement, ``A`` in the
    basis ``[V₁ V₂]`` is block upper triangular (the controllable subspace is
    ``A``-invariant), and the eigenvalues of ``A₂₂ = V₂ᵀ A V₂`` are the
    uncontrollable modes; a left eigenvector ``y`` of ``A₂₂`` gives the left
    eigenvector ``w = V₂ y`` of ``A`` with ``wᵀB = 0``.  ``V₂`` itself spans
    the unobservable subspace of ``(Aᵀ, Bᵀ)``.

    Returns
    -------
    modes : ndarray (complex)
    left_vectors : ndarray, shape (n, m)
        Unit columns, one per mode.
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    V2 = _complement(basis, n)
    if V2.shape[1] == 0:
        return np.zeros(0, complex), np.zeros((n, 0), complex)
    A22 = V2.T @ A @ V2
    ev, Y = np.linalg.eig(A22.T)  # left eigenvectors of A22
    W = V2 @ Y
    W = W / np.linalg.norm(W, axis=0, keepdims=True)
    return ev, oriented(W)


def _complement(basis: np.ndarray, n: int) -> np.ndarray:
    if basis.shape[1] == 0:
        return np.eye(n)
    if basis.shape[1] >= n:
        return np.zeros((n, 0))
    from scipy.linalg import null_space

    return oriented(null_space(basis.T))
