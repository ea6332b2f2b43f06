r"""Units-free coordinates for every verdict: diagonal scaling from the variables' ranges.

A verdict of lqempc (dissipative or not, controllable or not, strictly
complementary or not, convex or not) must not change when a user writes a
state in other units, scales an input, multiplies a constraint row or the
cost by a constant.  Each of those is a diagonal change of variables, so the
checks run on the LQ data in coordinates in which every variable is measured
by its own range, every row by how much it changes over those ranges, and the
cost by how much it changes over them (:func:`scaling_of`,
:meth:`lqempc.LQApproximation.scaled`).  The scaled data are the same
whatever units the user chose, so are the verdicts.

The scales are chosen *equivariantly*: a state measured in millimetres
instead of metres has a range 1000 times larger, and the scaled state is the
same number.  Only a variable that has neither finite bounds, nor a
``sample_box``, nor a nonzero steady-state value falls back to the scale 1;
its verdicts then depend on its units, and the scaling says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.results import Result

__all__ = ["Scaling", "scaling_of", "variable_scales", "row_scales"]


@dataclass(frozen=True)
class Scaling(Result):
    r"""Diagonal scales of states, inputs, constraint rows and cost.

    Attributes
    ----------
    x, u : ndarray
        Scale of each state and input: its bound range, else its
        ``sample_box`` range, else ``|x̄_i|`` (``|ū_i|``), else 1.
    rows : ndarray
        Scale of each row of ``g``: ``max_i |∂g_j/∂z_i| s_i``, its change over
        the variables' ranges to first order (for a bound row the variable's
        scale itself).
    cost : float
        ``max_i |∂ℓ/∂z_i| s_i`` at the steady state: the cost's first-order
        change over the ranges (else, where that is below 1e-8 of the
        curvature's change ``max_ij |∂²L/∂z_i∂z_j| s_i s_j``, as at an
        interior optimum of a tracking cost with a round-off gradient, the
        curvature's; else 1).
    source : tuple of str
        Per variable ``"bounds"``, ``"sample_box"``, ``"value"`` or
        ``"unit"`` (the one case in which units matter).

    Notes
    -----
    In scaled coordinates :math:`\tilde x = S_x^{-1} x`,
    :math:`\tilde u = S_u^{-1} u`, :math:`\tilde\ell = \ell / c`,
    :math:`\tilde g = R^{-1} g`, the LQ data become

    .. math:: \tilde A = S_x^{-1} A S_x,\; \tilde B = S_x^{-1} B S_u,\;
              \tilde W = S W S / c,\; \tilde w = S w / c,\;
              \tilde C = R^{-1} C S_x,\; \tilde D = R^{-1} D S_u,\;
              \tilde\lambda = S_x \lambda / c,\; \tilde\mu = R \mu / c,

    with :math:`S = \operatorname{diag}(S_x, S_u)`; the steady-state
    conditions hold in the same form.  A storage :math:`\tilde P` found in
    scaled coordinates is :math:`P = c\, S_x^{-1} \tilde P S_x^{-1}`.
    """

    x: np.ndarray
    u: np.ndarray
    rows: np.ndarray
    cost: float
    source: tuple = ()

    @property
    def z(self) -> np.ndarray:
        return np.concatenate([self.x, self.u])

    @property
    def unit_dependent(self) -> list:
        """Indices of the variables of ``z`` whose scale fell back to 1."""
        return [i for i, s in enumerate(self.source) if s == "unit"]


def variable_scales(lb: np.ndarray, ub: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray,
                    value: np.ndarray) -> tuple[np.ndarray, tuple]:
    """Per variable: bound range, else sample-box range, else ``|value|``, else 1 (and which)."""
    span = ub - lb
    box = box_hi - box_lo
    out, src = np.ones(span.size), []
    for i in range(span.size):
        if np.isfinite(span[i]) and span[i] > 0:
            out[i], s = span[i], "bounds"
        elif np.isfinite(box[i]) and box[i] > 0:
            out[i], s = box[i], "sample_box"
        elif np.isfinite(value[i]) and abs(value[i]) > 0:
            out[i], s = abs(value[i]), "value"
        else:
            s = "unit"
        src.append(s)
    return out, tuple(src)


def row_scales(G: np.ndarray, sz: np.ndarray) -> np.ndarray:
    """Each row's scale ``max_i |G_ji| s_i``: its change over the variables' ranges to first order (1 where 0)."""
    rows = np.max(np.abs(G) * sz, axis=1) if G.size else np.zeros(G.shape[0])
    return np.where(rows > 0, rows, 1.0)


def scaling_of(prob, lqa) -> Scaling:
    """The :class:`Scaling` of a model at its LQ data (rows and cost from the Jacobians there).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> sc = lq.linearize(prob, lq.solve_steady_state(prob)).scaling
    >>> sc.x.tolist(), sc.u.tolist(), sc.source
    ([1.0, 1.0], [20.0], ('bounds', 'bounds', 'bounds'))
    """
    nx = prob.nx
    lb = np.concatenate([prob.x_lb, prob.u_lb])
    ub = np.concatenate([prob.x_ub, prob.u_ub])
    blo, bhi = prob.sample_bounds
    sz, src = variable_scales(lb, ub, blo, bhi, np.concatenate([lqa.x_bar, lqa.u_bar]))
    rows = row_scales(np.hstack([lqa.C, lqa.D]), sz)
    c = float(np.max(np.abs(lqa.w) * sz, initial=0.0))
    curvature = float(np.max(np.abs(lqa.W) * np.outer(sz, sz), initial=0.0))
    if not c > 1e-8 * curvature:  # a gradient of round-off size (an interior optimum of a tracking cost)
        c = curvature
    if not (c > 0 and np.isfinite(c)):
        c = 1.0
    return Scaling(x=sz[:nx].copy(), u=sz[nx:].copy(), rows=rows, cost=c, source=src)
