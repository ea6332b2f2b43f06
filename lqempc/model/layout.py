"""The ordering of an OCP's variables and constraints: the one tested place where they are packed.

Both the nonlinear OCP (:mod:`lqempc.ocp.nlp`) and the LQ-OCP's QP
(:mod:`lqempc.lq.qp.solver`) use this layout, and both map solver multipliers to
lqempc's convention through it and :mod:`lqempc.core.multipliers`.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..core.multipliers import merge_two_sided, split_two_sided

__all__ = ["OCPLayout"]


class OCPLayout:
    """Packing of the decision vector and constraints of a horizon-``N`` OCP.

    Decision vector ``w = [x_0, …, x_N, u_0, …, u_{N-1}, (u_N)]`` (``u_N``
    only when the model has constraints ``h``); constraint vector
    ``[x̂ - x_0, f(x_0,u_0) - x_1, …, f(x_{N-1},u_{N-1}) - x_N,
    h(x_0,u_0), …, h(x_N,u_N), (x_N - x̄)]``.

    Examples
    --------
    >>> import numpy as np
    >>> from lqempc.model.layout import OCPLayout
    >>> L = OCPLayout(nx=2, nu=1, nh=0, N=3, terminal_equality=False)
    >>> L.nw, L.ng
    (11, 8)
    >>> X, U, uN = L.unpack(np.arange(11.0))
    >>> X.shape, U.shape, uN
    ((4, 2), (3, 1), None)
    """

    def __init__(self, nx: int, nu: int, nh: int, N: int, terminal_equality: bool):
        self.nx, self.nu, self.nh, self.N = nx, nu, nh, N
        self.terminal_equality = bool(terminal_equality)
        self.aux = nh > 0
        self.nX = (N + 1) * nx
        self.nU = N * nu
        self.nw = self.nX + self.nU + (nu if self.aux else 0)
        self.i_init = slice(0, nx)
        self.i_dyn = slice(nx, nx + N * nx)
        self.i_h = slice(self.i_dyn.stop, self.i_dyn.stop + (N + 1) * nh)
        self.i_term = slice(self.i_h.stop, self.i_h.stop + (nx if terminal_equality else 0))
        self.ng = self.i_term.stop

    def pack(self, X: np.ndarray, U: np.ndarray, uN: Optional[np.ndarray] = None) -> np.ndarray:
        parts = [np.asarray(X, float).reshape(-1), np.asarray(U, float).reshape(-1)]
        if self.aux:
            parts.append(np.zeros(self.nu) if uN is None else np.asarray(uN, float).reshape(-1))
        return np.concatenate(parts)

    def unpack(self, w: np.ndarray):
        w = np.asarray(w, float).reshape(-1)
        X = w[: self.nX].reshape(self.N + 1, self.nx)
        U = w[self.nX: self.nX + self.nU].reshape(self.N, self.nu)
        uN = w[self.nX + self.nU:] if self.aux else None
        return X, U, uN

    def stage_permutation(self) -> np.ndarray:
        """Index map from the stage order ``[x_0, u_0, x_1, …, u_{N-1}, x_N, (u_N)]`` to this layout."""
        nx, nu, N = self.nx, self.nu, self.N
        k = np.arange(N)[:, None]
        stages = np.hstack([k * nx + np.arange(nx), self.nX + k * nu + np.arange(nu)])
        return np.concatenate([stages.ravel(), np.arange(N * nx, self.nX), np.arange(self.nX + self.nU, self.nw)])

    def multipliers(self, lam_g: np.ndarray, lam_w: np.ndarray):
        """Map CasADi's ``lam_g``, ``lam_x`` to ``(λ, μ, ν)`` of lqempc's convention (:mod:`lqempc.core.multipliers`)."""
        nx, nu, nh, N = self.nx, self.nu, self.nh, self.N
        lam_g = np.asarray(lam_g, float).reshape(-1)
        lam = np.vstack([lam_g[self.i_init], lam_g[self.i_dyn].reshape(N, nx)])
        lX, lU, luN = self.unpack(lam_w)
        lU_full = np.vstack([lU, luN.reshape(1, nu) if luN is not None else np.zeros((1, nu))])
        xu, xl = split_two_sided(lX)
        uu, ul = split_two_sided(lU_full)
        mh = np.maximum(lam_g[self.i_h].reshape(N + 1, nh), 0.0)
        mu = np.hstack([xu, xl, uu, ul, mh])
        nu_t = lam_g[self.i_term].copy() if self.terminal_equality else None
        return lam, mu, nu_t

    def pack_multipliers(self, lam: np.ndarray, mu: np.ndarray, nu_t: Optional[np.ndarray]):
        """Inverse of :meth:`multipliers`: ``(λ, μ, ν)`` to CasADi's ``(lam_g, lam_x)``."""
        nx, nu, N = self.nx, self.nu, self.N
        lam_g = np.zeros(self.ng)
        lam_g[self.i_init] = lam[0]
        lam_g[self.i_dyn] = np.asarray(lam[1:]).reshape(-1)
        lam_g[self.i_h] = mu[:, 2 * nx + 2 * nu:].reshape(-1)
        if nu_t is not None and self.terminal_equality:
            lam_g[self.i_term] = nu_t
        lX = merge_two_sided(mu[:, :nx], mu[:, nx:2 * nx])
        lU = merge_two_sided(mu[:, 2 * nx:2 * nx + nu], mu[:, 2 * nx + nu:2 * nx + 2 * nu])
        lam_w = self.pack(lX, lU[:N], lU[N] if self.aux else None)
        return lam_g, lam_w
