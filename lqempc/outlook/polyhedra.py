r"""Polyhedra ``{x : H x ≤ h, E x = e}`` and the operations the feasible sets need, on cddlib.

cddlib's double-description method (``pycddlib-standalone``, the maintained Python binding of Fukuda's cddlib,
built with its C sources, no system library needed) projects a polyhedron by block elimination, removes
redundant rows and finds implicit equalities, all in one well-tested library; ``polytope`` (pure Python) was
the alternative and projects only bounded polytopes, where scheme (i)'s sets and unbounded models need
unbounded ones and equalities.  The volumes and the containment tests are linear programs (SciPy's HiGHS) and
convex hulls (SciPy's Qhull).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Polyhedron", "project", "intersect"]

#: rows whose coefficients are all below this (relative) are dropped as ``0 ≤ b``
_ZERO = 1e-12


@dataclass(frozen=True, eq=False)
class Polyhedron:
    """``{x : H x ≤ h, E x = e}`` in ``n`` dimensions (``E`` may have no rows)."""

    H: np.ndarray
    h: np.ndarray
    E: np.ndarray
    e: np.ndarray

    @property
    def n(self) -> int:
        return self.H.shape[1]

    @staticmethod
    def box(lo, hi) -> "Polyhedron":
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        n = lo.size
        rows = [(np.eye(n)[i], hi[i]) for i in range(n) if np.isfinite(hi[i])]
        rows += [(-np.eye(n)[i], -lo[i]) for i in range(n) if np.isfinite(lo[i])]
        H = np.array([r for r, _ in rows]).reshape(-1, n)
        return Polyhedron(H, np.array([b for _, b in rows], float), np.zeros((0, n)), np.zeros(0))

    @staticmethod
    def point(x) -> "Polyhedron":
        x = np.asarray(x, float)
        return Polyhedron(np.zeros((0, x.size)), np.zeros(0), np.eye(x.size), x.copy())

    def contains(self, x, tol: float = 1e-9) -> bool:
        x = np.asarray(x, float).reshape(-1)
        return bool(np.all(self.H @ x <= self.h + tol * (1 + np.abs(self.h)))
                    and np.all(np.abs(self.E @ x - self.e) <= tol * (1 + np.abs(self.e))))

    def is_empty(self) -> bool:
        return _lp(np.zeros(self.n), self)[0] == "infeasible"

    def dimension(self) -> int:
        """The dimension of the affine hull (``-1`` when empty)."""
        if self.is_empty():
            return -1
        c = _canonical(self)
        return int(self.n - (np.linalg.matrix_rank(c.E) if c.E.size else 0))

    def contained_in(self, other: "Polyhedron", tol: float = 1e-9) -> bool:
        """``self ⊆ other``, decided by one LP per row of ``other`` (maximise the row over ``self``)."""
        for a, b in list(zip(other.H, other.h)) + list(zip(other.E, other.e)) + list(zip(-other.E, -other.e)):
            status, val = _lp(-a, self)
            if status == "unbounded" or (status == "optimal" and -val > b + tol * (1 + abs(b))):
                return False
        return True

    def vertices(self) -> np.ndarray:
        """The vertices of a bounded polyhedron (rows; raises ``ValueError`` if it has rays or lines)."""
        import cdd

        if self.is_empty():
            return np.zeros((0, self.n))
        gen = cdd.copy_generators(cdd.polyhedron_from_matrix(_to_cdd(self)))
        G = np.array(gen.array, float).reshape(-1, self.n + 1)
        if gen.lin_set or np.any(G[:, 0] == 0):
            raise ValueError("the polyhedron is unbounded")
        return G[:, 1:]

    def volume(self) -> float:
        """Lebesgue volume (0 for a lower-dimensional set) of a bounded polyhedron."""
        from scipy.spatial import ConvexHull

        if self.dimension() < self.n:
            return 0.0
        V = self.vertices()
        if self.n == 1:
            return float(V.max() - V.min())
        return float(ConvexHull(V).volume)


def intersect(a: Polyhedron, b: Polyhedron) -> Polyhedron:
    return Polyhedron(np.vstack([a.H, b.H]), np.concatenate([a.h, b.h]), np.vstack([a.E, b.E]),
                      np.concatenate([a.e, b.e]))


def project(P: Polyhedron, keep: int) -> Polyhedron:
    """The projection of ``P ⊂ R^n`` onto its first ``keep`` coordinates (block elimination), canonical."""
    import cdd

    if keep == P.n:
        return _canonical(P)
    if P.is_empty():
        return Polyhedron(np.zeros((1, keep)), -np.ones(1), np.zeros((0, keep)), np.zeros(0))
    # one variable at a time by Fourier–Motzkin, redundancy removed after each (cddlib's block elimination,
    # a double-description run, took 20x longer on a 3-state model's scheme (i) sets at N = 20)
    Q = P
    for n in range(P.n, keep, -1):
        Q = _canonical(Q)
        if Q.E.shape[0] and np.abs(Q.E[:, -1]).max() > 1e-9:
            Q = _substitute(Q)  # an equality holds the variable: solve it for the variable
            continue
        flat = Polyhedron(np.vstack([Q.H, Q.E, -Q.E]), np.concatenate([Q.h, Q.e, -Q.e]), np.zeros((0, n)),
                          np.zeros(0))  # cddlib's Fourier–Motzkin takes no equalities
        Q = _from_cdd(cdd.fourier_elimination(_to_cdd(flat)), n - 1)
    return _canonical(Q)


def _substitute(P: Polyhedron) -> Polyhedron:
    """Eliminate the last variable with the equality whose coefficient on it is the largest."""
    i = int(np.argmax(np.abs(P.E[:, -1])))
    a, b = P.E[i], P.e[i]
    x = -a[:-1] / a[-1]  # x_n = x · x' + b / a_n
    c = b / a[-1]
    H = P.H[:, :-1] + np.outer(P.H[:, -1], x)
    h = P.h - P.H[:, -1] * c
    rest = [j for j in range(P.E.shape[0]) if j != i]
    E = P.E[rest, :-1] + np.outer(P.E[rest, -1], x)
    e = P.e[rest] - P.E[rest, -1] * c
    return Polyhedron(H.reshape(-1, P.n - 1), h, E.reshape(-1, P.n - 1), e)


def _to_cdd(P: Polyhedron):
    import cdd

    rows = [np.concatenate([[b], -a]) for a, b in zip(P.E, P.e)]
    rows += [np.concatenate([[b], -a]) for a, b in zip(P.H, P.h)]
    if not rows:  # the whole space: 0 <= 1
        rows = [np.concatenate([[1.0], np.zeros(P.n)])]
    return cdd.matrix_from_array(np.array(rows).tolist(), lin_set=set(range(len(P.E))),
                                 rep_type=cdd.RepType.INEQUALITY)


def _from_cdd(mat, n: int) -> Polyhedron:
    A = np.array(mat.array, float).reshape(-1, n + 1)
    lin = sorted(mat.lin_set)
    lin_set = set(lin)
    ineq = [i for i in range(A.shape[0]) if i not in lin_set]
    scale = np.maximum(np.abs(A[:, 1:]).max(axis=1, initial=0.0), 1e-300)
    keep = [i for i in ineq if np.abs(A[i, 1:]).max(initial=0.0) > _ZERO * max(1.0, abs(A[i, 0]))]
    E = -A[lin, 1:] / scale[lin, None] if lin else np.zeros((0, n))
    e = A[lin, 0] / scale[lin] if lin else np.zeros(0)
    H = -A[keep, 1:] / scale[keep, None] if keep else np.zeros((0, n))
    h = A[keep, 0] / scale[keep] if keep else np.zeros(0)
    kept = set(keep)
    infeasible = [i for i in ineq if i not in kept and A[i, 0] < -_ZERO]
    if infeasible:  # 0 <= b < 0: empty
        return Polyhedron(np.zeros((1, n)), -np.ones(1), np.zeros((0, n)), np.zeros(0))
    return Polyhedron(H.reshape(-1, n), h, E.reshape(-1, n), e)


def _canonical(P: Polyhedron) -> Polyhedron:
    """Redundant rows removed and implicit equalities made explicit (cddlib's canonicalisation)."""
    import cdd

    if P.H.shape[0] + P.E.shape[0] == 0:
        return P
    if P.H.shape[0] > 1:  # duplicates (Fourier–Motzkin makes many) cost cddlib an LP each: drop them first
        s = np.maximum(np.abs(P.H).max(axis=1), 1e-300)
        rows = np.column_stack([P.H / s[:, None], P.h / s])
        _, first = np.unique(np.round(rows, 10), axis=0, return_index=True)
        first = np.sort(first)
        P = Polyhedron(rows[first, :-1], rows[first, -1], P.E, P.e)
    mat = _to_cdd(P)
    cdd.matrix_canonicalize(mat)
    return _from_cdd(mat, P.n)


def _lp(c: np.ndarray, P: Polyhedron) -> tuple[str, float]:
    """``min cᵀx`` over ``P``: ``("optimal", value)``, ``("infeasible", nan)`` or ``("unbounded", -inf)``."""
    from scipy.optimize import linprog

    r = linprog(c, A_ub=P.H if P.H.size else None, b_ub=P.h if P.H.size else None,
                A_eq=P.E if P.E.size else None, b_eq=P.e if P.E.size else None,
                bounds=[(None, None)] * P.n, method="highs")
    if r.status == 2:
        return "infeasible", float("nan")
    if r.status == 3:
        return "unbounded", -np.inf
    if r.status != 0:
        raise RuntimeError(f"linprog: {r.message}")
    return "optimal", float(r.fun)
