r"""The working set's rows eliminated from every stage at once, where no stage carries rows back.

:func:`lqempc.ocp.newton.step.reduced` walks the stages backwards because a
stage whose inputs cannot hold its rows hands the remainder to the stage
before (:mod:`lqempc.ocp.newton.rows`).  Where every stage's inputs hold their
rows (``F_u`` of full row rank: the usual case, an input or a state bound on
its bound stage after stage), nothing is carried and the stages are
independent: stages with the same rows are stacked, and their reduction is a
handful of batched numpy calls (one stacked SVD, stacked products) instead of
a Python loop over the stages.  A rank-deficient stage anywhere returns
``None`` and the backward walk runs instead.

Measured (``python analysis/bench.py --section peers``, median closed-loop
step, scheme (iii), N = 20): the evaporator, ``X₂ ≥ 25`` held at every stage,
spent 2.9 ms of its 5 ms step in the stage-by-stage reduction.
"""

from __future__ import annotations

import numpy as np

from .rows import StageRows

__all__ = ["reduced_batched"]


def reduced_batched(step, st, W: np.ndarray, Jt: np.ndarray, Ht: np.ndarray, c: np.ndarray, rtol: float = 1e-10):
    """``(Jr, Hr, red, rows)`` as :func:`lqempc.ocp.newton.step.reduced` builds them, or ``None`` where a stage's
    inputs cannot hold its rows.  Not for ``x_N = x̄`` held as rows: those are carried back by construction."""
    N, ng = step.N, step.rows.ng
    pure = step.rows.pure_state
    pat = np.concatenate([W[:N] & ~pure, W[1:] & pure], axis=1)
    has = pat.any(axis=1)
    Jr, Hr, red, rows = list(Jt), list(Ht), [None] * N, [None] * N
    if not has.any():
        return Jr, Hr, red, rows
    G = st.row_jacobians(step.rows, N)
    groups: dict = {}  # stages with the same rows (a dict of the patterns' bytes: np.unique(axis=0) cost 0.2 ms)
    for k in np.nonzero(has)[0]:
        groups.setdefault(pat[k].tobytes(), []).append(k)
    for ks in groups.values():
        ks = np.array(ks)
        own, nxt = np.nonzero(pat[ks[0], :ng])[0], np.nonzero(pat[ks[0], ng:])[0]
        part = _reduce_group(step, st, G, ks, own, nxt, Jt, Ht, c, rtol)
        if part is None:
            return None
        for i, k in enumerate(ks):
            Jr[k], Hr[k], red[k], rows[k] = part[0][i], part[1][i], (part[2][i], part[3][i]), part[4][i]
    return Jr, Hr, red, rows


def _reduce_group(step, st, G, ks, own, nxt, Jt, Ht, c, rtol):
    """The stages ``ks`` with the same rows, stacked: their reduced stage data, or ``None`` if one is rank-deficient."""
    nx, nu, m = step.nx, step.nu, step.m
    Gn = G[ks + 1][:, nxt, :nx]
    E = np.concatenate([G[ks][:, own, :], Gn @ st.J[ks]], axis=1)
    e = np.concatenate([st.g[ks][:, own], st.g[ks + 1][:, nxt] + (Gn @ c[ks][:, :, None])[:, :, 0]], axis=1)
    scale = np.maximum(np.abs(E).max(axis=2), 1e-300)  # normalised rows: independence must not depend on units
    E, e = E / scale[:, :, None], e / scale
    p = E.shape[1]
    if p > nu:
        return None
    Fu, Fx = E[:, :, nx:], np.zeros((ks.size, p, m))
    Fx[:, :, :nx], Fx[:, :, nx] = E[:, :, :nx], e
    U, sv, Vt = np.linalg.svd(Fu, full_matrices=True)
    if np.any(sv[:, -1] <= rtol * np.maximum(1.0, sv[:, 0])):
        return None  # a stage cannot hold its rows: they are carried back (the stage-by-stage walk)
    pinv = Vt[:, :p].transpose(0, 2, 1) @ (U.transpose(0, 2, 1) / sv[:, :, None])  # F_u⁺, (G, nu, p)
    T = Vt[:, p:].transpose(0, 2, 1)
    K0 = -pinv @ Fx
    Phi = np.zeros((ks.size, m + nu, m + nu - p))
    Phi[:, :m, :m] = np.eye(m)
    Phi[:, m:, :m], Phi[:, m:, m:] = K0, T
    Jr, Hr = Jt[ks] @ Phi, Phi.transpose(0, 2, 1) @ Ht[ks] @ Phi
    empty = np.zeros((p, 0))
    rows = [StageRows(scale[i], own, nxt, 0, pinv[i], empty) for i in range(ks.size)]
    return Jr, Hr, K0, T, rows
