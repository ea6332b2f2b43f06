"""The paper's continuous stirred-tank reactor, its equation (18)."""

from __future__ import annotations

from ..model.problem import EconomicOCP

__all__ = ["cstr", "cstr_chain"]


def cstr(h: float = 0.1) -> EconomicOCP:
    """The reactor of the paper's Section 4, with the sign of the printed model corrected.

    Parameters
    ----------
    h : float
        Euler step of the discretisation; the paper's model is ``h = 0.1``.

    Returns
    -------
    EconomicOCP
        State ``x = [x_A, x_B] ∈ [0, 1]^2``, input ``u ∈ [0, 20]``.

    Notes
    -----
    Stage cost and dynamics:

    .. math::

        ℓ(x,u) &= -2 u x_B + 0.5 u + 0.1 (u - 12)^2 \\\\
        f(x,u) &= \\begin{bmatrix} x_A + 0.1 h u (1 - x_A) - 1.2 h x_A \\\\
                                  x_B - 0.1 h u x_B + 1.2 h x_A \\end{bmatrix}

    This is the explicit Euler discretisation (step ``h``) of the CSTR of
    Diehl, Amrit and Rawlings (2011), ``ẋ_A = u(1 - x_A)/10 - 1.2 x_A``,
    ``ẋ_B = -u x_B/10 + 1.2 x_A``.  **Sign correction:** the paper prints
    ``+ 0.01 u x_B`` in the second row; with that sign ``x̄ = [0.5, 0.5]``,
    ``ū = 12`` is not even a steady state (``x_B`` would grow by 0.12 per
    step).  With the outflow term ``- 0.01 u x_B`` of the continuous model,
    the paper's ``x̄ = [0.5, 0.5]``, ``ū = 12`` and ``λ̄ = [-100, -200]``
    hold exactly.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> print(ss.x, ss.u, ss.lam)
    [0.5 0.5] [12.] [-100. -200.]
    """
    a = 0.1 * h  # 0.01 for h = 0.1
    k = 1.2 * h  # 0.12 for h = 0.1

    def dynamics(x, u):
        xa, xb = x[0], x[1]
        return [xa + a * u[0] * (1 - xa) - k * xa, xb - a * u[0] * xb + k * xa]

    def stage_cost(x, u):
        return -2 * u[0] * x[1] + 0.5 * u[0] + 0.1 * (u[0] - 12) ** 2

    return EconomicOCP(
        dynamics, stage_cost, nx=2, nu=1,
        x_bounds=([0.0, 0.0], [1.0, 1.0]), u_bounds=([0.0], [20.0]),
        name="cstr", x_names=("x_A", "x_B"), u_names=("u",),
    )


def cstr_chain(n_tanks: int = 4, *, each_input: bool = False, h: float = 0.1) -> EconomicOCP:
    """A chain of the paper's reactors in series: a model that scales (``nx = 2·n_tanks``).

    Parameters
    ----------
    n_tanks : int
        Number of reactors; tank ``k`` is fed by the outflow of tank ``k - 1``
        (tank 0 by pure A).
    each_input : bool
        One flow rate per tank (``nu = n_tanks``) instead of one for the chain.
    h : float
        Euler step, as in :func:`cstr`.

    Notes
    -----
    Tank ``k`` with inflow concentrations ``(a, b)`` (``(1, 0)`` for the first)
    and flow ``u``: ``x_A⁺ = x_A + h(u(a - x_A)/10 - 1.2x_A)``,
    ``x_B⁺ = x_B + h(u(b - x_B)/10 + 1.2x_A)``; cost
    ``-2u x_B`` of the last tank plus ``0.5u + 0.1(u - 12)²`` per input.
    With one input, the identical tanks make ``(A, B)`` only weakly
    controllable (repeated eigenvalues), the case the controllability check
    has to get right at scale.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr_chain(4)
    >>> prob.nx, prob.nu
    (8, 1)
    >>> lq.solve_steady_state(prob).success
    True
    """
    import casadi as ca

    n, nu = int(n_tanks), (int(n_tanks) if each_input else 1)
    if n < 1:
        from ..exceptions import ModelError

        raise ModelError(f"n_tanks must be a positive integer, got {n_tanks!r}")

    def dynamics(x, u):
        out, a, b = [], 1.0, 0.0
        for k in range(n):
            xa, xb, uk = x[2 * k], x[2 * k + 1], u[k if each_input else 0]
            out += [xa + h * (uk * (a - xa) / 10 - 1.2 * xa), xb + h * (uk * (b - xb) / 10 + 1.2 * xa)]
            a, b = xa, xb
        return ca.vertcat(*out)

    def stage_cost(x, u):
        last = u[nu - 1]
        return -2 * last * x[2 * n - 1] + sum(0.5 * u[j] + 0.1 * (u[j] - 12) ** 2 for j in range(nu))

    names = [f"{s}{k}" for k in range(n) for s in ("x_A", "x_B")]
    return EconomicOCP(dynamics, stage_cost, 2 * n, nu, x_bounds=([0.0] * 2 * n, [1.0] * 2 * n),
                       u_bounds=([0.0] * nu, [20.0] * nu), name=f"cstr-chain-{n}",
                       x_names=names, u_names=[f"u{j}" for j in range(nu)])
