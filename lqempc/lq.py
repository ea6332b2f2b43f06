"""The LQ approximation of the OCP at the SOP optimum (eq. lqr_ocp)."""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .exceptions import ModelError
from .problem import EconomicOCP, Scheme, as_scheme
from .steady_state import SteadyState

__all__ = ["LQApproximation", "linearize"]


@dataclass(frozen=True, eq=False)
class LQApproximation:
    """Data of the LQ-OCP (eq. lqr_ocp) in deviation coordinates.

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

    Storages computed for this data (:func:`lqempc.dissipativity.storage_for`)
    are kept on the object, so every analysis of the same data reuses them.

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
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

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

    def _mu_scale(self) -> float:
        return max(1.0, float(np.max(np.abs(self.lam_bar), initial=0.0)),
                   float(np.max(np.abs(self.w), initial=0.0)))

    def active_rows(self, tol: float = 1e-6) -> np.ndarray:
        """Rows of ``g`` active at the expansion point.

        Active when ``ḡ_j >= -tol·s_j`` with ``s_j = max(1, |z̄_j|)`` (``z̄_j``
        the bounded variable's value for a bound row, so the test is relative
        to the bound's size; 1 for rows of ``h``), or when
        ``ḡ_j >= -100·tol·s_j`` with a multiplier above the level of inactive
        rows (``μ̄_j >= 1e-8·max(1, ‖λ̄‖∞, ‖w‖∞)``): an interior-point solver
        stops at a distance of order ``√tol`` from a weakly active bound.
        """
        zvals = np.concatenate([self.x_bar, self.x_bar, self.u_bar, self.u_bar, np.zeros(self.h_rows)])
        scale = np.maximum(1.0, np.abs(zvals))
        fin = np.isfinite(self.g_bar)
        g = np.where(fin, self.g_bar, -np.inf)
        near = g >= -tol * scale
        weak = (g >= -100 * tol * scale) & (self.mu_bar >= 1e-8 * self._mu_scale())
        return np.nonzero(fin & (near | weak))[0]

    def _spans(self) -> np.ndarray:
        """Range of each variable of ``z``: its bound span where finite, else ``max(1, |z̄|)``."""
        nx, nu = self.nx, self.nu
        g = self.g_bar
        zb = np.concatenate([self.x_bar, self.u_bar])
        ub = zb - np.concatenate([g[:nx], g[2 * nx:2 * nx + nu]])
        lb = zb + np.concatenate([g[nx:2 * nx], g[2 * nx + nu:2 * nx + 2 * nu]])
        span = ub - lb
        return np.where(np.isfinite(span) & (span > 0), span, np.maximum(1.0, np.abs(zb)))

    def strictly_complementary(self, rows=None, tol: float = 1e-3) -> bool:
        """Every active row has a multiplier that matters: ``μ̄_j s_j > tol·c``.

        ``s_j`` is the range of the bounded variable (1 for rows of ``h``) and
        ``c = max_i |w_i| s_i`` the cost change over the variables' ranges, so
        the test does not depend on the units of a variable.  The default
        ``tol`` sits above the ``√(solver tol)`` level that an interior-point
        solver leaves on a weakly active row.
        """
        rows = self.active_rows() if rows is None else np.asarray(rows, int)
        nx = self.nx
        spans = self._spans()
        row_span = np.concatenate([spans[:nx], spans[:nx], spans[nx:], spans[nx:], np.ones(self.h_rows)])
        c = max(float(np.max(np.abs(self.w) * spans, initial=0.0)), 1e-12)
        return bool(np.all(self.mu_bar[rows] * row_span[rows] > tol * c))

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
    (paper, eq. lqr_ocp), at :math:`\bar z`:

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
    from .cache import cached, steady_state_key

    return cached(prob, steady_state_key(steady_state), lambda: _linearize(prob, steady_state), "LQApproximation")


def _linearize(prob: EconomicOCP, steady_state: SteadyState) -> LQApproximation:
    nx, nu = prob.nx, prob.nu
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
    zb = np.concatenate([steady_state.x, steady_state.u])
    J, G, H, grad, gb = (np.array(v, dtype=float) for v in fun(zb, steady_state.lam, steady_state.mu))
    H = 0.5 * (H + H.T)
    grad = grad.reshape(-1)
    return LQApproximation(
        A=J[:, :nx], B=J[:, nx:], C=G[:, :nx], D=G[:, nx:],
        Q=H[:nx, :nx], S=H[:nx, nx:], R=H[nx:, nx:], q=grad[:nx], r=grad[nx:],
        g_bar=gb.reshape(-1), x_bar=steady_state.x.copy(), u_bar=steady_state.u.copy(),
        lam_bar=steady_state.lam.copy(), mu_bar=steady_state.mu.copy(), name=prob.name,
        h_rows=prob.nh,
    )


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
    >>> b = lq.solve_lq_ocp(lqa, [0.3, 0.6], 10, "iii", solver="clarabel")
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
