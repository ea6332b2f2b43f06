r"""The working set's rows in the Newton–Riccati recursion, with rows carried back to earlier stages.

A stage's rows act on its inputs ``u_k`` and on ``x̂_k = (δx_k, 1, (ν))``:
``F_k (x̂_k, u_k) = 0``.  They are the stage's own rows (input bounds, ``h``),
the next stage's state rows through the dynamics, and the rows carried back
from the next stage.  When ``F_u`` has full row rank the inputs hold them all
(:mod:`lqempc.ocp.newton.stage_rows`).  When it does not, the SVD
:math:`F_u = U_1 \Sigma_1 V_1^\top` splits them: :math:`U_1^\top F` is held by
the inputs, :math:`\delta u = -F_u^+ F_{\hat x}\hat x + V_2 v`, and the rest,
:math:`C_k \hat x_k = U_2^\top F_{\hat x} \hat x_k = 0`, is a condition on the
state, carried to stage ``k-1`` as :math:`C_k \hat J_{k-1}(\hat x_{k-1}, u_{k-1}) = 0`
(the constraint propagation of Laine & Tomlin, "Efficient computation of
feedback control for equality-constrained LQR", ICRA 2019, here in the
homogeneous coordinates of the Newton step).  A condition that reaches
``x_0``, which is fixed, must hold there.  This is what the jacketed CSTR
needs: with ``T_k = T_max`` and the jacket's ``h`` active at every stage and
the feed at its bound at one, three rows act on two inputs, and the
remainder is a condition on ``(C_A, T)`` that the earlier stages meet.

Multipliers.  The input stationarity of stage ``k``, ``r_u + F_u^\top ν_F = 0``,
fixes ``ν_F`` up to :math:`U_2 η_k`, and ``η_k`` is the multiplier of the
carried rows at stage ``k-1``: a forward sweep assigns every row its
multiplier (``η_0 = 0``: at the fixed ``x_0`` it is free).  The adjoints then
follow the linearised Euler–Lagrange equations
:math:`\lambda_k = A_k^\top \lambda_{k+1} + (\hat H_k \hat z_k)_x + G_{x,k}^\top \mu_k`.
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

__all__ = ["StageRows", "homogeneous_rows", "reduce_rows", "row_costates"]


@dataclass
class StageRows:
    """One stage's rows as the multipliers' sweep needs them: their scales, indices, and the input map."""

    scale: np.ndarray        # the rows' scales (the reduction saw each row divided by its scale)
    own: np.ndarray          # indices (in g) of the stage's own rows
    nxt: np.ndarray          # indices of the next stage's state rows
    n_carried: int           # rows carried in from stage k+1 (last)
    pinv: np.ndarray         # F_u⁺ (nu × rows)
    U2: np.ndarray           # rows × q: the directions carried back
    n_term: int = 0          # rows of x_N = x̄ (last stage, scheme (i) with terminal rows), after nxt


def homogeneous_rows(E: np.ndarray, e: np.ndarray, m: int, nx: int) -> np.ndarray:
    """``(E δz + e)`` as rows over ``(x̂, u)``: ``[E_x, e, 0, E_u]``."""
    F = np.zeros((E.shape[0], m + E.shape[1] - nx))
    F[:, :nx], F[:, nx], F[:, m:] = E[:, :nx], e, E[:, nx:]
    return F


def reduce_rows(Jt: np.ndarray, Ht: np.ndarray, F: np.ndarray, m: int, rtol: float = 1e-10):
    """``(Ĵ_r, Ĥ_r, K⁰, T, F_u⁺, U₂, C)`` of a stage with rows ``F``: inputs ``δu = K⁰x̂ + Tv``, remainder ``C x̂ = 0``.

    Rows that are bounds on single inputs, each on its own (the usual case), are read off without an SVD."""
    Fx, Fu = F[:, :m], F[:, m:]
    nu, p = Fu.shape[1], F.shape[0]
    sel = _selection(Fu)
    if sel is not None:
        cols, signs, fixed = sel
        pinv = np.zeros((nu, p))
        pinv[cols, np.arange(p)] = 1.0 / signs
        T, U2 = np.eye(nu)[:, ~fixed], np.zeros((p, 0))
    else:
        U, sv, Vt = _full_svd(Fu)
        r = int(np.sum(sv > rtol * max(1.0, float(sv.max(initial=0.0)))))
        pinv = Vt[:r].T @ (U[:, :r].T / sv[:r, None])  # F_u⁺ (nu × rows)
        T, U2 = Vt[r:].T, U[:, r:]  # nu × (nu - r); rows × (rows - r)
    K0 = -pinv @ Fx
    Phi = np.zeros((m + nu, m + T.shape[1]))
    Phi[:m, :m] = np.eye(m)
    Phi[m:, :m] = K0
    Phi[m:, m:] = T
    C = U2.T @ Fx
    if C.shape[0] > C.shape[1]:  # more rows carried than (x̂, 1) has columns: keep their row space
        Uc, svc, _ = np.linalg.svd(C, full_matrices=False)
        q = int(np.sum(svc > rtol * max(1.0, float(svc.max(initial=0.0)))))
        U2, C = U2 @ Uc[:, :q], Uc[:, :q].T @ C
    return Jt @ Phi, Phi.T @ Ht @ Phi, K0, T, pinv, U2, C


def _full_svd(Fu: np.ndarray) -> tuple:
    """``numpy.linalg.svd(Fu, full_matrices=True)`` for a tall ``F_u`` (rows ≫ inputs) through a complete QR
    first: ``F_u = Q [R; 0]``, the SVD of the small ``R``, and ``Q``'s trailing columns as the rest of the left
    basis.  The same factors (up to the basis chosen in the left null space), in O(p² nu) instead of O(p³) for p
    rows: a large model's working set carries hundreds of state rows onto one or two inputs."""
    p, nu = Fu.shape
    if p <= 4 * nu:
        return np.linalg.svd(Fu, full_matrices=True)
    Q, R = np.linalg.qr(Fu, mode="complete")
    Ur, sv, Vt = np.linalg.svd(R[:nu], full_matrices=True)
    U = np.hstack([Q[:, :nu] @ Ur, Q[:, nu:]])
    return U, sv, Vt


def _selection(Fu: np.ndarray):
    """``(columns, signs, fixed inputs)`` when each row of ``F_u`` has one nonzero, in distinct columns (bounds on
    single inputs, independent); else None."""
    nz = Fu != 0
    if Fu.shape[0] == 0 or not np.all(nz.sum(axis=1) == 1):
        return None
    cols = np.argmax(nz, axis=1)
    fixed = np.zeros(Fu.shape[1], bool)
    fixed[cols] = True
    if int(fixed.sum()) != cols.size:
        return None
    return cols, Fu[np.arange(cols.size), cols], fixed


def row_costates(step, rows: list, Jt, Ht, Ps, Xh, dU, st) -> tuple:
    """``(μ, λ, ν)`` of the step: the forward sweep of the rows' multipliers, then the Euler–Lagrange adjoints
    (``ν``: the multiplier of ``x_N = x̄`` when it is held as rows, else None).  The stages' products are
    stacked; only the sweep of the carried multipliers ``η`` and the adjoints' recursion run stage by stage."""
    nx, N, m = step.nx, step.N, step.m
    Ps = np.asarray(Ps)
    zh = np.concatenate([Xh[:N], dU], axis=1)
    Hz = np.einsum("kab,kb->ka", Ht, zh)
    r_u = (Hz + np.einsum("kba,kb->ka", Jt, np.einsum("kab,kb->ka", Ps[1:], Xh[1:])))[:, m:]
    mu = np.zeros((N + 1, step.rows.ng))
    nu_t = np.zeros(nx) if step.terminal_rows else None
    eta = np.zeros(0)  # the multipliers of stage k's remainder (η_0 = 0 at the fixed x_0)
    for k in range(N):
        sr = rows[k]
        if sr is None:
            eta = np.zeros(0)
            continue
        nuF = (-sr.pinv.T @ r_u[k] + (sr.U2 @ eta if eta.size else 0.0)) / sr.scale  # unscaled rows
        n_own, n_nxt, n_term = sr.own.size, sr.nxt.size, sr.n_term
        mu[k, sr.own] = nuF[:n_own]
        mu[k + 1, sr.nxt] = nuF[n_own:n_own + n_nxt]
        if n_term:
            nu_t = nuF[n_own + n_nxt:n_own + n_nxt + n_term].copy()
        eta = nuF[n_own + n_nxt + n_term:] if sr.n_carried else np.zeros(0)
    GTmu = np.einsum("kjz,kj->kz", st.row_jacobians(step.rows, N), mu)[:, :nx] if mu.any() \
        else np.zeros((N + 1, nx))
    lam = np.zeros((N + 1, nx))
    lam[N] = Ps[N][:nx] @ Xh[N] + GTmu[N] + (nu_t if nu_t is not None else 0.0)
    b = Hz[:, :nx] + GTmu[:N]
    for k in range(N - 1, -1, -1):
        lam[k] = Jt[k][:nx, :nx].T @ lam[k + 1] + b[k]
    return mu, lam, nu_t
