"""The convex QP solvers of the LQ-OCP behind one interface, each with its status map.

A backend is set up once with ``(H, c, A, b_eq, b_in)`` of the QP
``min ½yᵀHy + cᵀy  s.t.  A_eq y = b_eq,  A_in y <= b_in`` (``H`` upper
triangular, the equality rows first) and then only updated: ``solve(b_eq,
c)`` returns ``(y, mult, status, text, iterations)`` with the multipliers in
the convention ``Lagrangian + multᵀ(A y - b)`` for both solvers
(:mod:`lqempc.core.multipliers`).  One class per solver, as cvxpy's
``qp_solvers/osqp_qpif.py``.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
import scipy.sparse as sp

from ...status import Status, clarabel_status, osqp_status

__all__ = ["OSQPBackend", "ClarabelBackend", "QP_BACKENDS", "OSQP_SETTINGS", "CLARABEL_SETTINGS"]

#: default tolerances (stated in the tests that rely on them)
OSQP_SETTINGS = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polishing=True,
                     polish_refine_iter=10, verbose=False)
CLARABEL_SETTINGS = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, tol_ktratio=1e-8)


class OSQPBackend:
    """OSQP (ADMM): ``l <= A y <= u`` with ``l = u`` on the equality rows."""

    name = "osqp"

    def __init__(self, H: sp.spmatrix, c: np.ndarray, A: sp.spmatrix, b_eq: np.ndarray, b_in: np.ndarray,
                 settings: Optional[dict] = None):
        import osqp

        opts = dict(OSQP_SETTINGS)
        opts.update(settings or {})
        self.n_eq = b_eq.size
        self._l = np.concatenate([b_eq, np.full(b_in.size, -np.inf)])
        self._u = np.concatenate([b_eq, b_in])
        self._solver = osqp.OSQP()
        self._solver.setup(H, c, A, self._l, self._u, **opts)

    def solve(self, b_eq_head: np.ndarray, c: Optional[np.ndarray] = None):
        """Solve with the first ``len(b_eq_head)`` equality right-hand sides replaced (and ``c``)."""
        n = b_eq_head.size
        self._l[:n] = b_eq_head
        self._u[:n] = b_eq_head
        upd = {} if c is None else {"q": c}
        self._solver.update(l=self._l, u=self._u, **upd)
        res = self._solver.solve(raise_error=False)  # a failed solve is a status, checked by the caller
        text = str(res.info.status)
        return res.x, res.y, osqp_status(text), text, int(res.info.iter)


class ClarabelBackend:
    """Clarabel (interior point): a zero cone for the equality rows, a non-negative one for the rest."""

    name = "clarabel"

    def __init__(self, H: sp.spmatrix, c: np.ndarray, A: sp.spmatrix, b_eq: np.ndarray, b_in: np.ndarray,
                 settings: Optional[dict] = None):
        import clarabel

        st = clarabel.DefaultSettings()
        st.verbose = False
        st.presolve_enable = False  # required for data updates
        st.input_sparse_dropzeros = False
        for k, v in {**CLARABEL_SETTINGS, **(settings or {})}.items():
            setattr(st, k, v)
        cones = [clarabel.ZeroConeT(b_eq.size)] + ([clarabel.NonnegativeConeT(b_in.size)] if b_in.size else [])
        self._b = np.concatenate([b_eq, b_in])
        self._solver = clarabel.DefaultSolver(H, c, A, self._b, cones, st)

    def solve(self, b_eq_head: np.ndarray, c: Optional[np.ndarray] = None):
        self._b[:b_eq_head.size] = b_eq_head
        upd = {} if c is None else {"q": c}
        self._solver.update(b=self._b, **upd)
        res = self._solver.solve()
        text = str(res.status)
        return np.asarray(res.x), np.asarray(res.z), clarabel_status(text), text, int(res.iterations)


QP_BACKENDS = {"osqp": OSQPBackend, "clarabel": ClarabelBackend}


def status_is_solved(status: Status) -> bool:
    return status is Status.SOLVED
