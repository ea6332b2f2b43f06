"""The model's second-order expansion at a steady state: the data of the paper's LQ-OCP, equation (8).

:class:`LQApproximation` holds the Jacobians of the dynamics and the rows and the Hessian of the steady-state
Lagrangian at ``(x̄, ū, λ̄, μ̄)``, in deviation coordinates, with its units-free form and its active rows.  It
lives in the model layer because the SOP's polish (:mod:`lqempc.steady.sop`) decides its active set on these
data; :func:`lqempc.linearize` (:mod:`lqempc.lq.approximation`) builds and caches them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Optional, Union

import casadi as ca
import numpy as np

from ..exceptions import ModelError
from .problem import Scheme, as_scheme
from .scaling import Scaling, scaling_of

if TYPE_CHECKING:  # annotations only: the steady state is a layer above
    from ..steady.sop import SteadyState
    from .problem import EconomicOCP

__all__ = ["LQApproximation", "expand", "to_statespace"]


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
        The units-free coordinates of the verdicts (:mod:`lqempc.model.scaling`);
        ``None`` for data already scaled.
    derivative_rtol : float
        Relative accuracy of the derivatives (:attr:`EconomicOCP.derivative_rtol`: zero for exact
        AD, the integrator's tolerance for an adaptive one); rank decisions (controllability, the
        terminal constraint's propagation) do not count singular values below it.

    Storages and recursions computed for this data are found again through
    :mod:`lqempc.core.cache`, so every analysis of the same data reuses them.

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
        """The same data in units-free coordinates (:mod:`lqempc.model.scaling`), on which every verdict is decided.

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
        from ..core.cache import cached

        return cached(self, "scaled", lambda: _scaled(self), "ScaledLQ")

    def to_statespace(self, dt=None, C=None, D=None):
        """The linearisation as a ``control.StateSpace(A, B, C, D, dt)`` (:func:`lqempc.interop.to_statespace`, defined in this module).

        Examples
        --------
        >>> import lqempc as lq
        >>> prob = lq.models.cstr()
        >>> sys = lq.linearize(prob, lq.solve_steady_state(prob)).to_statespace(dt=0.1)
        >>> sys.nstates, sys.ninputs, sys.dt
        (2, 1, 0.1)
        """
        return to_statespace(self, dt=dt, C=C, D=D)

    def active_rows(self, tol: float = 1e-6) -> np.ndarray:
        """Rows of ``g`` active at the expansion point, decided in scaled coordinates.

        Active when the scaled row (its value over its change across the
        variables' ranges, :mod:`lqempc.model.scaling`) satisfies ``g̃_j >= -tol``,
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


def expand(prob: "EconomicOCP", steady_state: "SteadyState") -> LQApproximation:
    """The LQ data at a steady state, computed (uncached: :func:`lqempc.linearize` caches it); the SOP's polish
    decides its active set on them."""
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


def _composed_data(prob: "EconomicOCP", ss: "SteadyState") -> tuple:
    """``[A B]``, ``[C D]``, ``W``, ``(q, r)`` and ``ḡ`` of a composed model: ``f`` and ``ℓ`` from its stage
    evaluator (:mod:`lqempc.model.evaluation`), the rows ``g`` (bounds and ``h``, small) in SX."""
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
    """``lqa`` in the coordinates of its :class:`Scaling` (see :mod:`lqempc.model.scaling`, Notes)."""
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


def to_statespace(lqa: LQApproximation, dt: Union[float, bool, None] = None, C=None, D=None):
    r"""The LQ approximation's linear model as a discrete-time ``control.StateSpace``.

    Parameters
    ----------
    lqa : LQApproximation
        From :func:`lqempc.linearize` (or its :meth:`~lqempc.LQApproximation.scaled` data).
    dt : float or True, optional
        Sampling time: pass the model's (``prob.continuous["h"]`` for a
        sampled ODE) when it is known; default ``True``, python-control's
        "discrete time, sampling time unspecified".
    C, D : array_like, optional
        Output matrices; default ``C = I`` (every state measured), ``D = 0``.

    Returns
    -------
    control.StateSpace
        ``Δx⁺ = A Δx + B Δu``, ``y = C Δx + D Δu`` in deviations from ``(x̄, ū)``.

    Notes
    -----
    Only ``(A, B) = (f_x, f_u)`` at the steady state enter; the economic
    cost's Hessian ``W`` is indefinite in general, so python-control's
    ``dlqr`` applies to it only where ``W ⪰ 0`` (then scheme (iii)'s
    receding-horizon gain tends to ``-K_dlqr`` as ``N`` grows).

    Examples
    --------
    The paper's reactor has the uncontrollable mode ``x_A + x_B``:
    ``ctrb`` has rank 1, as lqempc's controllability check says.

    >>> import numpy as np
    >>> import control
    >>> import lqempc as lq
    >>> from lqempc.interop import to_statespace
    >>> prob = lq.models.cstr()
    >>> lqa = lq.linearize(prob, lq.solve_steady_state(prob))
    >>> sys = to_statespace(lqa, dt=0.1)
    >>> sys.nstates, sys.ninputs, sys.noutputs, sys.dt
    (2, 1, 2, 0.1)
    >>> int(np.linalg.matrix_rank(control.ctrb(sys.A, sys.B)))
    1
    >>> lq.check_assumptions(prob, N=5, compare=False)["controllable"].holds
    False
    """
    import control

    if not isinstance(lqa, LQApproximation):
        raise ModelError(f"lqa must be a lqempc.LQApproximation, got {type(lqa).__name__}")
    nx, nu = lqa.nx, lqa.nu
    if dt is None:
        dt = True
    elif not (dt is True or (isinstance(dt, (int, float, np.floating)) and not isinstance(dt, bool)
                             and np.isfinite(dt) and dt > 0)):
        raise ModelError(f"dt must be a positive sampling time or True, got {dt!r}")
    Cm = np.eye(nx) if C is None else np.atleast_2d(np.asarray(C, dtype=float))
    if Cm.ndim != 2 or Cm.shape[1] != nx:
        raise ModelError(f"C must have {nx} columns, got shape {np.shape(C)}")
    ny = Cm.shape[0]
    Dm = np.zeros((ny, nu)) if D is None else np.atleast_2d(np.asarray(D, dtype=float))
    if Dm.shape != (ny, nu):
        raise ModelError(f"D must have shape ({ny}, {nu}), got shape {np.shape(D)}")
    return control.StateSpace(lqa.A, lqa.B, Cm, Dm, dt, name=str(lqa.name))
