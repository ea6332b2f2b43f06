r"""Feasible sets of the three schemes and the viability kernel: exact for the LQ approximation, sampled for the
nonlinear model.

The paper compares the schemes' feasible sets by sampling ("k of n sampled states"), and its outlook asks for
viability kernels.  Here both are computed.

Notes
-----
**The LQ approximation.**  In deviation coordinates the stage constraints are the linearised rows
:math:`C\Delta x + D\Delta u + \bar g \le 0` (bounds and path constraints), a polyhedron :math:`Z` in
:math:`(\Delta x, \Delta u)`; its projection :math:`\mathbb X = \operatorname{proj}_x Z` is the state
constraint set (the paper's convention at :math:`k = N`: :math:`x_N` lies in the x-projection of Z).  With the
predecessor operator

.. math:: \operatorname{Pre}(S) = \{\Delta x : \exists \Delta u,\ (\Delta x, \Delta u) \in Z,\
          A\Delta x + B\Delta u \in S\},

the feasible set of horizon :math:`N` is :math:`\mathcal X_N = \operatorname{Pre}^N(T)` with
:math:`\mathcal X_0 = T`, :math:`T = \{0\}` for scheme (i) (:math:`x_N = \bar x`) and :math:`T = \mathbb X`
for (ii) and (iii) (which share their constraints), so one backward recursion gives the whole family.  Each
step is a projection, computed exactly by cddlib (:mod:`lqempc.outlook.polyhedra`), in the units-free
coordinates of :mod:`lqempc.model.scaling` so that no verdict depends on units.

The **viability kernel** is the largest set from which the constraints can be kept for ever, the fixed point
of :math:`K_{j+1} = \operatorname{Pre}(K_j) \cap \mathbb X`, :math:`K_0 = \mathbb X`.  The iterates shrink;
when :math:`K_j \subseteq K_{j+1}` (one LP per row) the kernel is :math:`K_j`, with that certificate.  A state
in the feasible set of (ii)/(iii) but outside the kernel has an OCP now and an infeasible one later: the
kernel states recursive feasibility instead of assuming it.

**The nonlinear model**, on a grid (or Sobol points) of the state box: scheme (i)'s set at :math:`N` is
:math:`\{x : N_{\min}(x) \le N\}` from the minimum-time map (the phase-1 problems of problem (16)), the
invariant-plane proofs excluding states exactly; (ii)/(iii)'s and the kernel's are decided by feasibility
problems of the constraints alone (the kernel's at a long horizon ``L``: an outer approximation that shrinks
to the kernel as ``L`` grows, said so).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..core.results import Result
from ..exceptions import ModelError
from ..model.expansion import LQApproximation
from ..model.problem import EconomicOCP, Scheme, as_scheme, check_horizon
from ..steady.sop import SteadyState, default_steady_state
from .polyhedra import Polyhedron, intersect, project

__all__ = ["FeasibleSet", "ViabilityKernel", "feasible_set", "feasible_sets", "viability_kernel",
           "lq_feasible_sets", "lq_viability_kernel"]


@dataclass(frozen=True, eq=False)
class FeasibleSet(Result):
    """The set of initial states from which the OCP of ``(scheme, N)`` is feasible.

    Attributes
    ----------
    scheme : Scheme
    N : int
    method : str
        ``"lq"`` (the LQ approximation's polyhedron, exact) or ``"sampled"`` (the nonlinear model at sample
        points).
    polyhedron : Polyhedron or None
        ``{x : H x ≤ h, E x = e}`` in the model's own coordinates (``"lq"``).
    box : tuple of ndarray
        The state box ``(lo, hi)`` that :meth:`volume_fraction` refers to.
    dimension : int
        Dimension of the set's affine hull (``"lq"``; ``-1`` when empty): scheme (i)'s set of the paper's
        reactor is a segment (1) in the plane (2).
    samples, feasible : ndarray or None
        ``"sampled"``: the states decided and the decision at each (True, False, or NaN where no solver
        decided).
    resolution : str
        What the sampled answer is worth: the number of points and their spacing.
    detail : str

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> S = lq.feasible_set(prob, 4, "i")
    >>> S.method, S.dimension, S.volume_fraction(), S.contains([0.55, 0.45])
    ('lq', 1, 0.0, True)
    >>> S.boundary().round(3)                   # the segment's ends, on x_A + x_B = 1
    array([[0.167, 0.833],
           [0.999, 0.001]])
    """

    scheme: Scheme
    N: int
    method: str
    box: tuple
    polyhedron: Optional[Polyhedron] = field(default=None, repr=False)
    dimension: int = -1
    samples: Optional[np.ndarray] = field(default=None, repr=False)
    feasible: Optional[np.ndarray] = field(default=None, repr=False)
    resolution: str = ""
    detail: str = ""
    _exclude = ("polyhedron", "samples")

    def _extra_dict(self) -> dict:
        out = {"volume_fraction": self.volume_fraction()}
        if self.polyhedron is not None:
            out.update(H=self.polyhedron.H, h=self.polyhedron.h, E=self.polyhedron.E, e=self.polyhedron.e)
        return out

    def contains(self, x, tol: float = 1e-9) -> bool:
        """Whether ``x`` is in the set: exact for ``"lq"``; for ``"sampled"`` only at a sample point (the
        decision made there; ``ValueError`` elsewhere, where the sampled set says nothing)."""
        x = np.asarray(x, float).reshape(-1)
        if self.polyhedron is not None:
            return self.polyhedron.contains(x, tol)
        d = np.abs(self.samples - x[None, :]).max(axis=1)
        i = int(np.argmin(d))
        if d[i] > 1e-12 * max(1.0, float(np.abs(x).max())):
            raise ValueError("a sampled feasible set decides only its sample points (FeasibleSet.samples)")
        return bool(self.feasible[i] == 1)

    def volume_fraction(self) -> float:
        """The share of the state box the set covers: exact for ``"lq"`` (0 for a lower-dimensional set), the
        feasible share of the samples for ``"sampled"`` (NaN samples left out)."""
        lo, hi = (np.asarray(v, float) for v in self.box)
        if self.polyhedron is not None:
            if not np.all(np.isfinite(lo) & np.isfinite(hi)):
                return float("nan")
            inside = intersect(self.polyhedron, Polyhedron.box(lo, hi))
            s = hi - lo
            scaled = Polyhedron(inside.H * s[None, :], inside.h - inside.H @ lo, inside.E * s[None, :],
                                inside.e - inside.E @ lo)
            return scaled.volume()
        f = np.asarray(self.feasible, float)
        ok = np.isfinite(f)
        return float(f[ok].mean()) if ok.any() else float("nan")

    def boundary(self, dims: Sequence[int] = (0, 1), through=None) -> np.ndarray:
        """The set's outline in the plane of the states ``dims``, through ``through`` (default the box's
        centre) in the other states: the ordered vertices of a polygon, the two ends of a segment, or one point
        (``"lq"``); the feasible sample points for ``"sampled"``."""
        if self.polyhedron is None:
            return self.samples[np.asarray(self.feasible) == 1][:, list(dims)]
        lo, hi = (np.asarray(v, float) for v in self.box)
        P = intersect(self.polyhedron, Polyhedron.box(lo, hi))
        n, dims = P.n, list(dims)
        others = [i for i in range(n) if i not in dims]
        if others:
            at = 0.5 * (lo + hi) if through is None else np.asarray(through, float)
            E = np.eye(n)[others]
            P = intersect(P, Polyhedron(np.zeros((0, n)), np.zeros(0), E, at[others]))
        cut = project(_permuted(P, dims + others), len(dims))
        V = cut.vertices()
        if V.shape[0] > 2 and cut.dimension() == 2:
            c = V.mean(axis=0)
            V = V[np.argsort(np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0]))]
        elif V.shape[0] > 2:  # a segment: its two ends
            d = V - V.mean(axis=0)
            axis = np.linalg.svd(d)[2][0]
            t = d @ axis
            V = V[[int(np.argmin(t)), int(np.argmax(t))]]
        return V


@dataclass(frozen=True, eq=False)
class ViabilityKernel(Result):
    """The largest set of states from which the state and path constraints can be kept for ever.

    Attributes
    ----------
    method : str
        ``"lq"`` or ``"sampled"``.
    converged : bool
        ``"lq"``: ``K_j ⊆ Pre(K_j) ∩ X`` was shown by LPs (a certificate that ``K_j`` is the kernel).
    iterations : int
        ``j``, the recursion's steps.
    set : FeasibleSet
        The kernel (``scheme`` and ``N`` of the set are those of the recursion it came from).
    detail : str

    Examples
    --------
    >>> import lqempc as lq
    >>> K = lq.viability_kernel(lq.models.cstr())
    >>> K.converged, K.volume_fraction()       # the reactor's box is invariant under some input
    (True, 1.0)
    """

    method: str
    converged: bool
    iterations: int
    set: FeasibleSet
    detail: str = ""

    def contains(self, x, tol: float = 1e-9) -> bool:
        return self.set.contains(x, tol)

    def volume_fraction(self) -> float:
        return self.set.volume_fraction()


# -- the LQ approximation ------------------------------------------------------------------------------------
def _permuted(P: Polyhedron, order: Sequence[int]) -> Polyhedron:
    order = list(order)
    return Polyhedron(P.H[:, order], P.h, P.E[:, order], P.e)


def _stage_set(lqs: LQApproximation) -> Polyhedron:
    """``Z = {(Δx̃, Δũ) : C̃Δx̃ + D̃Δũ + g̃ ≤ 0}`` in scaled deviations (rows with an infinite bound left out)."""
    fin = np.isfinite(lqs.g_bar)
    n = lqs.nx + lqs.nu
    return Polyhedron(np.hstack([lqs.C[fin], lqs.D[fin]]).reshape(-1, n), -lqs.g_bar[fin], np.zeros((0, n)),
                      np.zeros(0))


def _pre(S: Polyhedron, Z: Polyhedron, lqs: LQApproximation) -> Polyhedron:
    """``Pre(S) = proj_x {(Δx, Δu) ∈ Z : AΔx + BΔu ∈ S}`` (which lies in ``X``, as ``Z`` does)."""
    AB = np.hstack([lqs.A, lqs.B])
    step = Polyhedron(S.H @ AB, S.h, S.E @ AB, S.e)
    return project(intersect(Z, step), lqs.nx)


def _absolute(P: Polyhedron, lqa: LQApproximation) -> Polyhedron:
    """A polyhedron of scaled deviations ``Δx̃ = S_x⁻¹(x − x̄)`` in the model's coordinates ``x``."""
    sx = lqa.scaling.x
    H, E = P.H / sx[None, :], P.E / sx[None, :]
    return Polyhedron(H, P.h + H @ lqa.x_bar, E, P.e + E @ lqa.x_bar)


def _state_box(prob: EconomicOCP, box=None) -> tuple:
    if box is not None:
        lo, hi = (np.asarray(v, float).reshape(-1) for v in box)
        if lo.shape != (prob.nx,) or hi.shape != (prob.nx,) or not np.all(lo < hi):
            raise ModelError(f"box must be (lo, hi) with {prob.nx} entries each and lo < hi")
        return lo, hi
    lo, hi = prob.finite_box()
    return lo[:prob.nx].copy(), hi[:prob.nx].copy()


def _lq_setup(lqa: LQApproximation, box, prob: Optional[EconomicOCP]) -> tuple:
    """The scaled data, ``Z``, ``X = proj_x Z`` and the state box both LQ recursions start from."""
    lqs = lqa.scaled()
    Z = _stage_set(lqs)
    bx = _state_box(prob, box) if prob is not None else _lq_box(lqa, box)
    return lqs, Z, project(Z, lqa.nx), bx


def lq_feasible_sets(lqa: LQApproximation, N_max: int, scheme, *, box=None, prob: Optional[EconomicOCP] = None
                     ) -> list:
    """The LQ approximation's feasible sets of ``scheme`` for ``N = 1..N_max``, by one backward recursion.

    Examples
    --------
    The paper's reactor: scheme (i)'s sets are segments of the line ``x_A + x_B = 1`` (its uncontrollable
    mode), growing with ``N``; (ii)/(iii)'s are the whole box.

    >>> import lqempc as lq
    >>> from lqempc.outlook.feasible import lq_feasible_sets
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> sets = lq_feasible_sets(lqa, 3, "i", prob=prob)
    >>> [s.dimension for s in sets], sets[0].contains([0.55, 0.45]), sets[0].contains([0.6, 0.5])
    ([1, 1, 1], True, False)
    >>> lq_feasible_sets(lqa, 1, "iii", prob=prob)[0].volume_fraction()
    1.0
    """
    s = as_scheme(scheme)
    N_max = check_horizon(N_max)
    lqs, Z, X, bx = _lq_setup(lqa, box, prob)
    S = Polyhedron.point(np.zeros(lqa.nx)) if s is Scheme.TERMINAL_EQUALITY else X
    out = []
    for N in range(1, N_max + 1):
        S = _pre(S, Z, lqs)
        P = _absolute(S, lqa)
        out.append(FeasibleSet(scheme=s, N=N, method="lq", box=bx, polyhedron=P, dimension=S.dimension(),
                               detail="the LQ approximation's feasible set, exact (cddlib projection)"))
    return out


def _lq_box(lqa: LQApproximation, box) -> tuple:
    if box is not None:
        return tuple(np.asarray(v, float).reshape(-1) for v in box)
    sx = lqa.scaling.x
    return lqa.x_bar - sx / 2, lqa.x_bar + sx / 2


def lq_viability_kernel(lqa: LQApproximation, *, max_iter: int = 50, box=None,
                        prob: Optional[EconomicOCP] = None) -> ViabilityKernel:
    """The LQ approximation's viability kernel, the fixed point of ``K_{j+1} = Pre(K_j) ∩ X``.

    Examples
    --------
    ``x⁺ = x + u`` with ``|u| ≤ 1`` and ``|x| ≤ 10`` keeps every admissible state (``u = 0``): the kernel
    is ``X`` itself, certified at once.

    >>> import casadi as ca
    >>> import lqempc as lq
    >>> from lqempc.outlook.feasible import lq_viability_kernel
    >>> prob = lq.EconomicOCP(lambda x, u: x + u, lambda x, u: x ** 2 + u ** 2, 1, 1,
    ...                       x_bounds=([-10], [10]), u_bounds=([-1], [1]))
    >>> K = lq_viability_kernel(lq.linearize(prob, lq.solve_steady_state(prob)), prob=prob)
    >>> K.converged, K.iterations, K.volume_fraction()
    (True, 0, 1.0)
    """
    lqs, Z, X, bx = _lq_setup(lqa, box, prob)
    K = X
    for j in range(max_iter + 1):
        nxt = intersect(_pre(K, Z, lqs), X)
        if K.contained_in(nxt):
            P = _absolute(K, lqa)
            fs = FeasibleSet(scheme=Scheme.FREE, N=j, method="lq", box=bx, polyhedron=P,
                             dimension=K.dimension(), detail="the LQ approximation's viability kernel")
            return ViabilityKernel("lq", True, j, fs, f"K_{j} = Pre(K_{j}) ∩ X, shown by LPs after {j} "
                                                      f"step(s): the kernel, exact")
        K = project(nxt, lqa.nx)
    P = _absolute(K, lqa)
    fs = FeasibleSet(scheme=Scheme.FREE, N=max_iter, method="lq", box=bx, polyhedron=P,
                     dimension=K.dimension(), detail="an outer approximation of the viability kernel")
    return ViabilityKernel("lq", False, max_iter, fs, f"not converged after {max_iter} steps: K_{max_iter} "
                                                      "contains the kernel (an outer approximation)")


# -- the nonlinear model -------------------------------------------------------------------------------------
def _samples(prob: EconomicOCP, box, resolution) -> tuple:
    lo, hi = box
    if not np.all(np.isfinite(lo) & np.isfinite(hi)):
        raise ModelError("a sampled feasible set needs a finite state box: pass box=(lo, hi)")
    from ..loops.sweep import grid_states, sobol_states

    n = 21 if resolution is None else int(resolution)
    if prob.nx <= 2:
        return (grid_states(prob, n, lb=lo, ub=hi),
                f"a {' × '.join([str(n)] * prob.nx)} grid of the state box (spacing {(hi - lo) / (n - 1)})")
    return sobol_states(prob, n, seed=0, lb=lo, ub=hi), f"{n} scrambled Sobol points of the state box"


def _feasible_by_ocp(prob: EconomicOCP, ss: SteadyState, X: np.ndarray, N: int) -> np.ndarray:
    """1 where the OCP of scheme (ii) with horizon ``N`` (the constraints of (ii) and (iii)) has a solution, 0
    where the solver proves it infeasible, NaN where it neither solves nor proves."""
    from ..ocp.solver import ocp_solver
    from ..status import Status

    solver = ocp_solver(prob, N, "ii", steady_state=ss)
    out = np.full(len(X), np.nan)
    for i, x in enumerate(X):
        sol = solver.solve(x)
        if sol.success:
            out[i] = 1.0
        elif sol.status is Status.INFEASIBLE:
            out[i] = 0.0
    return out


def feasible_sets(prob: EconomicOCP, N_max: int, scheme, *, steady_state: Optional[SteadyState] = None,
                  method: str = "auto", box=None, resolution: Optional[int] = None) -> list:
    """:func:`feasible_set` for ``N = 1..N_max`` at once (the LQ recursion, or one map of the samples).

    Examples
    --------
    >>> import lqempc as lq
    >>> sets = lq.feasible_sets(lq.models.cstr(), 6, "i", method="sampled", resolution=5)
    >>> sets[0].volume_fraction(), sets[-1].volume_fraction()   # x̄ alone; the 5 grid points of the line
    (0.04, 0.2)
    """
    s = as_scheme(scheme)
    N_max = check_horizon(N_max)
    if method not in ("auto", "lq", "sampled"):
        raise ModelError(f"method must be 'auto', 'lq' or 'sampled', got {method!r}")
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    if method in ("auto", "lq"):
        from ..lq.approximation import linearize

        return lq_feasible_sets(linearize(prob, ss), N_max, s, box=box, prob=prob)
    bx = _state_box(prob, box)
    X, res = _samples(prob, bx, resolution)
    if s is Scheme.TERMINAL_EQUALITY:
        from ..loops.horizon import min_time_map

        Nmin = [r.N for r in min_time_map(prob, X, N_max, steady_state=ss, serial=True)]
        return [FeasibleSet(scheme=s, N=N, method="sampled", box=bx, samples=X,
                            feasible=np.array([1.0 if (m is not None and m <= N) else 0.0 for m in Nmin]),
                            resolution=res, detail="N_min(x) ≤ N on the minimum-time map (phase-1 problems, "
                                                   "invariant planes)") for N in range(1, N_max + 1)]
    return [FeasibleSet(scheme=s, N=N, method="sampled", box=bx, samples=X, feasible=_feasible_by_ocp(prob, ss, X, N),
                        resolution=res, detail="the OCP solved at each sample (NaN: neither solved nor proved "
                                               "infeasible)") for N in range(1, N_max + 1)]


def feasible_set(prob: EconomicOCP, N: int, scheme, *, steady_state: Optional[SteadyState] = None,
                 method: str = "auto", box=None, resolution: Optional[int] = None) -> FeasibleSet:
    """The feasible set of the OCP of ``(scheme, N)``: exact for the LQ approximation, or sampled.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
    scheme : Scheme or str
    steady_state : SteadyState, optional
    method : {"auto", "lq", "sampled"}
        ``"lq"`` (and ``"auto"``): the LQ approximation's polyhedron, exact (module Notes); ``"sampled"``: the
        nonlinear model at the points of a grid (up to two states) or of a Sobol sequence.
    box : (lo, hi), optional
        The state box (default: the bounds, else the model's ``sample_box``).
    resolution : int, optional
        Points per axis of the grid (default 21) or Sobol points.

    Returns
    -------
    FeasibleSet

    Examples
    --------
    >>> import lqempc as lq
    >>> lq.feasible_set(lq.models.cstr(), 3, "iii").volume_fraction()
    1.0
    """
    return feasible_sets(prob, check_horizon(N), scheme, steady_state=steady_state, method=method, box=box,
                         resolution=resolution)[N - 1]


def viability_kernel(prob: EconomicOCP, *, steady_state: Optional[SteadyState] = None, method: str = "auto",
                     max_iter: int = 50, box=None, resolution: Optional[int] = None, horizon: int = 20
                     ) -> ViabilityKernel:
    """The viability kernel: the states from which the state and path constraints can be kept for ever.

    ``"lq"`` (and ``"auto"``): the LQ approximation's, exact with a certificate when the recursion converges
    (module Notes); ``"sampled"``: the nonlinear model's outer approximation at the samples, the states from
    which the constraints can be kept for ``horizon`` steps.

    Examples
    --------
    >>> import lqempc as lq
    >>> K = lq.viability_kernel(lq.models.cstr(), method="sampled", resolution=5, horizon=5)
    >>> K.method, K.converged, K.volume_fraction()
    ('sampled', False, 1.0)
    """
    if method not in ("auto", "lq", "sampled"):
        raise ModelError(f"method must be 'auto', 'lq' or 'sampled', got {method!r}")
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    if method in ("auto", "lq"):
        from ..lq.approximation import linearize

        return lq_viability_kernel(linearize(prob, ss), max_iter=max_iter, box=box, prob=prob)
    fs = feasible_sets(prob, horizon, "ii", steady_state=ss, method="sampled", box=box,
                       resolution=resolution)[-1]
    return ViabilityKernel("sampled", False, horizon, fs,
                           f"states from which the constraints hold for {horizon} steps ({fs.resolution}): an "
                           "outer approximation of the kernel")
