r"""Active constraints inside a Riccati recursion: the rows held with equality, stage by stage.

:class:`lqempc.ocp.newton.method.RiccatiNewton` keeps a *working set* of rows of ``g``
(bounds and path constraints) held with equality, and this module turns it
into what a stage-wise recursion can use.  A row that depends on the input of
its stage (an input bound, a mixed path constraint) constrains that stage;
a pure state row at stage ``k + 1`` (a state bound) is written through the
linearised dynamics as a row of stage ``k``,

.. math:: G_x (A_k \delta x_k + B_k \delta u_k + c_k) + g = 0,

which is exact for the Newton step.  With the rows ``E_k \delta z_k + e_k = 0``
of stage ``k`` and ``E_{k,u}`` of full row rank, the inputs are parametrised as
``δu_k = K^0_k x̂_k + T_k v_k`` (``T_k`` a basis of ``ker E_{k,u}``), which
:func:`lqempc.ocp.newton.rows.reduce_rows` applies to the stage's homogeneous Jacobian and Hessian:
the recursion then runs in ``(x̂_k, v_k)``, and its pivots are those of the
reduced Hessian on the face.  Where ``E_{k,u}`` has not full row rank, the
rows the inputs cannot hold are carried to the stage before
(:mod:`lqempc.ocp.newton.rows`), which also recovers every row's multiplier.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RowSet", "initial_working_set", "update_working_set"]


@dataclass
class RowSet:
    """The structure of ``g``'s rows for one model: which depend on the input, and their constant Jacobians."""

    nx: int
    nu: int
    nh: int
    h_has_u: np.ndarray

    @property
    def ng(self) -> int:
        return 2 * self.nx + 2 * self.nu + self.nh

    @property
    def pure_state(self) -> np.ndarray:
        """Rows that do not depend on the input: state bounds, and rows of ``h`` free of ``u``."""
        nx, nu = self.nx, self.nu
        return np.concatenate([np.ones(2 * nx, bool), np.zeros(2 * nu, bool), ~self.h_has_u])

    def values(self, X, U, h, hN, xlb, xub, ulb, uub) -> np.ndarray:
        """``g`` at every stage ``(N+1, ng)``; rows that do not exist there (state rows at ``k = 0``,
        input rows at ``k = N``) are ``-inf``."""
        N, nx, nu = U.shape[0], self.nx, self.nu
        gv = np.empty((N + 1, self.ng))  # filled in place: the stacked version cost a tenth of a reactor step
        np.subtract(X, xub, out=gv[:, :nx])
        np.subtract(xlb, X, out=gv[:, nx:2 * nx])
        np.subtract(U, uub, out=gv[:N, 2 * nx:2 * nx + nu])
        np.subtract(ulb, U, out=gv[:N, 2 * nx + nu:2 * nx + 2 * nu])
        gv[N, 2 * nx:2 * nx + 2 * nu] = -np.inf
        if self.nh:
            gv[:N, 2 * nx + 2 * nu:] = h
            gv[N, 2 * nx + 2 * nu:] = hN
        gv[0, :2 * nx] = -np.inf
        bad = ~np.isfinite(gv)  # +inf or NaN (an unbounded side met by an infinite value): no row
        if bad.any():
            gv[bad] = -np.inf
        return gv

    def jacobians(self, hz: "np.ndarray | None", hzN: np.ndarray, N: int) -> np.ndarray:
        """``∂g/∂z`` of every row at every stage, ``(N+1, ng, nz)``: the bounds' constant rows, ``h``'s from
        ``hz`` (``(N, nh, nz)``) and ``hzN`` (at ``k = N``)."""
        nx, nu = self.nx, self.nu
        nb = 2 * nx + 2 * nu
        G = np.zeros((N + 1, self.ng, nx + nu))
        G[:, :nb] = self.jacobian(np.arange(nb), np.zeros((0, nx + nu)))
        if self.nh:
            G[:N, nb:], G[N, nb:] = hz, hzN
        return G

    def jacobian(self, rows: np.ndarray, hz: np.ndarray) -> np.ndarray:
        """``∂g_j/∂z`` of the given rows at one stage (``hz``: ``∂h/∂z`` there, ``(nh, nz)``)."""
        nx, nu = self.nx, self.nu
        out = np.zeros((rows.size, nx + nu))
        for i, j in enumerate(rows):
            if j < nx:
                out[i, j] = 1.0
            elif j < 2 * nx:
                out[i, j - nx] = -1.0
            elif j < 2 * nx + nu:
                out[i, nx + j - 2 * nx] = 1.0
            elif j < 2 * nx + 2 * nu:
                out[i, nx + j - 2 * nx - nu] = -1.0
            else:
                out[i] = hz[j - 2 * nx - 2 * nu]
        return out


def initial_working_set(rows: RowSet, N: int, mu, mu_bar: np.ndarray, row_scale: "np.ndarray | None" = None) -> np.ndarray:
    """Rows with a multiplier in ``mu`` (a warm start, ``(N+1, ng)``), else the steady state's active
    rows (``μ̄``) at every stage; never state rows at ``k = 0`` (``x_0`` is fixed) nor the auxiliary
    ``u_N``'s rows at ``k = N`` (checked apart).

    A multiplier counts when ``μ_j s_j > 10⁻⁶ max(μ s)``, ``s_j`` the row's scale
    (:mod:`lqempc.model.scaling`): in units-free terms, so that an input measured in kJ/h
    instead of MJ/h does not leave its bound out (van de Vusse, both inputs at
    their bounds: the heat input's multiplier, 3·10⁻⁷ per kJ/h, fell below the
    former threshold ``10⁻⁶ max(1, max μ)``, and Newton–Riccati declined every
    polish and warm start of the closed loop of scheme (ii))."""
    nx = rows.nx
    s = np.ones(rows.ng) if row_scale is None else np.asarray(row_scale, float)
    if mu is not None and np.shape(mu) == (N + 1, rows.ng):
        ms = np.asarray(mu) * s
        W = ms > 1e-6 * max(1e-300, float(np.abs(ms).max(initial=0.0)))
    else:
        ms = np.asarray(mu_bar) * s
        W = np.tile(ms > 1e-6 * max(1e-300, float(np.abs(ms).max(initial=0.0))), (N + 1, 1))
    W[0, :2 * nx] = False
    W[N, 2 * nx:] = False
    return W


def update_working_set(W: np.ndarray, mu: np.ndarray, g: np.ndarray, tol_mu: float, tol_g: float) -> bool:
    """One change per stage, in place: drop the most negative multiplier, else add the most violated
    row; returns whether anything changed (``g``: every row's value, ``-inf`` where it does not exist)."""
    # vectorised over the stages (a loop over them was a third of a warm reactor step)
    if not W.any():  # nothing to drop; the usual interior case ends in one comparison
        if not float(g.max(initial=-np.inf)) > tol_g:
            return False
    stages = np.arange(W.shape[0])
    neg = np.where(W, mu, np.inf)
    jd = np.argmin(neg, axis=1)
    drop = neg[stages, jd] < -tol_mu
    viol = np.where(W, -np.inf, g)
    ja = np.argmax(viol, axis=1)
    add = ~drop & (viol[stages, ja] > tol_g)
    W[stages[drop], jd[drop]] = False
    W[stages[add], ja[add]] = True
    return bool(drop.any() or add.any())
