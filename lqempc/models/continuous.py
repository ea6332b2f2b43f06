"""Continuous-time benchmark models, discretised by :meth:`EconomicOCP.from_ode`."""

from __future__ import annotations

import casadi as ca

from ..model.problem import EconomicOCP

__all__ = ["van_de_vusse", "VAN_DE_VUSSE", "bailey"]

#: Parameters of the van de Vusse reactor (Chen, Kremling & Allgöwer 1995; Klatt & Engell 1998)
VAN_DE_VUSSE = {
    "k10": 1.287e12, "k20": 1.287e12, "k30": 9.043e9,   # 1/h, 1/h, l/(mol h)
    "E1": -9758.3, "E2": -9758.3, "E3": -8560.0,        # activation energies / R, K
    "dH_AB": 4.2, "dH_BC": -11.0, "dH_AD": -41.85,      # reaction enthalpies, kJ/mol
    "rho": 0.9342, "Cp": 3.01,                          # kg/l, kJ/(kg K)
    "kw": 4032.0, "AR": 0.215, "VR": 10.0,              # kJ/(h m² K), m², l
    "mK": 5.0, "CPK": 2.0,                              # kg, kJ/(kg K)
    "cA0": 5.1, "theta0": 104.9,                        # mol/l, °C
}


def van_de_vusse(h: float = 20.0 / 3600.0, *, method: str = "rk4", steps: int = 2,
                 feed_price: float = 0.15, cooling_price: float = 1e-4) -> EconomicOCP:
    """The van de Vusse reactor with jacket cooling (four states, two inputs), economic cost.

    Parameters
    ----------
    h : float
        Sampling time in hours (default 20 s).
    method, steps
        Discretisation (:meth:`EconomicOCP.from_ode`).
    feed_price : float
        Price of one mol of A in the feed, relative to one mol of product B.
    cooling_price : float
        Price of cooling power, per kJ/h, relative to one mol/(l h) of product B.

    Returns
    -------
    EconomicOCP
        States ``c_A, c_B`` (mol/l), ``ϑ, ϑ_K`` (°C, reactor and jacket);
        inputs ``F/V_R`` (feed rate per reactor volume, 1/h) and ``Q̇_K``
        (cooling power, kJ/h, ≤ 0).

    Notes
    -----
    Reactions ``A → B → C`` and ``2A → D`` (van de Vusse 1964), with
    ``k_i(ϑ) = k_{i0} exp(E_i / (ϑ + 273.15))`` and the parameters of
    :data:`VAN_DE_VUSSE`, as published by Chen, Kremling & Allgöwer (ECC 1995)
    and Klatt & Engell (1998):

    .. math::

        ċ_A &= \\tfrac{F}{V_R}(c_{A0} - c_A) - k_1 c_A - k_3 c_A^2 \\\\
        ċ_B &= -\\tfrac{F}{V_R} c_B + k_1 c_A - k_2 c_B \\\\
        ϑ̇ &= \\tfrac{F}{V_R}(ϑ_0 - ϑ) + \\tfrac{k_w A_R}{ρ C_p V_R}(ϑ_K - ϑ)
              - \\tfrac{k_1 c_A ΔH_{AB} + k_2 c_B ΔH_{BC} + k_3 c_A^2 ΔH_{AD}}{ρ C_p} \\\\
        ϑ̇_K &= \\tfrac{1}{m_K C_{PK}} (Q̇_K + k_w A_R (ϑ - ϑ_K))

    Time is in hours.  The economic running cost is the cost of the feed and
    of cooling less the value of the product B,
    ``ℓ_c = -(F/V_R) c_B + p_A (F/V_R) c_{A0} + p_c |Q̇_K|`` (per litre of
    reactor; ``Q̇_K ≤ 0``, so ``|Q̇_K| = -Q̇_K``), integrated over each
    interval.  With the default prices the optimal feed rate is interior
    (about 25.6 1/h) and cooling is not worth its price: the bound
    ``Q̇_K ≤ 0`` is active at the optimum.  Bounds:
    ``F/V_R ∈ [3, 35]``, ``Q̇_K ∈ [-9000, 0]`` (Chen et al.),
    ``ϑ, ϑ_K ∈ [90, 150]``, ``c_A, c_B ∈ [0, 6]``.

    Why it is interesting for the paper: the economic optimum is a
    trade-off between residence time and the consecutive reaction B → C,
    not a set-point; it lies on an input bound (Assumption 2(iii) fails), so
    dissipativity is a question on the critical cone of that bound; and the
    ODE has four states on two time scales (the jacket reacts in about a
    minute).

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.van_de_vusse()
    >>> prob.nx, prob.nu, prob.x_names[:2]
    (4, 2, ('c_A', 'c_B'))
    >>> ss = lq.solve_steady_state(prob)
    >>> print(np.round(ss.u, 2))                       # cooling on its bound Q_K <= 0
    [25.61 -0.  ]
    """
    p = VAN_DE_VUSSE

    def rates(theta):
        T = theta + 273.15
        return (p["k10"] * ca.exp(p["E1"] / T), p["k20"] * ca.exp(p["E2"] / T), p["k30"] * ca.exp(p["E3"] / T))

    def ode(x, u):
        cA, cB, th, thK = x[0], x[1], x[2], x[3]
        F, Q = u[0], u[1]
        k1, k2, k3 = rates(th)
        return ca.vertcat(
            F * (p["cA0"] - cA) - k1 * cA - k3 * cA ** 2,
            -F * cB + k1 * cA - k2 * cB,
            F * (p["theta0"] - th) + p["kw"] * p["AR"] / (p["rho"] * p["Cp"] * p["VR"]) * (thK - th)
            - (k1 * cA * p["dH_AB"] + k2 * cB * p["dH_BC"] + k3 * cA ** 2 * p["dH_AD"]) / (p["rho"] * p["Cp"]),
            (Q + p["kw"] * p["AR"] * (th - thK)) / (p["mK"] * p["CPK"]),
        )

    def cost(x, u):
        return -u[0] * x[1] + feed_price * u[0] * p["cA0"] - cooling_price * u[1]

    return EconomicOCP.from_ode(
        ode, cost, 4, 2, h, method=method, steps=steps,
        x_bounds=([0.0, 0.0, 90.0, 90.0], [6.0, 6.0, 150.0, 150.0]),
        u_bounds=([3.0, -9000.0], [35.0, 0.0]), name="van-de-vusse",
        x_names=("c_A", "c_B", "ϑ", "ϑ_K"), u_names=("F/V_R", "Q̇_K"))


def bailey(h: float = 0.2, *, method: str = "collocation", steps: int = 1) -> EconomicOCP:
    """Bailey's reactor (Sincic & Bailey 1980): the classic case where periodic operation beats the steady state.

    Parameters
    ----------
    h : float
        Sampling time (dimensionless time).
    method, steps
        Discretisation (:meth:`EconomicOCP.from_ode`).  The kinetics are stiff
        (rate constants up to about 10³), so the default is Radau IIA
        collocation of degree 3; explicit RK4 with ``h = 0.5`` and 4 steps is
        unstable and finds a spurious fixed point.  The price: the map has
        about 9 000 SX operations (four Newton steps on the collocation
        equations), so an OCP of horizon 10 takes about 4 s to build and 0.7 s
        to solve, and the full ``lqempc analyze`` study of this model takes
        many minutes on two cores.

    Returns
    -------
    EconomicOCP
        States ``x_1, x_2, x_3`` (scaled concentrations of A and B, scaled
        temperature), input ``u`` (scaled feed temperature) in ``[0.049, 0.449]``.

    Notes
    -----
    Parallel reactions ``A → B`` (second order) and ``A → C``, with the yield
    of B to be maximised:

    .. math::

        ẋ_1 &= 1 - 10^4 x_1^2 e^{-1/x_3} - 400 x_1 e^{-0.55/x_3} - x_1 \\\\
        ẋ_2 &= 10^4 x_1^2 e^{-1/x_3} - x_2 \\\\
        ẋ_3 &= u - x_3, \\qquad ℓ_c = -x_2 .

    At steady state ``x_3 = u``, ``x_2 = a(u) x_1²`` and ``x_1`` is the positive
    root of ``a x_1² + (1 + b) x_1 - 1 = 0`` with ``a = 10⁴e^{-1/u}``,
    ``b = 400e^{-0.55/u}``, so the optimal steady state solves a scalar
    problem.  Why it is interesting for the paper: the steady state is
    optimal among steady states but not among periodic orbits (Sincic &
    Bailey 1980), so the OCP is *not* strictly dissipative at it, and the
    report should say so.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.bailey()
    >>> prob.nx, prob.nu, prob.continuous["method"]
    (3, 1, 'collocation')
    >>> print(np.round(lq.solve_steady_state(prob).x, 4))
    [0.0832 0.0846 0.1491]
    """

    def ode(x, u):
        r1 = 1e4 * x[0] ** 2 * ca.exp(-1 / x[2])
        r2 = 400 * x[0] * ca.exp(-0.55 / x[2])
        return ca.vertcat(1 - r1 - r2 - x[0], r1 - x[1], u[0] - x[2])

    def cost(x, u):
        return -x[1]

    return EconomicOCP.from_ode(
        ode, cost, 3, 1, h, method=method, steps=steps,
        x_bounds=([0.0, 0.0, 0.01], [1.0, 1.0, 1.0]), u_bounds=([0.049], [0.449]), name="bailey",
        x_names=("x_1", "x_2", "x_3"), u_names=("u",))
