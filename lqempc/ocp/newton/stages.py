"""The stage data of a Newton step: one mapped CasADi function, evaluated into preallocated arrays."""

from __future__ import annotations

from typing import Optional

import casadi as ca
import numpy as np

from ...core.buffered import Buffered
from ...model.problem import EconomicOCP
from .stage_rows import RowSet

__all__ = ["StageModel", "Stages"]


class Stages:
    """One evaluation of every stage: ``F`` (f), ``J`` ([A B]), ``G`` (∇ℓ), ``H`` (Lagrangian Hessian),
    ``cost``, ``h``, ``hz`` (∂h/∂z), ``hN``, ``hzN`` (at ``(x_N, u_N)``) and ``g`` (every row of g)."""

    __slots__ = ("F", "J", "G", "H", "cost", "h", "hz", "hN", "hzN", "g", "_Gr")

    def hz_at(self, k: int, N: int) -> np.ndarray:
        return self.hzN if k == N else (self.hz[k] if self.hz is not None else np.zeros((0, 1)))

    def row_jacobians(self, rows: RowSet, N: int) -> np.ndarray:
        """``∂g/∂z`` of every row at every stage (:meth:`RowSet.jacobians`), computed once per evaluation."""
        try:
            return self._Gr
        except AttributeError:
            self._Gr = rows.jacobians(self.hz, self.hzN, N)
            return self._Gr


class StageModel:
    r"""``(x, u, λ_{k+1}, μ_h) -> f, [A B], ∇ℓ, ∇²(ℓ + λᵀf + μ_hᵀh), ℓ, h, h_z`` mapped over the horizon.

    CasADi's buffer interface writes into preallocated arrays: at nx = 64,
    N = 100 the call itself takes 5 ms, and converting its DM outputs to
    numpy took 60 ms more.  A column-major ``nx × (nz·N)`` output is a
    C-ordered ``(N, nz, nx)`` array, so stage ``k``'s block is ``[k].T``.
    """

    def __init__(self, prob: EconomicOCP, N: int):
        self.prob, self.N = prob, N
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        x, u, lam, muh = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("lam", nx), ca.SX.sym("mu", nh)
        z = ca.vertcat(x, u)
        self.h = ca.Function("newton_h", [x, u], [prob.h(x, u), ca.densify(ca.jacobian(prob.h(x, u), z))])
        has_u = np.zeros(nh, bool)
        has_u[list(ca.jacobian(prob.h(x, u), u).sparsity().row())] = True  # structural: rows of h that see u
        self.rows = RowSet(nx, nu, nh, has_u)
        self.bounds = (prob.x_lb, prob.x_ub, prob.u_lb, prob.u_ub)
        self._composed = None
        if prob.evaluation == "compose":  # derivatives from the substeps (lqempc.model.evaluation), nothing written out
            from ...model.evaluation import stages_of

            self._composed, self.function, self._memo = stages_of(prob), None, None
            return
        fx, ell, hx = prob.f(x, u), prob.ell(x, u), prob.h(x, u)
        H = ca.hessian(ell + ca.dot(lam, fx) + ca.dot(muh, hx), z)[0]
        outs = [fx, ca.densify(ca.jacobian(fx, z)), ca.densify(ca.gradient(ell, z)), ca.densify(H), ell, hx]
        if nh:
            outs.append(ca.densify(ca.jacobian(hx, z)))
        one = ca.Function("newton_stage", [x, u, lam, muh], outs)
        self.function = one.map(N)  # also composed by newton_fused
        nz = nx + nu
        self._buffered = Buffered(self.function, [np.zeros((N, nx)), np.zeros((N, nz, nx)), np.zeros((N, nz)),
                                                  np.zeros((N, nz, nz)), np.zeros(N), np.zeros((N, nh))]
                                  + ([np.zeros((N, nz, nh))] if nh else []))
        # a model that calls out (an integrator, an interpolant) evaluates each stage apart, remembering the
        # points it met: a closed loop's shifted start meets N - 1 of them again
        self._memo = StageMemo(one, nx, nu, nh, 4 * N) if prob.embedded else None

    def evaluate(self, X: np.ndarray, U: np.ndarray, lam: np.ndarray, mu: np.ndarray,
                 uN: np.ndarray) -> Stages:
        """Every stage's data at ``(X, U, λ, μ)``, ``u_N`` for ``h`` at the end (raises where the model does)."""
        N, nh = self.N, self.prob.nh
        args = (X[:N], U, lam[1:], mu[:N, self.rows.ng - nh:])
        st = Stages()
        if self._composed is not None:
            d = self._composed.second(*args)
            st.F, st.J, st.G, st.H, ell, st.h = d.F, d.J, d.G, d.H, d.ell, d.h
            st.hz = d.hz if nh else None
        else:
            out = self._memo(*args) if self._memo is not None else self._buffered(*args)
            st.F, J, st.G, st.H, ell, st.h = out[:6]
            st.J = J.transpose(0, 2, 1)
            st.hz = out[6].transpose(0, 2, 1) if nh else None
        st.cost = float(ell.sum())
        if nh:
            hN, hzN = self.h(X[N], uN)
            st.hN, st.hzN = np.asarray(hN, float).ravel(), np.asarray(hzN, float)
        else:
            st.hN, st.hzN = np.zeros(0), np.zeros((0, self.prob.nx + self.prob.nu))
        st.g = self.rows.values(X, U, st.h, st.hN, *self.bounds)
        return st

    def terminal_input(self, xN: np.ndarray, u: np.ndarray, tol: float) -> Optional[np.ndarray]:
        """An auxiliary ``u_N`` within the input bounds with ``h(x_N, u_N) <= 0`` (Gauss–Newton on the
        violated rows from ``u``), or None; ``u_N`` enters nothing else."""
        prob = self.prob
        u = np.array(u, float).reshape(-1)
        for _ in range(6):
            hN, hz = (np.asarray(v, float) for v in self.h(xN, u))
            hN = hN.ravel()
            bad = hN > tol * max(1.0, float(np.abs(hN).max()))
            if not bad.any():
                return u
            u = np.clip(u - np.linalg.lstsq(hz[bad][:, prob.nx:], hN[bad], rcond=None)[0], prob.u_lb, prob.u_ub)
        return None


class StageMemo:
    """The stage function at each stage's point, remembered by the point (the last ``size`` kept).

    For models whose graph calls out (``EconomicOCP.embedded``): every evaluation and derivative goes through
    the called function, and a warm-started solve starts from points met before (the shifted previous
    solution: its first ``N - 1`` stages).  Written by hand because a CasADi ``map`` evaluates every stage.
    """

    def __init__(self, one: ca.Function, nx: int, nu: int, nh: int, size: int):
        from collections import OrderedDict

        nz = nx + nu
        self.shapes = [(nx,), (nz, nx), (nz,), (nz, nz), (), (nh,)] + ([(nz, nh)] if nh else [])
        self._one = Buffered(one, [np.zeros(s) for s in self.shapes])
        self._store: "OrderedDict[bytes, tuple]" = OrderedDict()
        self.size, self.hits, self.misses = size, 0, 0

    def __call__(self, X, U, L, M) -> list:
        N = X.shape[0]
        out = [np.zeros((N,) + s) for s in self.shapes]
        for k in range(N):
            key = b"".join(np.ascontiguousarray(a[k], float).tobytes() for a in (X, U, L, M))
            vals = self._store.get(key)
            if vals is None:
                self.misses += 1
                vals = tuple(np.array(v, copy=True) for v in self._one(X[k], U[k], L[k], M[k]))
                self._store[key] = vals
                if len(self._store) > self.size:
                    self._store.popitem(last=False)
            else:
                self.hits += 1
                self._store.move_to_end(key)
            for o, v in zip(out, vals):
                o[k] = v
        return out
