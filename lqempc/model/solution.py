"""The primal-dual solution of an OCP, nonlinear or LQ, with the record of how it was found."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from .problem import Scheme
from ..core.results import Result
from ..status import Status

__all__ = ["OCPSolution", "shift_solution", "Attempt"]


@dataclass(frozen=True)
class Attempt(Result):
    """One method of a fallback chain: which, its status, and why it did not give the result.

    Examples
    --------
    >>> import lqempc as lq
    >>> a = lq.solve_ocp(lq.models.indefinite_storage(), [0.5, 0.5], 6, "ii").attempts[0]
    >>> a.solver, str(a.status), a.reason
    ('newton-riccati', 'declined', 'reduced Hessian not positive definite')
    """

    solver: str
    status: Status
    reason: str = ""
    time: float = 0.0


@dataclass(frozen=True)
class OCPSolution(Result):
    """Primal-dual solution of an OCP (nonlinear or LQ), in absolute coordinates.

    Attributes
    ----------
    x : ndarray, shape (N+1, nx)
    u : ndarray, shape (N, nu)
    lam : ndarray, shape (N+1, nx)
        Adjoints ``λ_0..λ_N``; ``λ_0`` multiplies ``x̂ - x_0`` and ``λ_{k+1}``
        multiplies ``f(x_k,u_k) - x_{k+1}`` (README, "Multiplier convention").
    mu : ndarray, shape (N+1, ng)
        ``μ_k >= 0`` for the rows of ``g`` at ``k = 0..N``
        (order of :meth:`EconomicOCP.g_names`).
    cost : float
        Objective value ``Σ ℓ + V_f`` of the problem that was solved.
    success : bool
    status : Status
        One of :class:`lqempc.Status`; the solver's own words are in ``message``.
    message : str
    solver : str
        The method that produced this result (``newton-riccati``,
        ``sqpmethod/qrqp``, ``ipopt``, ``fatrop``, ``osqp``, ``clarabel``, ``riccati``).
    solve_time : float
        Wall time of the solve call, seconds (all methods tried).
    scheme : Scheme
    terminal_multiplier : ndarray or None
        ``ν`` of ``x_N - x̄ = 0`` in scheme (i).
    u_terminal : ndarray or None
        The auxiliary ``u_N`` of ``h(x_N, u_N) <= 0`` (models with ``h`` only).
    iterations : int
    attempts : tuple of Attempt
        The methods tried before this one, each with the reason it declined or failed.

    Examples
    --------
    >>> import lqempc as lq
    >>> sol = lq.solve_ocp(lq.models.cstr(), [0.3, 0.6], 10, "iii")
    >>> sol.success, sol.N, sol.x.shape, sol.lam.shape, sol.mu.shape
    (True, 10, (11, 2), (11, 2), (11, 6))
    >>> print(sol.lam[-1])                       # scheme (iii): λ_N = λ̄
    [-100. -200.]
    """

    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    cost: float
    success: bool
    status: Status
    message: str
    solver: str
    solve_time: float
    scheme: Scheme = Scheme.FREE
    terminal_multiplier: Optional[np.ndarray] = None
    u_terminal: Optional[np.ndarray] = None
    iterations: int = 0
    attempts: tuple = ()

    @property
    def N(self) -> int:
        return self.u.shape[0]


def shift_solution(sol: OCPSolution) -> OCPSolution:
    """Shift a solution one step for warm-starting the next closed-loop OCP.

    ``x_1..x_N, x_N``, ``u_1..u_{N-1}, u_{N-1}`` and likewise the multipliers, except that the
    repeated ``u_{N-1}`` keeps the multipliers of its bounds (the input rows do not exist at ``k = N``).

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> sol = lq.solve_ocp(lq.models.cstr(), [0.3, 0.6], 10, "iii")
    >>> guess = lq.shift_solution(sol)
    >>> bool(np.array_equal(guess.x[0], sol.x[1])), guess.x.shape
    (True, (11, 2))
    """
    sh = lambda a: np.vstack([a[1:], a[-1:]])
    mu = sh(sol.mu)
    if mu.shape[0] >= 2:
        # the repeated u_{N-1} keeps its bounds' multipliers: at k = N those rows do not exist, so the plain
        # shift left the last stage's input rows out of the next working set (van de Vusse: every warm
        # Newton–Riccati start then met a singular last pivot and declined)
        nx, nu = sol.x.shape[1], sol.u.shape[1]
        mu[-2, 2 * nx:2 * nx + 2 * nu] = sol.mu[-2, 2 * nx:2 * nx + 2 * nu]
    return replace(sol, x=sh(sol.x), u=sh(sol.u), lam=sh(sol.lam), mu=mu)
