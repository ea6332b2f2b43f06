"""The paper's continuous stirred-tank reactor (eq. ex_nonlin)."""

from __future__ import annotations

from ..problem import EconomicOCP

__all__ = ["cstr"]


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
