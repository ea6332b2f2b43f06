r"""How a model's stage functions and their derivatives are evaluated: written out, or composed of substeps.

Every solver and check of lqempc needs, at many points at once, the stage data

.. math:: f,\; [f_x\; f_u],\; \ell,\; \nabla\ell,\; h,\; h_z,\;
          \nabla^2_{zz}\big(\sigma\ell + \lambda^\top f + \mu_h^\top h\big),

and :func:`stages_of` gives the evaluator of a model:

- :class:`ExpandedStages` (``evaluation="expand"``): the sampled map written
  out in SX and differentiated symbolically, mapped over the stages.  Fastest
  for the literature's small models.
- :class:`ComposedStages` (``evaluation="compose"``, a model of
  :meth:`lqempc.EconomicOCP.from_ode` with an explicit scheme): one SX
  function of the continuous-time right-hand side and its first and second
  derivatives, compiled to C (:mod:`lqempc.core.compiled`), and the sampled map's
  derivatives assembled from them by forward sensitivities and a second-order
  adjoint sweep over the substeps (Notes of :class:`ComposedStages`).  Its
  cost grows with the substeps, not with the size of the written-out map: on
  an 82-state distillation column with 15 RK4 substeps the map written out has
  60 000 SX nodes and its Lagrangian Hessian 9.3 million.

``evaluation="auto"`` (the default of ``from_ode``) composes where the map
written out has more than :data:`COMPOSE_NODES` nodes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import casadi as ca
import numpy as np

from ..core.buffered import Buffered
from ..core.compiled import compiled

__all__ = ["EVALUATIONS", "COMPOSE_NODES", "COMPOSE_METHODS", "Stages", "ExpandedStages", "ComposedStages",
           "StageData", "stages_of", "choose_evaluation"]

EVALUATIONS = ("auto", "expand", "compose")
#: ``evaluation="auto"`` composes where the sampled map written out in SX has more nodes than this
COMPOSE_NODES = 20_000
#: the schemes :class:`ComposedStages` composes (collocation's implicit stages are written out)
COMPOSE_METHODS = ("euler", "rk4")


def choose_evaluation(evaluation: str, n_nodes: int, method: str) -> str:
    """``"expand"`` or ``"compose"`` for a model of ``from_ode``: ``auto`` composes large explicit maps.

    Examples
    --------
    >>> choose_evaluation("auto", 500, "rk4"), choose_evaluation("auto", 60_000, "rk4")
    ('expand', 'compose')
    >>> choose_evaluation("auto", 60_000, "collocation")
    'expand'
    """
    if evaluation == "auto":
        return "compose" if n_nodes > COMPOSE_NODES and method in COMPOSE_METHODS else "expand"
    return evaluation


@dataclass
class StageData:
    """Stage data at ``B`` points (rows): ``F (B, nx)``, ``J = [f_x f_u] (B, nx, nz)``, ``ell (B,)``,
    ``G = ∇ℓ (B, nz)``, ``h (B, nh)``, ``hz (B, nh, nz)`` and, from :meth:`Stages.second`,
    ``H (B, nz, nz)``, the Hessian of ``σℓ + λᵀf + μ_hᵀh``."""

    F: np.ndarray
    J: np.ndarray
    ell: np.ndarray
    G: np.ndarray
    h: np.ndarray
    hz: np.ndarray
    H: Optional[np.ndarray] = None


class Stages:
    """The evaluator of one model's stages (:func:`stages_of`)."""

    kind = "stages"

    def __init__(self, prob):
        self.prob = prob
        self.nx, self.nu, self.nh = prob.nx, prob.nu, prob.nh
        self.nz = self.nx + self.nu

    def first(self, X, U) -> StageData:  # pragma: no cover - interface
        raise NotImplementedError

    def second(self, X, U, LAM, MUH, sigma=1.0) -> StageData:  # pragma: no cover - interface
        raise NotImplementedError

    def _h_functions(self):
        """``(x, u, μ_h) -> (h, h_z, ∇²(μ_hᵀh))`` of the path constraints, in SX (they are small)."""
        prob = self.prob
        x, u, m = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu), ca.SX.sym("m", self.nh)
        z = ca.vertcat(x, u)
        hx = prob.h(x, u)
        return ca.Function("stage_h", [x, u, m], [hx, ca.densify(ca.jacobian(hx, z)),
                                                  ca.densify(ca.hessian(ca.dot(m, hx), z)[0])])


class _Mapped:
    """A function mapped over ``B`` points, evaluated into preallocated arrays (one per ``B`` met)."""

    def __init__(self, fn: ca.Function, shapes: list):
        self.fn, self.shapes, self._by_b = fn, shapes, {}

    def __call__(self, *args) -> tuple:
        B = args[0].shape[0]
        if B not in self._by_b:
            if len(self._by_b) > 8:
                self._by_b.pop(next(iter(self._by_b)))
            self._by_b[B] = Buffered(self.fn.map(B), [np.zeros((B,) + s) for s in self.shapes])
        return self._by_b[B](*args)


class ExpandedStages(Stages):
    """The sampled map written out in SX, its derivatives symbolic (the literature's small models)."""

    kind = "expanded"

    def __init__(self, prob):
        super().__init__(prob)
        nx, nu, nh, nz = self.nx, self.nu, self.nh, self.nz
        x, u, lam, m, s = (ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("lam", nx), ca.SX.sym("m", nh),
                           ca.SX.sym("sigma"))
        z = ca.vertcat(x, u)
        fx, ell, hx = prob.f(x, u), prob.ell(x, u), prob.h(x, u)
        first = [fx, ca.densify(ca.jacobian(fx, z)), ell, ca.densify(ca.gradient(ell, z)), hx,
                 ca.densify(ca.jacobian(hx, z))]
        H = ca.densify(ca.hessian(s * ell + ca.dot(lam, fx) + ca.dot(m, hx), z)[0])
        shapes = [(nx,), (nz, nx), (), (nz,), (nh,), (nz, nh)]
        self._first = _Mapped(ca.Function("stages_first", [x, u], first), shapes)
        self._second = _Mapped(ca.Function("stages_second", [x, u, lam, m, s], first + [H]), shapes + [(nz, nz)])

    def first(self, X, U) -> StageData:
        F, Jt, ell, G, h, hzt = self._first(X, U)
        return StageData(F.copy(), Jt.transpose(0, 2, 1).copy(), ell.copy(), G.copy(), h.copy(),
                         hzt.transpose(0, 2, 1).copy())

    def second(self, X, U, LAM, MUH, sigma=1.0) -> StageData:
        B = np.shape(X)[0]
        S = np.broadcast_to(np.asarray(sigma, float), (B,)).reshape(B, 1)
        F, Jt, ell, G, h, hzt, H = self._second(X, U, LAM, MUH, S)
        return StageData(F.copy(), Jt.transpose(0, 2, 1).copy(), ell.copy(), G.copy(), h.copy(),
                         hzt.transpose(0, 2, 1).copy(), H.copy())


#: the explicit schemes as (nodes, weights): y_i = x + dt Σ_j a_ij k_j (a_ij of the previous stage only)
_TABLEAU = {"euler": ((0.0,), (1.0,)), "rk4": ((0.0, 0.5, 0.5, 1.0), (1 / 6, 1 / 3, 1 / 3, 1 / 6))}


class _Pattern:
    """The sparsity (``m × n``) of a Jacobian or Hessian of the right-hand side, repeated on the diagonal for
    ``B`` points: one scipy CSC matrix per ``B`` (and its transpose, a CSR view of the same arrays) whose
    values are overwritten at each product, so that one sparse product serves every stage."""

    def __init__(self, sp: "ca.Sparsity"):
        self.m, self.n = sp.size1(), sp.size2()
        self.colind = np.asarray(sp.colind(), np.int64)
        self.row = np.asarray(sp.row(), np.int64)
        self.col = np.repeat(np.arange(self.n), np.diff(self.colind))
        self.nnz = self.row.size
        self._by_b = {}

    def _matrices(self, B: int):
        if B not in self._by_b:
            import scipy.sparse as spm

            offs = np.arange(B, dtype=np.int64)
            indptr = np.append((self.colind[None, :-1] + (offs * self.nnz)[:, None]).ravel(), B * self.nnz)
            indices = (self.row[None, :] + (offs * self.m)[:, None]).ravel()
            data = np.zeros(B * self.nnz)
            A = spm.csc_matrix((data, indices, indptr), shape=(B * self.m, B * self.n))
            self._by_b[B] = (A, A.T, data)
        return self._by_b[B]

    def matmul(self, vals: np.ndarray, X: np.ndarray) -> np.ndarray:
        """``A_b X_b`` for every point ``b``: ``vals (B, nnz)``, ``X (B, n[, k])``."""
        B = vals.shape[0]
        A, _, data = self._matrices(B)
        data[:] = vals.ravel()
        return (A @ X.reshape((B * self.n,) + X.shape[2:])).reshape((B, self.m) + X.shape[2:])

    def rmatmul(self, vals: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """``A_bᵀ Y_b`` for every point ``b``: ``Y (B, m[, k])``."""
        B = vals.shape[0]
        _, At, data = self._matrices(B)
        data[:] = vals.ravel()
        return (At @ Y.reshape((B * self.m,) + Y.shape[2:])).reshape((B, self.n) + Y.shape[2:])

    def dense(self, vals: np.ndarray) -> np.ndarray:
        out = np.zeros((vals.shape[0], self.m, self.n))
        out[:, self.row, self.col] = vals
        return out


class ComposedStages(Stages):
    r"""The sampled map of an explicit scheme, differentiated through its substeps.

    Notes
    -----
    Each of the ``K`` substeps of length ``dt`` is ``x^+ = x + dt \sum_i b_i k_i``
    with ``k_i = f_c(y_i, u)``, ``y_1 = x`` and ``y_{i} = x + c_{i} dt\,k_{i-1}``
    (explicit Euler: one stage; RK4: four), and the integrated cost adds
    ``dt \sum_i b_i \ell_c(y_i, u)``.  Only the evaluations of ``f_c`` and
    ``\ell_c`` are nonlinear.  A forward sweep carries the values and
    ``T_j = \partial(y_j, u)/\partial z`` of every evaluation; the reverse
    sweep from ``\bar x_K = \lambda`` gives each evaluation's adjoints
    ``\bar k_j``, ``\omega_j = \sigma dt b_j``, and, differentiated along
    every column of ``T`` (forward over reverse, in matrix form),

    .. math:: d\bar y_j = f_{c,y}^\top d\bar k_j + \nabla^2_{y,(y,u)}\big(\bar k_j^\top f_c
              + \omega_j \ell_c\big)(y_j, u)\, T_j ,

    and the same for the input, whose sum over the substeps is the Hessian of
    ``L = \sigma\ell + \lambda^\top x_K`` in ``z``: the exact second-order
    adjoint of the composition, ``\sum_j T_j^\top \nabla^2(\ldots)_j T_j``
    without forming those products.  The right-hand side's Jacobian and
    weighted Hessian are two small SX functions compiled to C, evaluated at
    ``K`` times the scheme's stages for every stage of the horizon at once,
    and their sparsity is kept: each product above is one sparse-dense
    product over all stages.  Written by hand because CasADi's own
    derivatives of the composed map (its MX forward-over-reverse in ``n_z``
    directions) generated a C file of 48 MB for the 82-state column, which
    gcc did not compile in 11 minutes, and in its virtual machine they take
    seconds per Hessian.
    """

    kind = "composed"

    def __init__(self, prob):
        super().__init__(prob)
        info = prob.continuous
        self.method, self.steps, self.h, self.cost = info["method"], int(info["steps"]), float(info["h"]), info["cost"]
        if self.method not in COMPOSE_METHODS:
            raise ValueError(f"a {self.method} scheme is not composed (explicit Euler and RK4 are)")
        fc = info["fc"]
        nx, nu, nz = self.nx, self.nu, self.nz
        y, u, m, w = ca.SX.sym("y", nx), ca.SX.sym("u", nu), ca.SX.sym("m", nx), ca.SX.sym("w")
        yu = ca.vertcat(y, u)
        yd, c = fc(y, u)
        Jy = ca.jacobian(yd, yu)
        Hy = ca.hessian(ca.dot(m, yd) + w * c, yu)[0]
        self.J_pattern, self.H_pattern = _Pattern(Jy.sparsity()), _Pattern(Hy.sparsity())
        d1 = ca.Function(f"lqempc_d1_{prob.nx}", [y, u], [yd, Jy.nonzeros() and ca.vertcat(*Jy.nonzeros()),
                                                          c, ca.densify(ca.gradient(c, yu))])
        d2 = ca.Function(f"lqempc_d2_{prob.nx}", [y, u, m, w], [ca.vertcat(*Hy.nonzeros())])
        self._d1 = _Mapped(compiled(d1), [(nx,), (self.J_pattern.nnz,), (), (nz,)])
        self._d2 = _Mapped(compiled(d2), [(self.H_pattern.nnz,)])
        self._h = _Mapped(self._h_functions(), [(self.nh,), (nz, self.nh), (nz, nz)])

    # -- the forward sweep: points, sensitivities, values and first derivatives ------------------------
    def _forward(self, X, U, keep: bool):
        nx, nz = self.nx, self.nz
        nodes, weights = _TABLEAU[self.method]
        dt = self.h / self.steps
        B = X.shape[0]
        x = np.array(X, float)
        T = np.zeros((B, nz, nz))  # ∂(x, u)/∂z: the input rows stay [0 I]
        T[:, :, :] = np.eye(nz)
        integrate = self.cost == "integrate"
        ell, G = np.zeros(B), np.zeros((B, nz))
        tape = []
        for _ in range(self.steps):
            xs, Ts, kprev, dkprev = x, T, None, None
            dx, dT = np.zeros_like(x), np.zeros((B, nx, nz))
            evals = []
            for ci, bi in zip(nodes, weights):
                y = xs if kprev is None else xs + ci * dt * kprev
                Ty = Ts if kprev is None else _plus_rows(Ts, ci * dt * dkprev, nx)
                k, jv, c, gc = (np.array(a) for a in self._d1(y, U))
                dk = self.J_pattern.matmul(jv, Ty)
                dx += bi * k
                dT += bi * dk
                if integrate:
                    ell += dt * bi * c
                    G += dt * bi * np.einsum("bi,bij->bj", gc, Ty)
                if keep:
                    evals.append((y, Ty, jv, gc, bi, ci))
                kprev, dkprev = k, dk
            x, T = xs + dt * dx, _plus_rows(Ts, dt * dT, nx)
            if keep:
                tape.append(evals)
        if not integrate:  # h·ℓ_c at the interval's start
            _, _, c, gc = (np.array(a) for a in self._d1(np.asarray(X, float), U))
            ell, G = self.h * c, self.h * gc
        return x, T[:, :nx, :].copy(), ell, G, tape

    def first(self, X, U) -> StageData:
        X, U = np.atleast_2d(np.asarray(X, float)), np.atleast_2d(np.asarray(U, float))
        F, J, ell, G, _ = self._forward(X, U, keep=False)
        h, hzt, _ = self._h(X, U, np.zeros((X.shape[0], self.nh)))
        return StageData(F, J, ell, G, h.copy(), hzt.transpose(0, 2, 1).copy())

    def second(self, X, U, LAM, MUH, sigma=1.0) -> StageData:
        X, U = np.atleast_2d(np.asarray(X, float)), np.atleast_2d(np.asarray(U, float))
        LAM = np.atleast_2d(np.asarray(LAM, float))
        B, nx = X.shape[0], self.nx
        sig = np.broadcast_to(np.asarray(sigma, float), (B,)).copy()
        F, J, ell, G, tape = self._forward(X, U, keep=True)
        H = self._reverse(tape, U, LAM, sig)
        if self.cost != "integrate":
            hv = np.array(self._d2(np.asarray(X, float), U, np.zeros((B, nx)), sig.reshape(B, 1))[0])
            H += self.h * self.H_pattern.dense(hv)
        h, hzt, Hh = self._h(X, U, np.atleast_2d(np.asarray(MUH, float)).reshape(B, self.nh))
        H = H + Hh
        return StageData(F, J, ell, G, h.copy(), hzt.transpose(0, 2, 1).copy(), 0.5 * (H + H.transpose(0, 2, 1)))

    # -- the reverse sweep, and its derivative along every column of T ------------------------------
    def _reverse(self, tape: list, U, LAM, sig) -> np.ndarray:
        nx, nz = self.nx, self.nz
        dt = self.h / self.steps
        B = LAM.shape[0]
        integrate = self.cost == "integrate"
        abar = np.array(LAM, float)  # adjoint of x
        dabar = np.zeros((B, nz, nz))  # its derivative in z, and the inputs' accumulated one (rows nx:)
        for evals in reversed(tape):
            sum_y, sum_dy = np.zeros_like(abar), np.zeros((B, nz, nz))
            ybar_next = dybar_next = c_next = None
            for y, Ty, jv, gc, bi, ci in reversed(evals):
                kbar = dt * bi * abar
                dkbar = dt * bi * dabar[:, :nx, :]
                if ybar_next is not None:
                    kbar = kbar + c_next * dt * ybar_next
                    dkbar = dkbar + c_next * dt * dybar_next
                w = sig * dt * bi if integrate else np.zeros(B)
                zbar = self.J_pattern.rmatmul(jv, kbar) + w[:, None] * gc  # adjoint of (y, u)
                hv = np.array(self._d2(y, U, kbar, w.reshape(B, 1))[0])
                dzbar = self.J_pattern.rmatmul(jv, dkbar) + self.H_pattern.matmul(hv, Ty)
                sum_y += zbar[:, :nx]
                sum_dy += dzbar  # the input rows accumulate the inputs' adjoint derivative
                ybar_next, dybar_next, c_next = zbar[:, :nx], dzbar[:, :nx, :], ci
            abar = abar + sum_y
            dabar = dabar + sum_dy
        return dabar


def _plus_rows(T: np.ndarray, dT: np.ndarray, nx: int) -> np.ndarray:
    """``T`` with ``dT`` added to its state rows (the input rows of ``∂(y, u)/∂z`` stay ``[0 I]``)."""
    out = T.copy()
    out[:, :nx, :] += dT
    return out


def stages_of(prob) -> Stages:
    """The evaluator of ``prob`` (module docstring), built once per model (:mod:`lqempc.core.cache`)."""
    from ..core.cache import cached

    def build():
        if getattr(prob, "evaluation", "expand") == "compose":
            return ComposedStages(prob)
        return ExpandedStages(prob)

    return cached(prob, "StageFunctions", build, "StageFunctions")
