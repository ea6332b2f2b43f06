r"""Invariant hyperplanes of an uncontrollable mode: a proof that ``x̄`` is out of reach, without an NLP.

Scheme (i) needs :math:`x_N = \bar x`.  Where the linearisation has an
uncontrollable mode, the nonlinear model often has the matching invariant
(a mass balance, a conserved total): the reactor's
:math:`s = x_A + x_B` obeys :math:`s^+ - 1 = (1 - 0.01u)(s - 1)` exactly.  A
state off the hyperplane :math:`s = 1` then never reaches it, and the
distance to :math:`\bar x` after :math:`N` steps has a closed-form lower
bound.  :func:`invariant_planes` finds such hyperplanes and proves them;
:class:`lqempc.MinTimeSolver` uses the bound to skip phase-1 solves.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
import casadi as ca
import numpy as np
import scipy.linalg as sla

from ..model.problem import EconomicOCP
from ..core.results import Result
from .plane_proofs import as_interval, check_identity, exact_level, rate_enclosure, segment_box
from ..core.sx_eval import Unsupported

__all__ = ["InvariantPlane", "InvariantPlanes", "invariant_planes"]

@dataclass(frozen=True)
class InvariantPlane(Result):
    r"""A hyperplane :math:`H = \{x: w^\top x = c\}` with :math:`t^+ = q\,t` for :math:`t = w^\top x - c`.

    Attributes
    ----------
    w : numpy.ndarray
        Normal, largest entry 1 in absolute value (a rational vector).
    c : float
    rate : tuple
        ``(q_lo, q_hi)`` enclosing :math:`q = w^\top f_x w / w^\top w` over the
        state and input box; :math:`0 < |q|` on all of it.
    label : str
        ``w·x = c`` in the model's state names.
    mode : float
        The uncontrollable eigenvalue of ``A`` it came from.

    Examples
    --------
    From ``x̂ = (0.2, 0.2)``, ``t_0 = -0.6``: after 10 steps the reactor is at
    least ``0.6·0.8¹⁰/2`` from ``x̄`` (max norm), whatever the inputs:

    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> plane = lq.invariant_planes(prob, ss).planes[0]
    >>> round(plane.lower_bound([0.2, 0.2], 10, ss.x) / (0.6 * 0.8 ** 10 / 2), 9)
    1.0
    """

    w: np.ndarray
    c: float
    rate: tuple
    label: str
    mode: float
    w_exact: tuple = ()
    c_exact: Fraction = Fraction(0)
    box: tuple = ()
    _exclude = ("w_exact", "c_exact", "box")

    def lower_bound(self, x0, N: int, x_bar, scale=None) -> float:
        r"""A lower bound on :math:`\min \max_i |x_{N,i} - \bar x_i| / s_i` over every admissible input
        sequence (0 if none); ``scale`` :math:`s` defaults to ones (the max norm).

        From :math:`|w^\top (x_N - \bar x)| \ge |t_0| q^N - |w^\top \bar x - c|` and
        :math:`|w^\top \Delta| \le \sum_i |w_i| s_i \max_i |\Delta_i| / s_i`.
        """
        from mpmath import iv

        lo, hi = self.box
        x0 = np.asarray(x0, float)
        if np.any(x0 < lo) or np.any(x0 > hi):
            return 0.0
        t0 = abs(sum(wi * Fraction(float(xi)) for wi, xi in zip(self.w_exact, x0)) - self.c_exact)
        off = abs(sum(wi * Fraction(float(xi)) for wi, xi in zip(self.w_exact, x_bar)) - self.c_exact)
        q = min(abs(self.rate[0]), abs(self.rate[1]))
        sc = [Fraction(1)] * len(self.w_exact) if scale is None else [Fraction(float(v)) for v in scale]
        w1 = sum(abs(wi) * si for wi, si in zip(self.w_exact, sc))
        b = (as_interval(t0) * iv.mpf(q) ** int(N) - as_interval(off)) / as_interval(w1)
        return max(float(b.a), 0.0)

    def first_horizon(self, x0, tol: float, N_max: int, x_bar, scale=None) -> int:
        """The smallest ``N <= N_max`` whose :meth:`lower_bound` is not above ``tol`` (``N_max + 1`` if none).

        The bound decreases geometrically in ``N`` (or not at all when
        ``|q| >= 1``): a guess from logarithms, confirmed by the bound itself.
        """
        def excluded(N):
            return self.lower_bound(x0, N, x_bar, scale) > tol

        q = min(abs(self.rate[0]), abs(self.rate[1]))
        if not excluded(0):
            return 0
        if q >= 1.0:
            return N_max + 1
        b0 = self.lower_bound(x0, 0, x_bar, scale)
        N = int(np.clip(np.floor(np.log(tol / b0) / np.log(q)), 0, N_max + 1))
        while N > 0 and not excluded(N - 1):
            N -= 1
        while N <= N_max and excluded(N):
            N += 1
        return N


@dataclass(frozen=True)
class InvariantPlanes(Result):
    """The hyperplanes proved for a model, and why each other uncontrollable mode was not.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> cert = lq.invariant_planes(prob, lq.solve_steady_state(prob))
    >>> [p.label for p in cert.planes], [round(q, 12) for q in cert.planes[0].rate]   # q = 1 - 0.01u, u in [0, 20]
    (['x_A + x_B = 1'], [0.8, 1.0])
    >>> cert.first_horizon([0.3, 0.6], tol=1e-6, N_max=30, x_bar=[0.5, 0.5])   # none of 0..30
    31
    """

    planes: tuple
    declined: tuple

    def lower_bound(self, x0, N: int, x_bar) -> float:
        """The largest of the planes' lower bounds on the distance to ``x̄`` after ``N`` steps."""
        return max([p.lower_bound(x0, N, x_bar) for p in self.planes], default=0.0)

    def first_horizon(self, x0, tol: float, N_max: int, x_bar, scale=None) -> int:
        """The smallest ``N <= N_max`` not excluded (``lower_bound > tol`` excludes), ``N_max + 1`` if none is left."""
        return max([p.first_horizon(x0, tol, N_max, x_bar, scale) for p in self.planes], default=0)


def invariant_planes(prob: EconomicOCP, steady_state) -> InvariantPlanes:
    r"""Invariant hyperplanes through ``x̄`` of the uncontrollable modes of ``(A, B)``, each proved.

    Parameters
    ----------
    prob : EconomicOCP
    steady_state : SteadyState

    Returns
    -------
    InvariantPlanes

    Notes
    -----
    A real eigenvalue :math:`\mu` of :math:`A` is uncontrollable when
    :math:`w^\top [A - \mu I,\ B] = 0` has a solution :math:`w` (the PBH
    test).  Each such :math:`w`, scaled to a rational vector (a conserved
    quantity has small integer weights), is a candidate.  Its level
    :math:`c` near :math:`w^\top\bar x` is found exactly from two exact
    evaluations of the residual on the plane (affine in :math:`c` for a
    mass balance; the graph's constants count as the doubles they are, so
    a feed of ``0.1`` gives the level ``0.1``, not ``1/10``).  The candidate
    is then proved in two steps:

    1. *Invariance of* :math:`H`: :math:`w^\top f(x, u) = c` for every
       :math:`x \in H` and every :math:`u`.  For a rational ``f`` this is a
       polynomial identity, tested exactly (rational arithmetic) at
       random points of :math:`H` (Schwartz–Zippel: a nonzero polynomial
       of degree :math:`d` vanishes at a random point drawn from a set
       :math:`S` with probability at most :math:`d/|S|`, here
       :math:`|S| > 10^{12}`, at each of 4 points).  Any other operation
       (``exp``, a call of an integrator) declines.  So does a model whose
       doubles break the identity by rounding (``-(0.1 + 0.02)*I`` in one
       row and ``+0.1*I`` … ``+0.02*I`` in others): the message says so.
    2. *A rate*: along the segment from :math:`x` to its projection on
       :math:`H`, :math:`t^+ = q\,t` with :math:`q` a mean of
       :math:`w^\top f_x w / w^\top w`, enclosed by interval arithmetic
       over the state box (with its projection on :math:`H`) and the
       input box, the box split (up to 64 parts) where one enclosure holds
       0.  The model's common subexpressions are merged before the
       derivative, so that mass moved between states (:math:`\mp\beta SI`)
       cancels instead of widening the enclosure.  If the enclosure excludes 0, then
       :math:`|t_N| \ge q_{lo}^N |t_0|` along every admissible trajectory,
       and :math:`|x_N - \bar x|_\infty \ge |t_N|/\|w\|_1`.

    Unbounded boxes, weights that are not small rationals (a state converted
    by 453.59237) and rates that change sign decline; each decline is listed
    with its reason, and the phase-1 problems then decide every state.

    Examples
    --------
    A chain of reactors: the first tank keeps its mass balance, the others
    are fed by it (their sums move with the first's):

    >>> import lqempc as lq
    >>> prob = lq.models.cstr_chain(2)
    >>> [p.label for p in lq.invariant_planes(prob, lq.solve_steady_state(prob)).planes]
    ['x_A0 + x_B0 = 1']
    """
    x, u = ca.SX.sym("x", prob.nx), ca.SX.sym("u", prob.nu)
    A = np.asarray(ca.Function("A", [x, u], [ca.jacobian(prob.f(x, u), x)])(steady_state.x, steady_state.u))
    B = np.asarray(ca.Function("B", [x, u], [ca.jacobian(prob.f(x, u), u)])(steady_state.x, steady_state.u))
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):  # a proof that declines, never one that raises
        return InvariantPlanes((), ("the Jacobians at the steady state are not finite",))
    planes, declined = [], []
    for mu, w in _uncontrollable_left_vectors(A, B):
        what = f"mode {mu:.6g}, w = {np.round(w, 6).tolist()}"
        try:
            we = tuple(_rational(v, "a weight", 1000) for v in w)
            what = f"mode {mu:.6g}, {_label(prob, we, None)}"
            planes.append(_prove(prob, steady_state, we, mu))
        except Unsupported as e:
            declined.append(f"{what}: {e}")
        except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as e:  # the model failed where evaluated
            declined.append(f"{what}: {type(e).__name__}: {str(e).splitlines()[0][:120] if str(e) else ''}")
    return InvariantPlanes(tuple(planes), tuple(declined))


def _uncontrollable_left_vectors(A: np.ndarray, B: np.ndarray):
    """``(μ, w)`` for each real eigenvalue ``μ`` and each vector of a basis of ``{w: wᵀ[A − μI, B] = 0}``."""
    n = A.shape[0]
    scale = max(1.0, float(np.max(np.abs(np.hstack([A, B])))))
    mus = np.linalg.eigvals(A)
    seen: list = []
    for mu in sorted(mus.real[np.abs(mus.imag) <= 1e-9 * scale]):
        if any(abs(mu - m) <= 1e-8 * scale for m in seen):
            continue
        seen.append(mu)
        M = np.hstack([A - mu * np.eye(n), B])
        W = sla.null_space(M.T, rcond=1e-9)
        if W.shape[1] == 0:
            continue
        # reduced row echelon form of the basis: conserved quantities come out with their own weights
        _, _, piv = sla.qr(W.T, pivoting=True)
        R = np.linalg.solve(W.T[:, piv[:W.shape[1]]], W.T)
        for w in R:
            yield float(mu), w / w[np.argmax(np.abs(w))]


def _rational(v: float, what: str, max_den: int) -> Fraction:
    r = Fraction(float(v)).limit_denominator(max_den)
    if abs(float(r) - v) > 1e-8 * max(1.0, abs(v)):
        raise Unsupported(f"{what} {v:.12g} is not a rational with a small denominator")
    return r


def _prove(prob: EconomicOCP, ss, we: tuple, mu: float) -> InvariantPlane:
    """The candidate ``(μ, w)`` proved (or :class:`Unsupported` with the reason)."""
    c = exact_level(prob, we, sum(float(a) * b for a, b in zip(we, ss.x)))
    check_identity(prob, we, c)
    lo, hi = segment_box(prob, we, c)
    rate = rate_enclosure(prob, we, lo, hi)
    return InvariantPlane(np.array([float(a) for a in we]), float(c), rate, _label(prob, we, c), mu, we, c,
                          (lo, hi))


def _label(prob: EconomicOCP, we: tuple, c: Fraction) -> str:
    names = prob.x_names or tuple(f"x{i}" for i in range(prob.nx))
    terms = []
    for a, name in zip(we, names):
        if a == 0:
            continue
        mag = "" if abs(a) == 1 else f"{abs(a)}·"
        terms.append(("− " if a < 0 else "+ ") + mag + name)
    s = " ".join(terms)
    s = s[2:] if s.startswith("+ ") else "−" + s[2:]
    if c is None:
        return s
    return f"{s} = {c if c.denominator <= 1000 else format(float(c), '.6g')}"
