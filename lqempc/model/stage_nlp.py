r"""NLPs whose nonlinear parts are stage functions, for Ipopt, with derivatives from :mod:`lqempc.model.evaluation`.

The steady-state problem, the OCP of every scheme and the phase-1 problem
of scheme (i) all have the form

.. math:: \min_w \sum_k \sigma_k \ell(z_k) + c^\top w \quad\text{s.t.}\quad
          f(z_k) - w_{n(k)} = 0,\; h(z_k) \le 0,\; A w + A_p p + b \in [l, u],

with ``z_k = (x_k, u_k)`` a selection of the variables.  :class:`StageNLP`
hands Ipopt that NLP through CasADi callbacks: the values, the gradient, the
constraint Jacobian and the Lagrangian Hessian (upper triangle) come from one
batched stage evaluation at all points at once, remembered for the point
Ipopt asks about.  Nothing is differentiated symbolically, so the cost does
not depend on the size of a written-out map; this is how models with
``evaluation="compose"`` are solved (an 82-state column at N = 20: the
expanded NLP ran out of 24 GB while CasADi built it).  Optionally in scaled
variables ``w = d w̃``, rows ``g / r`` and cost ``f / c`` (units-free
iterates, as :meth:`lqempc.ocp.nlp.OCPNLP.scaled_nlp`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .evaluation import stages_of

__all__ = ["StageNLP", "Block"]


@dataclass
class Block:
    """One block of rows, in order: ``kind`` ``"dynamics"`` (``f(z_k) - w[nxt_k]`` for the points ``k``),
    ``"path"`` (``h(z_k)``) or ``"linear"`` (``A w + A_p p + b``, scipy matrices)."""

    kind: str
    points: tuple = ()
    nxt: tuple = ()
    A: Optional[sp.spmatrix] = None
    Ap: Optional[sp.spmatrix] = None
    b: Optional[np.ndarray] = None


@dataclass
class _Eval:
    key: bytes
    data: object
    second: bool = False
    extra: tuple = field(default_factory=tuple)


class StageNLP:
    """The NLP of the module docstring, and a CasADi Ipopt solver of it (:meth:`solver`).

    Parameters
    ----------
    prob : EconomicOCP
    n_w, n_p : int
        Variables and parameters.
    points : list of (ndarray, ndarray)
        The variable indices of ``x_k`` and ``u_k`` at every point.
    blocks : list of Block
    cost_weights : ndarray
        ``σ_k`` per point (0 where a point carries only path rows).
    c : ndarray
        The linear cost.
    scales : (d, r, c[, o]), optional
        Variable, row and cost scales, and an offset: the solver's variables are ``w̃ = (w - o) / d``.
    """

    def __init__(self, prob, n_w: int, n_p: int, points: list, blocks: list, cost_weights, c=None, scales=None):
        self.prob, self.n_w, self.n_p = prob, n_w, n_p
        self.points = [(np.asarray(xi, int), np.asarray(ui, int)) for xi, ui in points]
        self.blocks, self.sigma = blocks, np.asarray(cost_weights, float)
        self.c = np.zeros(n_w) if c is None else np.asarray(c, float)
        self.stages = stages_of(prob)
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        self.XI = np.array([xi for xi, _ in self.points]).reshape(len(self.points), nx)
        self.UI = np.array([ui for _, ui in self.points]).reshape(len(self.points), nu)
        rows, start = [], 0
        for b in blocks:
            m = (len(b.points) * nx if b.kind == "dynamics" else len(b.points) * nh if b.kind == "path"
                 else b.A.shape[0])
            rows.append(slice(start, start + m))
            start += m
        self.rows, self.n_g = rows, start
        self.d, self.r, self.cs = (np.ones(n_w), np.ones(self.n_g), 1.0) if scales is None else (
            np.asarray(scales[0], float), np.asarray(scales[1], float), float(scales[2]))
        self.o = np.asarray(scales[3], float) if scales is not None and len(scales) > 3 else np.zeros(n_w)
        self._jac_structure()
        self._hess_structure()
        self._last: Optional[_Eval] = None
        self.evaluations = 0

    # -- structures ------------------------------------------------------------------------------
    def _jac_triplets(self):
        """Rows and columns of every Jacobian entry, in the order the values are produced."""
        nx, nh = self.prob.nx, self.prob.nh
        R, C = [], []
        for blk, sl in zip(self.blocks, self.rows):
            if blk.kind in ("dynamics", "path"):
                m = nx if blk.kind == "dynamics" else nh
                for i, k in enumerate(blk.points):
                    cols = np.concatenate(self.points[k])
                    r0 = sl.start + i * m
                    R.append(np.repeat(np.arange(r0, r0 + m), cols.size))
                    C.append(np.tile(cols, m))
                    if blk.kind == "dynamics":
                        R.append(np.arange(r0, r0 + m))
                        C.append(np.asarray(blk.nxt[i], int))
            else:
                A = sp.coo_matrix(blk.A)
                R.append(A.row + sl.start)
                C.append(A.col)
        return np.concatenate(R).astype(np.int64), np.concatenate(C).astype(np.int64)

    def _jac_structure(self):
        R, C = self._jac_triplets()
        self._jR, self._jC = R, C
        self.jac_sparsity, self._jmap = _plan(R, C, self.n_g, self.n_w)

    def _hess_structure(self):
        nz = self.prob.nx + self.prob.nu
        iu = np.triu_indices(nz)
        R, C = [], []
        for xi, ui in self.points:
            idx = np.concatenate([xi, ui])
            r, c = idx[iu[0]], idx[iu[1]]
            R.append(np.minimum(r, c))
            C.append(np.maximum(r, c))
        self._hR, self._hC, self._iu = np.concatenate(R), np.concatenate(C), iu
        self.hess_sparsity, self._hmap = _plan(self._hR, self._hC, self.n_w, self.n_w)

    # -- evaluations (remembered for the last point) ------------------------------------------------
    def _at(self, w: np.ndarray, lam_f=None, lam_g=None):
        """The stage data at the scaled point ``w``: first order, or second order with the multipliers."""
        second = lam_g is not None
        key = w.tobytes() + (b"" if not second else np.asarray(lam_g).tobytes() + np.asarray(lam_f).tobytes())
        if self._last is not None and self._last.key == key and (self._last.second or not second):
            return self._last.data
        x = self.o + w * self.d
        X, U = x[self.XI], x[self.UI]
        if second:
            LAM, MUH, sig = self._stage_multipliers(np.asarray(lam_f, float).reshape(-1)[0] / self.cs,
                                                    np.asarray(lam_g, float).reshape(-1) / self.r)
            data = self.stages.second(X, U, LAM, MUH, sig)
        else:
            data = self.stages.first(X, U)
        self.evaluations += 1
        self._last = _Eval(key, (x, data), second)
        return self._last.data

    def _stage_multipliers(self, sigma: float, lam: np.ndarray):
        """Per point: the multiplier of its dynamics rows, of its path rows, and its cost weight."""
        nx, nh, P = self.prob.nx, self.prob.nh, len(self.points)
        LAM, MUH = np.zeros((P, nx)), np.zeros((P, nh))
        for blk, sl in zip(self.blocks, self.rows):
            if blk.kind == "dynamics":
                LAM[list(blk.points)] += lam[sl].reshape(-1, nx)
            elif blk.kind == "path":
                MUH[list(blk.points)] += lam[sl].reshape(-1, nh)
        return LAM, MUH, sigma * self.sigma

    def values(self, w, p) -> tuple:
        """``(f, g)`` at the scaled point ``w``."""
        x, st = self._at(np.asarray(w, float).reshape(-1))
        p = np.asarray(p, float).reshape(-1)
        f = float(self.sigma @ st.ell + self.c @ x)
        g = np.zeros(self.n_g)
        for blk, sl in zip(self.blocks, self.rows):
            if blk.kind == "dynamics":
                k = list(blk.points)
                g[sl] = (st.F[k] - x[np.asarray(blk.nxt, int)]).ravel()
            elif blk.kind == "path":
                g[sl] = st.h[list(blk.points)].ravel()
            else:
                g[sl] = blk.A @ x + (blk.Ap @ p if blk.Ap is not None else 0.0) + (blk.b if blk.b is not None else 0.0)
        return f / self.cs, g / self.r

    def gradient(self, w, p) -> tuple:
        x, st = self._at(np.asarray(w, float).reshape(-1))
        gr = self.c.copy()
        for k, (xi, ui) in enumerate(self.points):
            if self.sigma[k]:
                np.add.at(gr, np.concatenate([xi, ui]), self.sigma[k] * st.G[k])
        return self.values(w, p)[0], gr * self.d / self.cs

    def jacobian(self, w, p) -> tuple:
        x, st = self._at(np.asarray(w, float).reshape(-1))
        nx, nh = self.prob.nx, self.prob.nh
        V = []
        for blk in self.blocks:
            if blk.kind in ("dynamics", "path"):
                for k in blk.points:
                    V.append((st.J[k] if blk.kind == "dynamics" else st.hz[k]).ravel())
                    if blk.kind == "dynamics":
                        V.append(-np.ones(nx))
            else:
                V.append(sp.coo_matrix(blk.A).data)
        vals = np.concatenate(V) if V else np.zeros(0)
        vals = vals / self.r[self._jR] * self.d[self._jC]
        return self.values(w, p)[1], np.bincount(self._jmap, weights=vals, minlength=self.jac_sparsity.nnz())

    def hessian(self, w, p, lam_f, lam_g) -> np.ndarray:
        _, st = self._at(np.asarray(w, float).reshape(-1), lam_f, lam_g)
        iu = self._iu
        vals = np.concatenate([Hk[iu] for Hk in st.H]) * self.d[self._hR] * self.d[self._hC]
        return np.bincount(self._hmap, weights=vals, minlength=self.hess_sparsity.nnz())

    # -- the solver ----------------------------------------------------------------------------------
    def solver(self, name: str, ipopt: dict) -> ca.Function:
        """A CasADi ``nlpsol`` (Ipopt) of this NLP, in the scaled variables."""
        cbs = _callbacks(self, name)
        w, p = ca.MX.sym("w", self.n_w), ca.MX.sym("p", self.n_p)
        f, g = cbs["fg"](w, p)
        S = ca.nlpsol(name, "ipopt", {"x": w, "p": p, "f": f, "g": g},
                      {"grad_f": cbs["grad_f"], "jac_g": cbs["jac_g"], "hess_lag": cbs["hess_lag"],
                       "calc_lam_p": False, "calc_lam_x": False, "ipopt": ipopt, "print_time": False,
                       "error_on_fail": False})
        S._lqempc_callbacks = cbs  # the callbacks live as long as the solver
        return S


def _plan(R: np.ndarray, C: np.ndarray, m: int, n: int) -> tuple:
    """The CasADi sparsity of the entries ``(R, C)`` (duplicates summed) and each entry's place in its
    nonzeros (column-major), so that values are scattered with one ``bincount`` and zeros are kept."""
    key = C.astype(np.int64) * m + R.astype(np.int64)
    uniq, where = np.unique(key, return_inverse=True)
    cols, rows = uniq // m, uniq % m
    colind = np.searchsorted(cols, np.arange(n + 1))
    return ca.Sparsity(m, n, colind.tolist(), rows.tolist()), where


class _CB(ca.Callback):
    """A CasADi callback of one of :class:`StageNLP`'s evaluations."""

    def __init__(self, name, fn, ins, outs, names_in, names_out, jac=None):
        ca.Callback.__init__(self)
        self._fn, self._ins, self._outs, self._ni, self._no, self._jac = fn, ins, outs, names_in, names_out, jac
        self.construct(name, {})

    def get_n_in(self):
        return len(self._ins)

    def get_n_out(self):
        return len(self._outs)

    def get_sparsity_in(self, i):
        return self._ins[i]

    def get_sparsity_out(self, i):
        return self._outs[i]

    def get_name_in(self, i):
        return self._ni[i]

    def get_name_out(self, i):
        return self._no[i]

    def eval(self, args):
        res = self._fn(*[np.asarray(a.nonzeros() if a.nnz() != a.numel() else a, float).reshape(-1) for a in args])
        if len(self._outs) == 1:
            res = (res,)
        return [ca.DM(sp_, np.asarray(v, float).reshape(-1)) if not sp_.is_dense() else
                ca.DM(np.asarray(v, float).reshape(sp_.size1(), sp_.size2(), order="F"))
                for sp_, v in zip(self._outs, res)]

    def has_jacobian(self):
        return self._jac is not None

    def get_jacobian(self, name, inames, onames, opts):
        self._jac_cb = self._jac(name)
        return self._jac_cb


def _callbacks(nlp: StageNLP, name: str) -> dict:
    nw, npar, ng = nlp.n_w, nlp.n_p, nlp.n_g
    dw, dp, one, dg = ca.Sparsity.dense(nw, 1), ca.Sparsity.dense(npar, 1), ca.Sparsity.dense(1, 1), \
        ca.Sparsity.dense(ng, 1)

    def fg(w, p):
        return nlp.values(w, p)

    def jac_fg(name_):
        def fn(w, p, f, g):
            _, grad = nlp.gradient(w, p)
            _, jv = nlp.jacobian(w, p)
            return grad, np.zeros(0), jv, np.zeros(0)
        return _CB(name_, fn, [dw, dp, one, dg],
                   [ca.Sparsity.dense(1, nw), ca.Sparsity(1, npar), nlp.jac_sparsity, ca.Sparsity(ng, npar)],
                   ["w", "p", "out_f", "out_g"], ["jac_f_w", "jac_f_p", "jac_g_w", "jac_g_p"])

    return {"fg": _CB(f"{name}_fg", fg, [dw, dp], [one, dg], ["x", "p"], ["f", "g"], jac=jac_fg),
            "grad_f": _CB(f"{name}_grad_f", nlp.gradient, [dw, dp], [one, dw], ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": _CB(f"{name}_jac_g", nlp.jacobian, [dw, dp], [dg, nlp.jac_sparsity], ["x", "p"],
                         ["g", "jac_g_x"]),
            "hess_lag": _CB(f"{name}_hess_lag", nlp.hessian, [dw, dp, one, dg], [nlp.hess_sparsity],
                            ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])}
