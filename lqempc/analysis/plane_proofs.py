r"""The two proofs behind an invariant hyperplane (:mod:`lqempc.analysis.invariant_planes`): its exact level and
identity, and an enclosure of its rate away from 0.

Both work on the model's own SX graph: exactly in rationals (the graph's
double constants taken as the rationals they are), and in intervals with
outward rounding (:mod:`lqempc.core.sx_eval`).
"""

from __future__ import annotations

import random
from fractions import Fraction

import casadi as ca
import numpy as np

from ..model.problem import EconomicOCP
from ..core.sx_eval import Unsupported, exact, interval

__all__ = ["IDENTITY_POINTS", "RATE_BOXES", "exact_level", "check_identity", "segment_box", "rate_enclosure",
           "as_interval"]

#: random points of the exact identity test (Schwartz–Zippel)
IDENTITY_POINTS = 4
#: sub-boxes the rate's enclosure may be split into before the proof gives up
RATE_BOXES = 64


def as_interval(r: Fraction):
    """The rational ``r`` as a (tight) interval."""
    from mpmath import iv

    return iv.mpf(r.numerator) / iv.mpf(r.denominator)


def _point_on_plane(rng, we: tuple, c: Fraction) -> list:
    """A random rational point of ``wᵀx = c`` (its largest weight's coordinate solved for)."""
    j = max(range(len(we)), key=lambda i: abs(we[i]))
    x = [Fraction(rng.randint(-10 ** 7, 10 ** 7), rng.randint(1, 10 ** 6)) for _ in we]
    x[j] = (c - sum(a * b for i, (a, b) in enumerate(zip(we, x)) if i != j)) / we[j]
    return x


def _residual(prob: EconomicOCP, we: tuple, c: Fraction, x: list, u: list) -> Fraction:
    return sum(a * b for a, b in zip(we, exact(prob.f, [x, u])[0])) - c


def exact_level(prob: EconomicOCP, we: tuple, c_near: float) -> Fraction:
    """The level ``c`` of the invariant plane ``wᵀx = c`` near ``wᵀx̄``, exactly.

    For a fixed ``(x, u)`` direction the residual ``r(c) = wᵀf(x(c), u) − c`` on
    the plane of level ``c`` is affine in ``c`` wherever ``f`` is affine along
    ``w`` (mass balances); two exact evaluations give its root, which is the
    level with the graph's own constants (``0.1`` as the double it is, not
    ``1/10``).  The identity test decides whether it holds everywhere.
    """
    rng = random.Random(1)
    c0 = Fraction(c_near).limit_denominator(10 ** 6)
    c1 = c0 + Fraction(1, 97)
    probe, u = _point_on_plane(rng, we, Fraction(0)), [Fraction(rng.randint(1, 10 ** 6), 10 ** 6)
                                                       for _ in range(prob.nu)]
    j = max(range(len(we)), key=lambda i: abs(we[i]))

    def r(c):
        x = list(probe)
        x[j] += c / we[j]  # the probe moved along e_j onto the level c
        return _residual(prob, we, c, x, u)

    r0, r1 = r(c0), r(c1)
    if r0 == 0:
        return c0
    if r1 == r0:
        raise Unsupported("f keeps no plane wᵀx = c: the residual on it does not depend on c (the mode is "
                          "uncontrollable only to first order)")
    c = c0 - r0 * (c1 - c0) / (r1 - r0)
    if abs(float(c) - c_near) > 1e-6 * max(1.0, abs(c_near)):
        raise Unsupported(f"f keeps no plane wᵀx = c with c near wᵀx̄ = {c_near:.6g} (the mode is uncontrollable "
                          "only to first order)")
    return c


def check_identity(prob: EconomicOCP, we: tuple, c: Fraction) -> None:
    """``wᵀ f(x, u) = c`` exactly at random rational points ``x`` of the plane and ``u`` (Schwartz–Zippel)."""
    rng = random.Random(0)
    for _ in range(IDENTITY_POINTS):
        x = _point_on_plane(rng, we, c)
        u = [Fraction(rng.randint(-10 ** 7, 10 ** 7), rng.randint(1, 10 ** 6)) for _ in range(prob.nu)]
        res = _residual(prob, we, c, x, u)
        if res != 0:
            scale = max(1.0, float(max(abs(v) for v in x + u)))
            rel = abs(float(res)) / scale
            if rel < 1e-12:
                raise Unsupported(f"f keeps the plane only up to the rounding of its constants (residual "
                                  f"{float(res):.2g} at a point of size {scale:.2g}): not proved; in doubles "
                                  "(0.1 + 0.02)·I is not 0.1·I + 0.02·I, so write such terms apart")
            raise Unsupported("f does not keep the plane (the mode is uncontrollable only to first order)")


def segment_box(prob: EconomicOCP, we: tuple, c: Fraction) -> tuple:
    """The state box joined with its projection on the plane (it holds every segment from a state to the plane)."""
    from mpmath import iv

    lo, hi = np.asarray(prob.x_lb, float), np.asarray(prob.x_ub, float)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(np.isfinite(prob.u_lb))
            and np.all(np.isfinite(prob.u_ub))):
        raise Unsupported("the state or input box is unbounded")
    X = [iv.mpf([a, b]) for a, b in zip(lo, hi)]
    ww = sum(a * a for a in we)
    t = sum((as_interval(a) * xi for a, xi in zip(we, X)), iv.mpf(0)) - as_interval(c)
    P = [xi - as_interval(a / ww) * t for a, xi in zip(we, X)]
    return (np.minimum(lo, [float(p.a) for p in P]), np.maximum(hi, [float(p.b) for p in P]))


def _rate_function(prob: EconomicOCP, we: tuple) -> ca.Function:
    """``wᵀ f_x w`` as one SX expression: with dyadic weights (exact doubles) CasADi's AD cancels the
    terms that move mass between states (``−βSI`` and ``+βSI``), which an enclosure entry by entry
    would count twice."""
    x, u = ca.SX.sym("x", prob.nx), ca.SX.sym("u", prob.nu)
    if all(Fraction(float(a)) == a for a in we):
        w = ca.DM([float(a) for a in we])  # common subexpressions merged first: the model builds βSI twice
        return ca.Function("rate", [x, u], [ca.dot(ca.gradient(ca.dot(w, ca.cse(prob.f(x, u))), x), w)])
    w = ca.SX.sym("w", prob.nx)
    return ca.Function("rate", [x, u, w], [ca.dot(ca.mtimes(ca.jacobian(prob.f(x, u), x), w), w)])


def rate_enclosure(prob: EconomicOCP, we: tuple, lo, hi) -> tuple:
    """An enclosure of ``q = wᵀ f_x w / wᵀw`` over the box and the input box that excludes 0, splitting the
    box (up to :data:`RATE_BOXES` parts) where one enclosure is too wide; :class:`Unsupported` otherwise."""
    from mpmath import iv

    F = _rate_function(prob, we)
    ww = as_interval(sum(a * a for a in we))
    wi = [as_interval(a) for a in we]

    def enclose(box):
        ins = [[iv.mpf([a, b]) for a, b in zip(box[0][:prob.nx], box[1][:prob.nx])],
               [iv.mpf([a, b]) for a, b in zip(box[0][prob.nx:], box[1][prob.nx:])]]
        return interval(F, ins + ([wi] if F.n_in() == 3 else []))[0][0] / ww

    lo_z, hi_z = np.concatenate([lo, prob.u_lb]), np.concatenate([hi, prob.u_ub])
    width = np.maximum(hi_z - lo_z, 1e-300)
    leaves, todo = [], [((lo_z, hi_z), enclose((lo_z, hi_z)))]
    while todo:
        box, q = todo.pop()
        if 0 not in q:
            leaves.append(q)
            continue
        if len(leaves) + len(todo) + 2 > RATE_BOXES:
            raise Unsupported(_rate_failure(prob, F, we, lo_z, hi_z, q))
        i = int(np.argmax((box[1] - box[0]) / width))  # split the widest side (relative to the box)
        mid = 0.5 * (box[0][i] + box[1][i])
        left_hi, right_lo = box[1].copy(), box[0].copy()
        left_hi[i], right_lo[i] = mid, mid
        todo += [((box[0], left_hi), enclose((box[0], left_hi))), ((right_lo, box[1]), enclose((right_lo, box[1])))]
    qlo, qhi = min(float(q.a) for q in leaves), max(float(q.b) for q in leaves)
    if qlo <= 0.0 <= qhi:  # positive on some parts, negative on others: q changes sign
        raise Unsupported(_rate_failure(prob, F, we, lo_z, hi_z, iv.mpf([qlo, qhi])))
    return (qlo, qhi)


def _rate_failure(prob: EconomicOCP, F: ca.Function, we: tuple, lo_z, hi_z, q) -> str:
    """Why the rate could not be kept away from 0: a sign change at sampled points, or a wide enclosure."""
    rng = np.random.default_rng(0)
    Z = np.vstack([lo_z, hi_z, rng.uniform(lo_z, hi_z, (256, lo_z.size))])
    extra = [np.array([float(a) for a in we])] if F.n_in() == 3 else []
    vals = [float(F(z[:prob.nx], z[prob.nx:], *extra)) for z in Z]
    if min(vals) <= 0.0 <= max(vals):
        k = int(np.argmin(np.abs(vals)))
        return (f"the rate wᵀf_x w/wᵀw changes sign on the box (≈ {vals[k] / sum(float(a) ** 2 for a in we):.3g} at "
                f"(x, u) = {np.round(Z[k], 4).tolist()}): the inputs may move a state onto the plane")
    return (f"the rate wᵀf_x w/wᵀw could not be enclosed away from 0 ([{float(q.a):.4g}, {float(q.b):.4g}] "
            f"after {RATE_BOXES} sub-boxes), although it kept one sign at 258 sampled points")
