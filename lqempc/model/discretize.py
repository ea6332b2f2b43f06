"""Discretisation of continuous-time models into plain SX maps (no call nodes).

:meth:`lqempc.EconomicOCP.from_ode` turns ``ẋ = f_c(x, u)`` with running cost
``ℓ_c(x, u)`` into the discrete-time ``x⁺ = F(x, u)`` and stage cost
``ℓ(x, u)`` of the paper's OCP, with the input held constant over each
sampling interval (zero-order hold).  Every method writes the map out in
CasADi SX symbols, so derivatives, the LQ data and the solvers see one flat
expression graph (an embedded integrator call would be evaluated, and
differentiated, node by node at every solver iteration).
"""

from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from ..exceptions import ModelError
from ..core.wording import plural

__all__ = ["METHODS", "COSTS", "discretize", "right_hand_side"]

METHODS = ("euler", "rk4", "collocation")
COSTS = ("integrate", "sample")


def _column(value, n: int, what: str):
    out = ca.vertcat(*value) if isinstance(value, (list, tuple)) else value
    out = ca.SX(out) if not isinstance(out, ca.SX) else out
    if out.shape[1] != 1 and out.shape[0] == 1:
        out = out.T
    if out.shape != (n, 1):
        raise ModelError(f"{what}(x, u) must return {plural(n, 'entry')}, got shape {out.shape}")
    return out


def _euler(rhs, x, u, dt):
    return x + dt * rhs(x, u)


def _rk4(rhs, x, u, dt):
    k1 = rhs(x, u)
    k2 = rhs(x + dt / 2 * k1, u)
    k3 = rhs(x + dt / 2 * k2, u)
    k4 = rhs(x + dt * k3, u)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _radau_matrix(degree: int) -> np.ndarray:
    """``C[j, r] = ℓ_j'(τ_r)`` of the Lagrange basis on ``[0, τ_1..τ_d]`` (Radau IIA points)."""
    tau = np.concatenate([[0.0], ca.collocation_points(degree, "radau")])
    C = np.zeros((degree + 1, degree + 1))
    for j in range(degree + 1):
        basis = np.poly1d([1.0])
        for r in range(degree + 1):
            if r != j:
                basis *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        C[j] = np.polyder(basis)(tau)
    return C


def _collocation(rhs, x, u, dt, degree: int, newton: int):
    """One Radau IIA step of degree ``d`` (order ``2d - 1``); the collocation equations
    ``Σ_j C[j,r] X_j = dt·f(X_r, u)`` are solved by ``newton`` Newton steps written out in
    SX (a rootfinder would be a call node), from an explicit Euler guess."""
    C = _radau_matrix(degree)
    tau = ca.collocation_points(degree, "radau")
    n = x.shape[0]
    K = ca.SX.sym("K", n * degree)  # stage states, stacked
    x0 = ca.SX.sym("x0", n)
    uu = ca.SX.sym("u", u.shape[0])
    stages = [K[r * n:(r + 1) * n] for r in range(degree)]
    res = []
    for r in range(1, degree + 1):
        acc = C[0, r] * x0
        for j in range(1, degree + 1):
            acc = acc + C[j, r] * stages[j - 1]
        res.append(acc - dt * rhs(stages[r - 1], uu))
    R = ca.vertcat(*res)
    # SX functions called on SX arguments are inlined: the Newton steps stay one flat graph
    newton_step = ca.Function("newton", [K, x0, uu], [K - ca.solve(ca.jacobian(R, K), R)])
    f0 = rhs(x, u)
    Xs = ca.vertcat(*[x + t * dt * f0 for t in tau])
    for _ in range(newton):
        Xs = newton_step(Xs, x, u)
    return Xs[(degree - 1) * n:]  # τ_d = 1: the end point


def right_hand_side(ode: Callable, stage_cost: Callable, nx: int, nu: int) -> ca.Function:
    """``(x, u) -> (ẋ, ℓ_c)`` in SX: the continuous-time model that :class:`lqempc.model.evaluation.ComposedStages`
    differentiates (kept with the model, so that it survives pickling)."""
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    return ca.Function("fc", [x, u], [_column(ode(x, u), nx, "ode"), _column(stage_cost(x, u), 1, "stage_cost")],
                       ["x", "u"], ["xdot", "l"])


def discretize(ode: Callable, stage_cost: Callable, nx: int, nu: int, h: float, *, method: str = "rk4",
               steps: int = 1, degree: int = 3, newton: int = 4, cost: str = "integrate"):
    """Discrete-time map and stage cost of a continuous-time model.

    Parameters
    ----------
    ode : callable
        ``f_c(x, u) -> ẋ`` on CasADi symbols.
    stage_cost : callable
        Running cost ``ℓ_c(x, u)``.
    nx, nu : int
    h : float
        Sampling time (the input is constant over it).
    method : {"euler", "rk4", "collocation"}
    steps : int
        Integrator steps per sampling interval (each of length ``h/steps``).
    degree : int
        Degree of the Radau IIA collocation (``method="collocation"``).
    newton : int
        Newton iterations on the collocation equations.
    cost : {"integrate", "sample"}
        ``"integrate"`` (default): ``ℓ(x, u) = ∫_0^h ℓ_c(x(t), u) dt`` by the
        same scheme (the cost is appended to the state as a quadrature);
        ``"sample"``: ``h·ℓ_c(x, u)`` at the interval start.

    Returns
    -------
    F, L : casadi.Function
        SX functions ``(x, u) -> x⁺`` and ``(x, u) -> ℓ``.

    Notes
    -----
    Orders: explicit Euler 1, classical Runge–Kutta 4, Radau IIA collocation
    of degree ``d``: ``2d - 1``.  Both cost options approximate the same
    integral, so ``λ̄`` scales with ``h`` either way.
    """
    if method not in METHODS:
        raise ModelError(f"unknown method {method!r}: expected one of {METHODS}")
    if cost not in COSTS:
        raise ModelError(f"unknown cost {cost!r}: expected one of {COSTS}")
    if not (isinstance(h, (int, float)) and np.isfinite(h) and h > 0):
        raise ModelError(f"h must be a positive number, got {h!r}")
    for name, v, lo in (("steps", steps, 1), ("degree", degree, 1), ("newton", newton, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ModelError(f"{name} must be an integer >= {lo}, got {v!r}")
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    try:
        xdot = _column(ode(x, u), nx, "ode")
        lc = _column(stage_cost(x, u), 1, "stage_cost")
    except ModelError:
        raise
    except Exception as exc:  # user code: report which part failed
        raise ModelError(f"ode/stage_cost failed on CasADi symbols: {type(exc).__name__}: {exc}") from exc
    fc = ca.Function("fc", [x, u], [xdot, lc])
    integrate = cost == "integrate"

    def rhs(xa, ua):  # augmented with the cost quadrature when integrating
        xd, l = fc(xa[:nx], ua)
        return ca.vertcat(xd, l) if integrate else xd

    dt = h / steps
    xa = ca.vertcat(x, ca.SX.zeros(1)) if integrate else x
    for _ in range(steps):
        if method == "euler":
            xa = _euler(rhs, xa, u, dt)
        elif method == "rk4":
            xa = _rk4(rhs, xa, u, dt)
        else:
            xa = _collocation(rhs, xa, u, dt, degree, newton)
    xn = xa[:nx]
    ell = xa[nx] if integrate else h * lc
    return (ca.Function("F", [x, u], [xn], ["x", "u"], ["xf"]),
            ca.Function("L", [x, u], [ell], ["x", "u"], ["l"]))
