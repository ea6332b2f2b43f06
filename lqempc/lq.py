"""The LQ approximation of the OCP at the SOP optimum: the paper's LQ-OCP, equation (8)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import casadi as ca
import numpy as np

from .exceptions import ModelError
from .problem import EconomicOCP, Scheme, as_scheme
from .scaling import Scaling, scaling_of
from .steady_state import SteadyState

__all__ = ["LQApproximation", "linearize"]


@dataclass(frozen=True, eq=False)
class LQApproximation:
    """Data of the LQ-OCP (the paper's equation (8)) in deviation coordinates.

    Attributes
    ----------
    A, B : ndarray
        ``f_x``, ``f_u`` at ``(x̄, ū)``.
    C, D : ndarray
        ``g_x``, ``g_u`` of the stacked constraint function (bounds first).
    Q, S, R : ndarray
        Blocks of ``W = ∇²_{zz} L̄`` (Hessian of the SOP Lagrangian).
    q, r : ndarray
        ``ℓ_x``, ``ℓ_u``; ``w = [q; r]``.
    g_bar : ndarray
        ``g(x̄, ū)``; the path constraints read ``C Δx + D Δu + g_bar <= 0``.
    x_bar, u_bar, lam_bar, mu_bar : ndarray
        The expansion point (SOP primal-dual optimum).
    nx, nu : int
    name : str
        Name of the model it came from.
    h_rows : int
        Number of rows of ``g`` that come from the user's ``h`` (the last ones).
    scaling : Scaling or None
        The units-free coordinates of the verdicts (:mod:`lqempc.scaling`);
        ``None`` for data already scaled.
    derivative_rtol : float
        Relative accuracy of the derivatives (:attr:`EconomicOCP.derivative_rtol`: zero for exact
        AD, the integrator's tolerance for an adaptive one); rank decisions (controllability, the
        terminal constraint's propagation) do not count singular values below it.

    Storages and recursions computed for this data are found again through
    :mod:`lqempc.cache`, so every analysis of the same data reuses them.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> lqa.nx, lqa.nu, lqa.W.shape
    (2, 1, (3, 3))
    >>> print(np.round(np.linalg.eigvalsh(lqa.W), 3))     # indefinite: an economic cost
    [-0.905  0.     1.105]
    >>> lqa.active_rows()                                 # interior optimum
    array([], dtype=int64)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    S: np.ndarray
    R: np.ndarray
    q: np.ndarray
    r: np.ndarray
    g_bar: np.ndarray
    x_bar: np.ndarray
    u_bar: np.ndarray
    lam_bar: np.ndarray
    mu_bar: np.ndarray
    name: str = "model"
    h_rows: int = 0
    scaling: Optional[Scaling] = field(default=None, repr=False, compare=False)
    derivative_rtol: float = 0.0

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    @property
    def W(self) -> np.ndarray:
        """``[[Q, S], [Sᵀ, R]]``."""
        return np.block([[self.Q, self.S], [self.S.T, self.R]])

    @property
    def w(self) -> np.ndarray:
        """``[q; r]``."""
        return np.concatenate([self.q, self.r])

    def scaled(self) -> "LQApproximation":
        """The same data in units-free coordinates (:mod:`lqempc.scaling`), on which every verdict is decided.

        Examples
        --------
        >>> import numpy as np
        >>> import lqempc as lq
        >>> prob = lq.models.cstr()
        >>> lqs = lq.linearize(prob, lq.solve_steady_state(prob)).scaled()
        >>> print(np.round(lqs.B, 3))          # u measured by its range [0, 20]
        [[ 0.1]
         [-0.1]]
        """
        if self.scaling is None:
            return self
        from .cache import cached

        return cached(self, "scaled", lambda: _scaled(self), "ScaledLQ")

    def to_statespace(self, dt=None, C=None, D=None):
        """The linearisation as a ``control.StateSpace(A, B, C, D, dt)`` (:func:`lqempc.interop.to_statespace`).

        Examples
        --------
        >>> import lqempc as lq
        >>> prob = lq.models.cstr()
        >>> sys = lq.linearize(prob, lq.solve_steady_state(prob)).to_statespace(dt=0.1)
        >>> sys.nstates, sys.ninputs, sys.dt
        (2, 1, 0.1)
        """
        from .interop import to_statespace

        return to_statespace(self, dt=dt, C=C, D=D)

    def active_rows(self, tol: float = 1e-6) -> np.ndarray:
        """Rows of ``g`` active at the expansion point, decided in scaled coordinates.

        Active when the scaled row (its value over its change across the
        variables' ranges, :mod:`lqempc.scaling`) satisfies ``g̃_j >= -tol``,
        or ``g̃_j >= -100·tol`` with a scaled multiplier ``μ̃_j >= 1e-8``: an
        interior-point solver stops at a distance of order ``√tol`` from a
        weakly active bound.  The decision does not depend on the units of a
        variable, a row or the cost.
        """
        s = self.scaled()
        fin = np.isfinite(s.g_bar)
        g = np.where(fin, s.g_bar, -np.inf)
        near = g >= -tol
        weak = (g >= -100 * tol) & (s.mu_bar >= 1e-8)
        return np.nonzero(fin & (near | weak))[0]

    def strictly_complementary(self, rows=None, tol: float = 1e-3) -> bool:
        """Every active row has a multiplier that matters: the scaled ``μ̃_j > tol``.

        ``μ̃_j = μ̄_j r_j / c`` (``r_j`` the row's change over the variables'
        ranges, ``c`` the cost's) is the share of the cost scale that the
        constraint carries, so the test does not depend on the units of a
        variable, a row or the cost.  The default ``tol`` sits above the
        ``√(solver tol)`` level that an interior-point solver leaves on a
        weakly active row.
        """
        rows = self.active_rows() if rows is None else np.asarray(rows, int)
        return bool(np.all(self.scaled().mu_bar[rows] > tol))

    def terminal_cost(self, scheme: "Scheme | str") -> tuple[np.ndarray, np.ndarray]:
        """``(P_N, p_N) = (V_f,xx, V_f,x)`` of a scheme: zero, or ``(0, λ̄)`` for (iii)."""
        s = as_scheme(scheme)
        PN = np.zeros((self.nx, self.nx))
        pN = self.lam_bar.copy() if s is Scheme.LINEAR_PENALTY else np.zeros(self.nx)
        return PN, pN


def linearize(prob: EconomicOCP, steady_state: SteadyState) -> LQApproximation:
    r"""Jacobians and Lagrangian Hessian at the SOP optimum, by CasADi's AD.

    Parameters
    ----------
    prob : EconomicOCP
    steady_state : SteadyState
        Must be a successful solve.

    Returns
    -------
    LQApproximation
        The same object for repeated calls with the same model and steady
        state (:mod:`lqempc.cache`), so that storages computed for it are reused.

    Notes
    -----
    With :math:`z = [x; u]` and
    :math:`\bar L(z, \lambda, \mu) = \ell(z) + \lambda^\top (f(z) - x) + \mu^\top g(z)`
    (the paper's eq. (7)), the data of the LQ-OCP, eq. (8), are at :math:`\bar z`:

    .. math:: A = f_x,\quad B = f_u,\quad C = g_x,\quad D = g_u,\quad
              W = \nabla^2_{zz} \bar L(\bar z, \bar\lambda, \bar\mu),\quad
              q = \ell_x,\quad r = \ell_u.

    The bound rows of :math:`g` are linear, so only :math:`\ell`, :math:`f`
    and :math:`h` contribute to :math:`W`.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> print(np.round(lqa.A, 4))
    [[0.76 0.  ]
     [0.12 0.88]]
    >>> print(np.round(lqa.B, 4))
    [[ 0.005]
     [-0.005]]
    """
    if not steady_state.success:
        raise ModelError(
            f"cannot linearize at a failed steady-state solve ({steady_state.status})"
        )
    from .cache import cached, make_key

    return cached(prob, make_key("LQApproximation", steady_state=steady_state),
                  lambda: _linearize(prob, steady_state), "LQApproximation")


def _linearize(prob: EconomicOCP, steady_state: SteadyState) -> LQApproximation:
    nx, nu = prob.nx, prob.nu
    zb = np.concatenate([steady_state.x, steady_state.u])
    if prob.evaluation == "compose":
        J, G, H, grad, gb = _composed_data(prob, steady_state)
    else:
        z = ca.SX.sym("z", nx + nu)
        lam = ca.SX.sym("lam", nx)
        mu = ca.SX.sym("mu", prob.ng)
        x, u = z[:nx], z[nx:]
        ell = prob.ell(x, u)
        fx = prob.f(x, u)
        g = prob.g(x, u)
        Lbar = ell + ca.dot(lam, fx - x) + ca.dot(mu, g)
        fun = ca.Function(
            "lq", [z, lam, mu],
            [ca.jacobian(fx, z), ca.jacobian(g, z), ca.hessian(Lbar, z)[0], ca.gradient(ell, z), g],
        )
        J, G, H, grad, gb = (np.array(v, dtype=float) for v in fun(zb, steady_state.lam, steady_state.mu))
    H = 0.5 * (H + H.T)
    grad = grad.reshape(-1)
    lqa = LQApproximation(
        A=J[:, :nx], B=J[:, nx:], C=G[:, :nx], D=G[:, nx:],
        Q=H[:nx, :nx], S=H[:nx, nx:], R=H[nx:, nx:], q=grad[:nx], r=grad[nx:],
        g_bar=gb.reshape(-1), x_bar=steady_state.x.copy(), u_bar=steady_state.u.copy(),
        lam_bar=steady_state.lam.copy(), mu_bar=steady_state.mu.copy(), name=prob.name,
        h_rows=prob.nh, derivative_rtol=prob.derivative_rtol,
    )
    return replace(lqa, scaling=scaling_of(prob, lqa))


def _composed_data(prob: EconomicOCP, ss: SteadyState) -> tuple:
    """``[A B]``, ``[C D]``, ``W``, ``(q, r)`` and ``ḡ`` of a composed model: ``f`` and ``ℓ`` from its stage
    evaluator (:mod:`lqempc.evaluation`), the rows ``g`` (bounds and ``h``, small) in SX."""
    from .evaluation import stages_of

    nx, nu = prob.nx, prob.nu
    mu_h = ss.mu[prob.ng - prob.nh:]
    d = stages_of(prob).second(ss.x[None, :], ss.u[None, :], ss.lam[None, :], mu_h[None, :])
    z = ca.SX.sym("z", nx + nu)
    g = prob.g(z[:nx], z[nx:])
    G, gb = (np.array(v, float) for v in ca.Function("lq_rows", [z], [ca.jacobian(g, z), g])(
        np.concatenate([ss.x, ss.u])))
    return d.J[0], G, d.H[0], d.G[0], gb


def _scaled(lqa: LQApproximation) -> LQApproximation:
    """``lqa`` in the coordinates of its :class:`Scaling` (see :mod:`lqempc.scaling`, Notes)."""
    sc = lqa.scaling
    nx = lqa.nx
    sx, su, r, c = sc.x, sc.u, sc.rows, sc.cost
    sz = sc.z
    W = lqa.W * np.outer(sz, sz) / c
    w = lqa.w * sz / c
    with np.errstate(invalid="ignore"):  # infinite bounds stay infinite
        g_bar = lqa.g_bar / r
    return LQApproximation(
        A=lqa.A * sx[None, :] / sx[:, None], B=lqa.B * su[None, :] / sx[:, None],
        C=lqa.C * sx[None, :] / r[:, None], D=lqa.D * su[None, :] / r[:, None],
        Q=W[:nx, :nx], S=W[:nx, nx:], R=W[nx:, nx:], q=w[:nx], r=w[nx:], g_bar=g_bar,
        x_bar=lqa.x_bar / sx, u_bar=lqa.u_bar / su, lam_bar=lqa.lam_bar * sx / c, mu_bar=lqa.mu_bar * r / c,
        name=lqa.name, h_rows=lqa.h_rows, scaling=None, derivative_rtol=lqa.derivative_rtol)


def lq_model(lqa: LQApproximation) -> EconomicOCP:
    r"""The LQ-OCP's model as an :class:`EconomicOCP` in absolute coordinates.

    Notes
    -----
    In absolute coordinates, with :math:`\Delta z = z - \bar z`,

    .. math:: f(x,u) = \bar x + A\Delta x + B\Delta u, \qquad
              \ell(x,u) = \tfrac12 \Delta z^\top W \Delta z + w^\top \Delta z, \qquad
              h(x,u) = \bar g_h + C_h \Delta x + D_h \Delta u

    for the user-constraint rows; the box bounds are those of the original
    model (the bound rows of :math:`g` are linear already).  Its
    Euler–Lagrange equations are those of the LQ-OCP, so
    :func:`lqempc.euler_lagrange_residuals` checks LQ solutions too, and
    :func:`lqempc.solve_ocp` on it gives an independent (Ipopt) solution of
    the LQ-OCP.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> lqa = lq.linearize(prob, ss)
    >>> m = lq.lq_model(lqa)
    >>> m.name
    'LQ(cstr)'

    Ipopt on this model solves the LQ-OCP independently of OSQP:

    >>> a = lq.solve_ocp(m, [0.3, 0.6], 10, "iii", steady_state=ss, method="ipopt")
    >>> b = lq.solve_lq_ocp(lqa, [0.3, 0.6], 10, "iii", method="clarabel")
    >>> bool(np.max(np.abs(a.u - b.u)) < 1e-6)
    True
    """
    nx, nu, nh = lqa.nx, lqa.nu, lqa.h_rows
    A, B, W, w = lqa.A, lqa.B, lqa.W, lqa.w
    xb, ub = lqa.x_bar, lqa.u_bar
    Ch, Dh, gh = lqa.C[lqa.C.shape[0] - nh:], lqa.D[lqa.D.shape[0] - nh:], lqa.g_bar[lqa.g_bar.size - nh:]
    ng_b = 2 * nx + 2 * nu
    # recover the bounds from the bound rows: row x<=ub reads Δx + (x̄ - ub) <= 0
    xub = xb - lqa.g_bar[:nx]
    xlb = xb + lqa.g_bar[nx:2 * nx]
    uub = ub - lqa.g_bar[2 * nx:2 * nx + nu]
    ulb = ub + lqa.g_bar[2 * nx + nu:ng_b]

    def dynamics(x, u):
        return xb + ca.mtimes(A, x - xb) + ca.mtimes(B, u - ub)

    def stage_cost(x, u):
        dz = ca.vertcat(x - xb, u - ub)
        return 0.5 * ca.mtimes([dz.T, W, dz]) + ca.mtimes(w.reshape(1, -1), dz)

    def cons(x, u):
        return gh + ca.mtimes(Ch, x - xb) + ca.mtimes(Dh, u - ub)

    return EconomicOCP(dynamics, stage_cost, nx, nu, x_bounds=(xlb, xub), u_bounds=(ulb, uub),
                       constraints=cons if nh else None, name=f"LQ({lqa.name})")
