"""A zoo of economic MPC models from the literature, with their published data.

Every factory returns an :class:`~lqempc.EconomicOCP` whose stage cost is an
economic cost (a profit to maximise enters with a negative sign), whose
bounds are the published ones where they could be confirmed, and whose
docstring cites the source of every number.  Where a value could not be
confirmed from a source, the docstring says so.

Continuous-time models are discretised by :meth:`EconomicOCP.from_ode`; with
the default ``cost="integrate"`` the stage cost at a steady state is exactly
``h · ℓ_c(x̄, ū)`` (every Runge–Kutta stage is evaluated at the steady state),
and the optimal steady state of the sampled model is the optimal equilibrium
of the ODE.

- :func:`williams_otto`: the Williams–Otto reactor (6 mass fractions), the
  RTO benchmark, with the constrained profit of del Rio Chanona et al. (2021)
  or the unconstrained one of Marchetti et al. (2009).
- :func:`ethylene_oxide`: the dimensionless ethylene oxide reactor of
  Özgülşen, Adomaitis & Çinar (1992) as used by Ellis & Christofides.
- :func:`jacketed_cstr`: the CSTR benchmark of Heidarinejad, Liu & Christofides
  (2012) with a heat-removal (mixed state/input) path constraint active at the
  optimum.
- :func:`evaporator`: the forced-circulation evaporator of Newell & Lee (1989)
  with the economics of Amrit, Rawlings & Biegler (2013).
- :func:`growth`: the Brock–Mirman optimal growth model (discrete time).
- :func:`quadruple_tank`: Johansson's quadruple tank (2000).
- :func:`gruene_linear`: the scalar linear example ``x⁺ = 2x + u``, ``ℓ = u²``
  of Grüne (2013) and Grüne & Pannek (2017, Example 8.1).
- :func:`cstr_cvodes`: the reactor of Diehl, Amrit & Rawlings (2011) with a
  CVODES integrator as dynamics.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..exceptions import ModelError
from ..model.problem import EconomicOCP

__all__ = ["williams_otto", "ethylene_oxide", "jacketed_cstr", "evaporator", "growth", "ModelZoo",
           "quadruple_tank", "gruene_linear", "cstr_cvodes",
           "WILLIAMS_OTTO", "WILLIAMS_OTTO_PRICES", "ETHYLENE_OXIDE", "ELLIS_CSTR", "EVAPORATOR",
           "QUADRUPLE_TANK"]


# --------------------------------------------------------------------------------------
# Williams–Otto reactor
# --------------------------------------------------------------------------------------

#: Kinetics of the Williams–Otto reactor on a mass basis (Williams & Otto 1960, in SI
#: units as in Forbes & Marlin 1996, Marchetti et al. 2009, del Rio Chanona et al. 2021):
#: ``k_i = a_i exp(-b_i / (T_R + 273.15))`` in 1/s, ``T_R`` in °C; ``F_A`` in kg/s.
WILLIAMS_OTTO = {
    "a1": 1.6599e6, "a2": 7.2117e8, "a3": 2.6745e12,      # 1/s
    "b1": 6666.7, "b2": 8333.3, "b3": 11111.0,            # K
    "F_A": 1.8275,                                        # kg/s
}

#: Published variants of the economics: prices ($/kg) of P and E sold and of the
#: A and B fed, the reactor mass hold-up ``W`` (kg), the bounds of ``F_B`` (kg/s)
#: and ``T_R`` (°C), and the composition limits ``X_A ≤ ·``, ``X_G ≤ ·``
#: (``None``: no limit).
WILLIAMS_OTTO_PRICES = {
    # del Rio Chanona, Petsagkourakis, Bradford, Graciano & Chachuat (2021), problem (16),
    # after Mendoza, Graciano, dos Santos Liporace & Le Roux (2016)
    "chanona": {"P": 1043.38, "E": 20.92, "A": 79.23, "B": 118.34, "W": 2105.2,
                "F_B": (4.0, 7.0), "T_R": (70.0, 100.0), "X_A_max": 0.12, "X_G_max": 0.08},
    # Marchetti, Chachuat & Bonvin (2009), after Forbes & Marlin: no composition limits
    "marchetti": {"P": 1143.38, "E": 25.92, "A": 76.23, "B": 114.34, "W": 2105.0,
                  "F_B": (3.0, 6.0), "T_R": (70.0, 100.0), "X_A_max": None, "X_G_max": None},
}


def williams_otto(h: float = 60.0, *, variant: str = "chanona", method: str = "rk4",
                  steps: int = 10) -> EconomicOCP:
    r"""The Williams–Otto reactor: six mass fractions, feed of B and temperature, profit cost.

    Parameters
    ----------
    h : float
        Sampling time in seconds (the residence time ``W/(F_A + F_B)`` is
        about 330 s).
    variant : {"chanona", "marchetti"}
        The published economics, :data:`WILLIAMS_OTTO_PRICES`:

        ``"chanona"`` (default)
            del Rio Chanona, Petsagkourakis, Bradford, Graciano & Chachuat,
            "Real-time optimization meets Bayesian optimization and
            derivative-free optimization: A tale of modifier adaptation",
            Comput. Chem. Eng. 147 (2021) 107249, problem (16), after Mendoza
            et al., Can. J. Chem. Eng. 94 (2016) 485–497: prices 1043.38,
            20.92, 79.23, 118.34 $/kg, ``W = 2105.2`` kg, ``F_B ∈ [4, 7]``
            kg/s, ``T_R ∈ [70, 100]`` °C and the composition limits
            ``X_A ≤ 0.12``, ``X_G ≤ 0.08``.
        ``"marchetti"``
            Marchetti, Chachuat & Bonvin, "Modifier-adaptation methodology for
            real-time optimization", Ind. Eng. Chem. Res. 48 (2009), after
            Forbes & Marlin: prices 1143.38, 25.92, 76.23, 114.34 $/kg,
            ``W = 2105`` kg, ``F_B ∈ [3, 6]``, ``T_R ∈ [70, 100]``, no
            composition limits.
    method, steps
        Discretisation (:meth:`EconomicOCP.from_ode`).  The fastest rates
        reach about 0.25 1/s at 100 °C, so RK4 needs steps of at most about
        10 s: with larger ones the map has spurious fixed points (RK4 with
        ``h = 60``, ``steps = 2`` finds a "steady state" with ``X_G = 0``
        that is no equilibrium of the ODE).  The default is 10 steps of 6 s.

    Returns
    -------
    EconomicOCP
        States ``X_A, X_B, X_C, X_E, X_G, X_P`` (mass fractions, kg/kg, in
        ``[0, 1]``; in ``"chanona"`` ``X_A ≤ 0.12`` and ``X_G ≤ 0.08`` are
        their upper bounds, rows ``x[0] <= ub`` and ``x[4] <= ub``); inputs
        ``F_B`` (kg/s) and ``T_R`` (°C).  Time in seconds.

    Notes
    -----
    Reactions ``A + B → C``, ``B + C → P + E``, ``C + P → G`` in an ideally
    mixed reactor of constant mass hold-up ``W`` fed with pure A (``F_A =
    1.8275`` kg/s) and pure B (``F_B``), ``F = F_A + F_B``, rates (kg/s)
    ``r_1 = k_1 X_A X_B W``, ``r_2 = k_2 X_B X_C W``, ``r_3 = k_3 X_C X_P W``
    with the constants of :data:`WILLIAMS_OTTO` (Williams & Otto, AIEE Trans.
    79 (1960) 458–473, in the SI form of Forbes & Marlin 1996):

    .. math::

        W Ẋ_A &= F_A - F X_A - r_1, &
        W Ẋ_B &= F_B - F X_B - r_1 - r_2, \\
        W Ẋ_C &= -F X_C + 2 r_1 - 2 r_2 - r_3, &
        W Ẋ_E &= -F X_E + 2 r_2, \\
        W Ẋ_G &= -F X_G + 1.5 r_3, &
        W Ẋ_P &= -F X_P + r_2 - 0.5 r_3 .

    The running cost is the negative profit ($/s)
    ``ℓ_c = -(p_P X_P F + p_E X_E F - p_A F_A - p_B F_B)``, integrated over
    each interval, so ``ℓ(x̄, ū) = -h φ̄``.

    Every reaction conserves mass, so ``d/dt Σ X_i = F (1 - Σ X_i)/W``: the
    direction ``Σ X_i`` is not affected by the inputs at ``Σ X_i = 1``.  The
    linearisation at the optimum is therefore **not controllable** (the mode
    ``Σ δX_i`` is uncontrollable, stable with eigenvalue
    ``exp(-h F̄/W)``), and the paper's reachability assumption fails for
    this model.

    Optimal steady states: for ``"chanona"`` both composition limits are
    active, ``F̄_B = 4.3894`` kg/s, ``T̄_R = 80.495`` °C,
    ``X̄ = (0.12000, 0.39675, 0.02392, 0.27066, 0.08000, 0.10866)``, profit
    75.82 $/s (computed here; the same numbers are given in a public
    re-implementation of problem (16), and the paper shows the location
    only in a figure, so they are not confirmed against the paper's text).
    For ``"marchetti"`` the optimum is interior: ``F̄_B = 4.787`` kg/s,
    ``T̄_R = 89.70`` °C, profit 190.98 $/s, the numbers quoted for this
    variant in the RTO literature (taken from memory of Marchetti et al.
    2009 and not confirmed against its text; a public implementation gives
    the same location).

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.williams_otto()
    >>> prob.nx, prob.nu, prob.x_names[0], prob.u_names
    (6, 2, 'X_A', ('F_B', 'T_R'))
    >>> ss = lq.solve_steady_state(prob)
    >>> print(np.round(ss.u, 2))
    [ 4.39 80.49]
    """
    if variant not in WILLIAMS_OTTO_PRICES:
        raise ModelError(f"unknown Williams-Otto variant {variant!r}: expected one of "
                         f"{sorted(WILLIAMS_OTTO_PRICES)}")
    p, e = WILLIAMS_OTTO, WILLIAMS_OTTO_PRICES[variant]
    W, FA = e["W"], p["F_A"]

    def ode(x, u):
        XA, XB, XC, XE, XG, XP = (x[i] for i in range(6))
        FB, TR = u[0], u[1]
        T = TR + 273.15
        k1 = p["a1"] * ca.exp(-p["b1"] / T)
        k2 = p["a2"] * ca.exp(-p["b2"] / T)
        k3 = p["a3"] * ca.exp(-p["b3"] / T)
        F = FA + FB
        r1, r2, r3 = k1 * XA * XB * W, k2 * XB * XC * W, k3 * XC * XP * W
        return ca.vertcat(FA - F * XA - r1, FB - F * XB - r1 - r2, -F * XC + 2 * r1 - 2 * r2 - r3,
                          -F * XE + 2 * r2, -F * XG + 1.5 * r3, -F * XP + r2 - 0.5 * r3) / W

    def cost(x, u):
        F = FA + u[0]
        return -((e["P"] * x[5] + e["E"] * x[3]) * F - e["A"] * FA - e["B"] * u[0])

    xub = [1.0] * 6
    if e["X_A_max"] is not None:
        xub[0] = e["X_A_max"]
    if e["X_G_max"] is not None:
        xub[4] = e["X_G_max"]
    return EconomicOCP.from_ode(
        ode, cost, 6, 2, h, method=method, steps=steps,
        x_bounds=([0.0] * 6, xub), u_bounds=([e["F_B"][0], e["T_R"][0]], [e["F_B"][1], e["T_R"][1]]),
        name=f"williams-otto-{variant}", x_names=("X_A", "X_B", "X_C", "X_E", "X_G", "X_P"),
        u_names=("F_B", "T_R"))


# --------------------------------------------------------------------------------------
# Ethylene oxide reactor
# --------------------------------------------------------------------------------------

#: Dimensionless constants of the ethylene oxide reactor (Özgülşen, Adomaitis & Çinar 1992;
#: as in Durand, Ellis & Christofides 2016 and the MathWorks example built on it).
ETHYLENE_OXIDE = {
    "gamma1": -8.13, "gamma2": -7.12, "gamma3": -11.07,
    "A1": 92.80, "A2": 12.66, "A3": 2412.71,
    "B1": 7.32, "B2": 10.39, "B3": 2170.57, "B4": 7.02,
}


def ethylene_oxide(h: float = 1.0, *, T_c: float = 1.0, feed: "float | None" = 0.175,
                   method: str = "rk4", steps: int = 4) -> EconomicOCP:
    r"""The ethylene oxide reactor (Özgülşen, Adomaitis & Çinar 1992), dimensionless, four states.

    Parameters
    ----------
    h : float
        Sampling time (dimensionless time).  The reactor temperature reacts
        with a rate of about ``B_4/x_1 ≈ 8``, so RK4 needs steps of at most
        about 0.35; the default is 4 steps of 0.25.
    T_c : float
        Dimensionless coolant temperature: 1.0 as in Ellis & Christofides
        (default), 1.1 as in the MathWorks example "Economic MPC Control of
        Ethylene Oxide Production" (after Durand, Ellis & Christofides 2016).
    feed : float or None
        Limit on the ethylene fed, ``u_1 u_2 ≤ feed`` (path constraint
        ``h[0]``).  In the literature the constraint is a *time average*,
        ``(1/t_p) ∫ u_1 u_2 dt = 0.175``; lqempc has path constraints only, so
        this variant imposes it pointwise (at a steady state the two agree if
        it is active).  ``None``: no limit.
    method, steps
        Discretisation (:meth:`EconomicOCP.from_ode`).

    Returns
    -------
    EconomicOCP
        States ``x_1`` (gas density), ``x_2`` (ethylene concentration),
        ``x_3`` (ethylene oxide concentration), ``x_4`` (temperature), all
        dimensionless; ``x_2, x_3 ≥ 0`` (the rates take their square roots),
        ``x_1`` and ``x_4`` are not bounded (they stay near 1; the sample
        box is ``[0.8, 1.2]`` and ``[0.9, 1.2]``: with the bound ``≥ 0`` of
        the MathWorks example, starts at ``x_1, x_4 ≈ 0.5`` make RK4 stages
        leave the domain of the square roots); inputs ``u_1`` (volumetric feed flow) and
        ``u_2`` (ethylene concentration of the feed), dimensionless.

    Notes
    -----
    Ethylene oxidation over a silver catalyst in a cooled, well-mixed
    gas-phase reactor: ``C₂H₄ + ½O₂ → C₂H₄O`` (wanted) and the two combustion
    reactions of ethylene and of ethylene oxide.  With
    ``r_1 = e^{γ_1/x_4}(x_2 x_4)^{1/2}``, ``r_2 = e^{γ_2/x_4}(x_2 x_4)^{1/4}``,
    ``r_3 = e^{γ_3/x_4}(x_3 x_4)^{1/2}`` and the constants of
    :data:`ETHYLENE_OXIDE` (confirmed against the MathWorks implementation):

    .. math::

        ẋ_1 &= u_1 (1 - x_1 x_4) \\
        ẋ_2 &= u_1 (u_2 - x_2 x_4) - A_1 r_1 - A_2 r_2 \\
        ẋ_3 &= -u_1 x_3 x_4 + A_1 r_1 - A_3 r_3 \\
        ẋ_4 &= \big(u_1 (1 - x_4) + B_1 r_1 + B_2 r_2 + B_3 r_3 - B_4 (x_4 - T_c)\big) / x_1 .

    The economic cost is the negative production rate of ethylene oxide,
    ``ℓ_c = -u_1 x_3 x_4``, as in the MathWorks example (Ellis & Christofides
    maximise the yield ``∫u_1 x_3 x_4 / ∫u_1 u_2``, whose denominator the
    average feed constraint fixes; recalled, not confirmed against the
    text).  Input bounds ``u_1 ∈ [0.0704, 0.7042]``,
    ``u_2 ∈ [0.2465, 2.4648]`` as recalled from Ellis & Christofides' papers
    (**not confirmed** against their text).

    With the average constraint, periodic operation gives a higher yield
    than the best steady state (Özgülşen et al. 1992; Ellis & Christofides,
    "Economic model predictive control of an ethylene oxide reactor" and
    later papers), so the OCP with that constraint is not dissipative at the
    optimal steady state.  **This variant differs**: with the constraint
    pointwise, periodic operation cannot trade a high feed now against a
    low feed later, and its optimal steady state need not be the one of the
    literature.  With ``T_c = 1.1`` the optimum is ``ū_2 ≈ 1.62``,
    ``ū_1 = 0.175/ū_2``, production rate 0.01557: the MathWorks example
    reports 0.0156 at a feed concentration of 1.6 (its sweep step is 0.1).
    With ``T_c = 1.0`` the optimum lies on the bound ``u_2 ≤ 2.4648`` and
    on the feed limit.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.ethylene_oxide(T_c=1.1)
    >>> prob.nx, prob.nu, prob.nh
    (4, 2, 1)
    >>> ss = lq.solve_steady_state(prob)
    >>> print(round(-ss.cost / prob.continuous["h"], 4), round(float(ss.u[1]), 2))
    0.0156 1.62
    """
    c = ETHYLENE_OXIDE

    def ode(x, u):
        r1 = ca.exp(c["gamma1"] / x[3]) * ca.sqrt(x[1] * x[3])
        r2 = ca.exp(c["gamma2"] / x[3]) * (x[1] * x[3]) ** 0.25
        r3 = ca.exp(c["gamma3"] / x[3]) * ca.sqrt(x[2] * x[3])
        return ca.vertcat(
            u[0] * (1 - x[0] * x[3]),
            u[0] * (u[1] - x[1] * x[3]) - c["A1"] * r1 - c["A2"] * r2,
            -u[0] * x[2] * x[3] + c["A1"] * r1 - c["A3"] * r3,
            (u[0] * (1 - x[3]) + c["B1"] * r1 + c["B2"] * r2 + c["B3"] * r3 - c["B4"] * (x[3] - T_c)) / x[0],
        )

    def cost(x, u):
        return -u[0] * x[2] * x[3]

    constraints = None if feed is None else (lambda x, u: u[0] * u[1] - feed)
    return EconomicOCP.from_ode(
        ode, cost, 4, 2, h, method=method, steps=steps,
        x_bounds=([None, 0.0, 0.0, None], None), u_bounds=([0.0704, 0.2465], [0.7042, 2.4648]),
        constraints=constraints, name=f"ethylene-oxide-Tc{T_c:g}",
        x_names=("x_1 (density)", "x_2 (C2H4)", "x_3 (C2H4O)", "x_4 (temperature)"),
        u_names=("u_1 (feed flow)", "u_2 (C2H4 feed conc.)"),
        sample_box=([0.8, 0.2, 0.01, 0.9], [1.2, 2.4, 0.3, 1.2]))


# --------------------------------------------------------------------------------------
# Jacketed CSTR (Heidarinejad, Liu & Christofides 2012)
# --------------------------------------------------------------------------------------

#: Parameters of the CSTR benchmark of Heidarinejad, Liu & Christofides (2012) and Ellis &
#: Christofides (2014): ``A → B``, second order, heat input ``Q``.
ELLIS_CSTR = {
    "F": 5.0, "V": 1.0,                    # m³/h, m³
    "T0": 300.0,                           # K, feed temperature
    "k0": 8.46e6,                          # m³/(kmol h)
    "E": 5.0e4, "R": 8.314,                # kJ/kmol, kJ/(kmol K)
    "dH": -1.15e4,                         # kJ/kmol
    "rho": 1000.0, "Cp": 0.231,            # kg/m³, kJ/(kg K)
}


def jacketed_cstr(h: float = 0.01, *, T_max: float = 420.0, UA_c: float = 1000.0, T_cw: float = 300.0,
                  method: str = "rk4", steps: int = 2) -> EconomicOCP:
    r"""The CSTR of the Lyapunov-based EMPC literature with a heat-removal limit active at the optimum.

    Parameters
    ----------
    h : float
        Sampling time in hours (0.01 h, the sampling period of the cited
        papers).
    T_max : float
        Upper bound on the reactor temperature (K).  **Our addition**: the
        cited papers bound the state by a Lyapunov level set instead.
    UA_c, T_cw : float
        Heat-removal capacity of the jacket: the heat withdrawn, ``-Q``, is at
        most ``UA_c (T - T_cw)`` (kJ/(h K), K).  **Our addition**, chosen so
        that the limit is active at the optimum.
    method, steps
        Discretisation (:meth:`EconomicOCP.from_ode`).

    Returns
    -------
    EconomicOCP
        States ``C_A`` (kmol/m³) and ``T`` (K); inputs ``C_A0`` (feed
        concentration, kmol/m³, in ``[0.5, 7.5]``) and ``Q`` (heat input,
        kJ/h, in ``[-5·10⁵, 5·10⁵]``); one path constraint, the heat-removal
        limit ``h[0] = (-Q - UA_c (T - T_cw)) / 10⁵ ≤ 0`` (scaled to
        10⁵ kJ/h).

    Notes
    -----
    Model and data of Heidarinejad, Liu & Christofides, "Economic model
    predictive control of nonlinear process systems using Lyapunov
    techniques", AIChE J. 58 (2012) 855–870, also used by Ellis &
    Christofides (e.g. Ind. Eng. Chem. Res. 53 (2014)); the values in
    :data:`ELLIS_CSTR` and the input ranges ``C_A0 = 4 ± 3.5``,
    ``Q = 0 ± 5·10⁵`` are confirmed against a public re-implementation, not
    the papers' text:

    .. math::

        Ċ_A &= \tfrac{F}{V}(C_{A0} - C_A) - k_0 e^{-E/(RT)} C_A^2 \\
        Ṫ &= \tfrac{F}{V}(T_0 - T) - \tfrac{ΔH k_0}{ρ C_p} e^{-E/(RT)} C_A^2 + \tfrac{Q}{ρ C_p V}.

    The economic cost is the negative production rate of B,
    ``ℓ_c = -k_0 e^{-E/(RT)} C_A²`` (kmol/(m³ h)), the economic measure of
    the cited papers, integrated over each interval.  The papers add an
    average constraint ``C_A0`` = 4 kmol/m³ on the feed and find
    time-varying operation better than the steady state; this variant has
    no average constraint.  Instead, production is limited by heat
    removal: the reaction is exothermic and faster at high ``T``, so the
    optimum sits at ``T = T_max`` with the jacket at its capacity
    (``h[0]`` active with a positive multiplier), and ``C_A0`` and ``Q``
    are interior (about 6.6 kmol/m³ and ``-1.2·10⁵`` kJ/h for the
    defaults).  The steady state is open-loop unstable.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.jacketed_cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> [n for n, m in zip(prob.g_names(), ss.mu) if m > 1e-6]
    ['x[1] <= ub', 'h[0] <= 0']
    """
    p = ELLIS_CSTR
    a = p["F"] / p["V"]

    def rate(x):
        return p["k0"] * ca.exp(-p["E"] / (p["R"] * x[1])) * x[0] ** 2

    def ode(x, u):
        r = rate(x)
        return ca.vertcat(a * (u[0] - x[0]) - r,
                          a * (p["T0"] - x[1]) - p["dH"] / (p["rho"] * p["Cp"]) * r
                          + u[1] / (p["rho"] * p["Cp"] * p["V"]))

    def cost(x, u):
        return -rate(x)

    def heat_removal(x, u):
        return (-u[1] - UA_c * (x[1] - T_cw)) / 1e5

    return EconomicOCP.from_ode(
        ode, cost, 2, 2, h, method=method, steps=steps,
        x_bounds=([0.0, None], [None, T_max]), u_bounds=([0.5, -5e5], [7.5, 5e5]),
        constraints=heat_removal, name="jacketed-cstr", x_names=("C_A", "T"), u_names=("C_A0", "Q"),
        sample_box=([0.5, 330.0], [4.0, T_max]))


# --------------------------------------------------------------------------------------
# Evaporator (Newell & Lee 1989; Amrit, Rawlings & Biegler 2013)
# --------------------------------------------------------------------------------------

#: Constants of the forced-circulation evaporator (Newell & Lee 1989) as used by Amrit,
#: Rawlings & Biegler (2013) and Zanon, Gros & Diehl (2016); names of the tunempc example.
EVAPORATOR = {
    "a": 0.5616, "b": 0.3126, "c": 48.43, "d": 0.507, "e": 55.0, "f": 0.1538, "g": 90.0, "h": 0.16,
    "M": 20.0, "C": 4.0, "UA2": 6.84, "Cp": 0.07, "lam": 38.5, "lams": 36.6,
    "F1": 10.0, "X1": 5.0, "F3": 50.0, "T1": 40.0, "T200": 25.0,
}


def evaporator(h: float = 1.0, *, method: str = "rk4", steps: int = 1) -> EconomicOCP:
    r"""The forced-circulation evaporator (Newell & Lee 1989) with the economics of Amrit et al. (2013).

    Parameters
    ----------
    h : float
        Sampling time in minutes (1 min as in the tunempc example).
    method, steps
        Discretisation (:meth:`EconomicOCP.from_ode`).

    Returns
    -------
    EconomicOCP
        States ``X2`` (product composition, %, ``≥ 25``) and ``P2`` (operating
        pressure, kPa, in ``[40, 80]``); inputs ``P100`` (steam pressure, kPa)
        and ``F200`` (cooling-water flow, kg/min), both in ``[0, 400]``.

    Notes
    -----
    Newell & Lee, *Applied Process Control: A Case Study*, Prentice Hall
    (1989); in economic MPC: Amrit, Rawlings & Biegler, "Optimizing process
    economics online using model predictive control", Comput. Chem. Eng. 58
    (2013) 334–343, and Zanon, Gros & Diehl, "A tracking MPC formulation
    that is locally equivalent to economic MPC", J. Process Control 45
    (2016), Sec. 8.  The data, :data:`EVAPORATOR`, are those of the tunempc
    example (github:jdeschut/tunempc, ``examples/evaporation_process``):

    .. math::

        T_2 &= a P_2 + b X_2 + c, \quad T_3 = d P_2 + e, \quad T_{100} = f P_{100} + g,
        \quad UA_1 = h (F_1 + F_3) \\
        Q_{100} &= UA_1 (T_{100} - T_2), \quad F_{100} = Q_{100}/λ_s, \quad
        Q_{200} = \frac{UA_2 (T_3 - T_{200})}{1 + UA_2/(2 C_p F_{200})}, \quad F_5 = Q_{200}/λ \\
        F_4 &= (Q_{100} - F_1 C_p (T_2 - T_1))/λ, \quad F_2 = F_1 - F_4 \\
        M Ẋ_2 &= F_1 X_1 - F_2 X_2, \qquad C Ṗ_2 = F_4 - F_5 .

    Running cost (Amrit et al. 2013): ``ℓ_c = 10.09 (F_2 + F_3) + 600 F_100
    + 0.6 F_200``, integrated over each interval.  Bounds (Amrit et al.):
    ``X_2 ≥ 25``, ``40 ≤ P_2 ≤ 80``, ``P_100 ≤ 400``, ``F_200 ≤ 400``; the
    lower bounds 0 on the inputs are physical (not in the source).

    The optimum lies on the bound ``X_2 ≥ 25`` (the product specification):
    ``x̄ = (25, 49.743)``, ``ū = (191.713, 215.888)``, the optimal steady
    state that the tunempc example starts from (Amrit et al. 2013 report
    the same point, recalled and not confirmed against the text).

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> ss = lq.solve_steady_state(lq.models.evaporator())
    >>> print(np.round(ss.x, 3), np.round(ss.u, 3))
    [25.    49.743] [191.713 215.888]
    """
    d = EVAPORATOR

    def flows(x, u):
        X2, P2, P100, F200 = x[0], x[1], u[0], u[1]
        T2 = d["a"] * P2 + d["b"] * X2 + d["c"]
        T3 = d["d"] * P2 + d["e"]
        T100 = d["f"] * P100 + d["g"]
        UA1 = d["h"] * (d["F1"] + d["F3"])
        Q100 = UA1 * (T100 - T2)
        F100 = Q100 / d["lams"]
        Q200 = d["UA2"] * (T3 - d["T200"]) / (1.0 + d["UA2"] / (2.0 * d["Cp"] * F200))
        F5 = Q200 / d["lam"]
        F4 = (Q100 - d["F1"] * d["Cp"] * (T2 - d["T1"])) / d["lam"]
        F2 = d["F1"] - F4
        return F2, F4, F5, F100

    def ode(x, u):
        F2, F4, F5, _ = flows(x, u)
        return ca.vertcat((d["F1"] * d["X1"] - F2 * x[0]) / d["M"], (F4 - F5) / d["C"])

    def cost(x, u):
        F2, _, _, F100 = flows(x, u)
        return 10.09 * (F2 + d["F3"]) + 600.0 * F100 + 0.6 * u[1]

    return EconomicOCP.from_ode(
        ode, cost, 2, 2, h, method=method, steps=steps,
        x_bounds=([25.0, 40.0], [None, 80.0]), u_bounds=([0.0, 0.0], [400.0, 400.0]),
        name="evaporator", x_names=("X2", "P2"), u_names=("P100", "F200"),
        sample_box=([25.0, 40.0], [50.0, 80.0]))


# --------------------------------------------------------------------------------------
# Optimal growth (Brock & Mirman 1972) in discrete time
# --------------------------------------------------------------------------------------

def growth(A: float = 5.0, alpha: float = 0.34, *, eps: float = 1e-6, x_max: "float | None" = None) -> EconomicOCP:
    r"""The Brock–Mirman optimal growth model in discrete time, as used in economic MPC.

    Parameters
    ----------
    A, alpha : float
        Productivity and capital exponent (published: ``A = 5``, ``α = 0.34``).
    eps : float
        Margin of the consumption constraint ``u - A x^α + eps ≤ 0`` (keeps the
        logarithm finite).
    x_max : float, optional
        Upper bound on the capital stock (none by default).

    Returns
    -------
    EconomicOCP
        State ``x`` (capital stock, ``≥ 0``), input ``u`` (capital of the next
        period, ``≥ 0``), one path constraint ``h[0] = u - A x^α + eps ≤ 0``.

    Notes
    -----
    Brock & Mirman, J. Econ. Theory 4 (1972) 479–513; in economic MPC:
    Grüne, "Economic receding horizon control without terminal
    constraints", Automatica 49 (2013) 725–734, and Grüne & Stieler, J.
    Process Control 24 (2014) 1187–1196, with ``A = 5``, ``α = 0.34``:

    .. math:: x^+ = u, \qquad ℓ(x, u) = -\ln(A x^α - u), \qquad 0 \le u < A x^α .

    ``A x^α - u`` is the consumption of the period.  Undiscounted, the
    optimal steady state solves ``α A x̄^{α-1} = 1``:
    ``x̄ = ū = (α A)^{1/(1-α)} ≈ 2.2344`` (the value quoted by Grüne), with
    cost ``-ln(x̄ (1/α - 1))``.  (With a discount factor ``β`` it would solve
    ``α β A x̄^{α-1} = 1``; lqempc's OCP is undiscounted.)  The published
    state constraint set could not be confirmed; this variant bounds ``x``
    and ``u`` below by 0 only (``x_max`` adds an upper bound) and samples
    ``x, u ∈ [0.1, 6]``.

    Examples
    --------
    >>> import lqempc as lq
    >>> ss = lq.solve_steady_state(lq.models.growth())
    >>> print(round(float(ss.x[0]), 4), round(float(ss.u[0]), 4))
    2.2344 2.2344
    """

    def dynamics(x, u):
        return ca.vertcat(u[0])

    def stage_cost(x, u):
        return -ca.log(A * x[0] ** alpha - u[0])

    def consumption(x, u):
        return u[0] - A * x[0] ** alpha + eps

    return EconomicOCP(dynamics, stage_cost, 1, 1, x_bounds=([0.0], [x_max]), u_bounds=([0.0], None),
                       constraints=consumption, name="growth", x_names=("x (capital)",),
                       u_names=("u (next capital)",), sample_box=([0.1, 0.1], [6.0, 6.0]))


# --------------------------------------------------------------------------------------
# Quadruple tank (Johansson 2000)
# --------------------------------------------------------------------------------------

#: Johansson's quadruple-tank parameters (IEEE TCST 8 (2000) 456–465, Table I and II):
#: areas in cm², pump gains in cm³/(V s), g in cm/s².
QUADRUPLE_TANK = {
    "A": (28.0, 32.0, 28.0, 32.0), "a": (0.071, 0.057, 0.071, 0.057), "g": 981.0, "kc": 0.50,
    "minimum_phase": {"k": (3.33, 3.35), "gamma": (0.70, 0.60), "v0": (3.00, 3.00),
                      "h0": (12.4, 12.7, 1.8, 1.4)},
    "nonminimum_phase": {"k": (3.14, 3.29), "gamma": (0.43, 0.34), "v0": (3.15, 3.15),
                         "h0": (12.6, 13.0, 4.8, 4.9)},
}


def quadruple_tank(h: float = 5.0, *, setting: str = "minimum_phase", energy_price: float = 0.5,
                   water_price: float = 0.9, h_max: float = 20.0, v_max: float = 10.0,
                   method: str = "rk4", steps: int = 1) -> EconomicOCP:
    r"""Johansson's quadruple tank with an economic cost: pumping energy against water delivered.

    Parameters
    ----------
    h : float
        Sampling time in seconds (the time constants are 23–90 s).
    setting : {"minimum_phase", "nonminimum_phase"}
        Johansson's operating conditions P₋ (valves ``γ = (0.70, 0.60)``)
        and P₊ (``γ = (0.43, 0.34)``), with their pump gains.
    energy_price, water_price : float
        ``c_e`` (per V² s) and ``p_w`` (per cm³) of the economic cost.
    h_max, v_max : float
        Upper bounds on the levels (cm) and pump voltages (V).
    method, steps
        Discretisation (:meth:`EconomicOCP.from_ode`).

    Returns
    -------
    EconomicOCP
        States ``h_1 … h_4`` (levels, cm, in ``[0, h_max]``; tanks 1 and 2 are
        the lower ones), inputs ``v_1, v_2`` (pump voltages, V, in
        ``[0, v_max]``).

    Notes
    -----
    Johansson, "The quadruple-tank process: a multivariable laboratory
    process with an adjustable zero", IEEE Trans. Control Syst. Technol. 8
    (2000) 456–465, with the data of :data:`QUADRUPLE_TANK` (confirmed
    against public implementations):

    .. math::

        ḣ_1 &= -\tfrac{a_1}{A_1}\sqrt{2 g h_1} + \tfrac{a_3}{A_1}\sqrt{2 g h_3} + \tfrac{γ_1 k_1}{A_1} v_1, &
        ḣ_2 &= -\tfrac{a_2}{A_2}\sqrt{2 g h_2} + \tfrac{a_4}{A_2}\sqrt{2 g h_4} + \tfrac{γ_2 k_2}{A_2} v_2, \\
        ḣ_3 &= -\tfrac{a_3}{A_3}\sqrt{2 g h_3} + \tfrac{(1-γ_2) k_2}{A_3} v_2, &
        ḣ_4 &= -\tfrac{a_4}{A_4}\sqrt{2 g h_4} + \tfrac{(1-γ_1) k_1}{A_4} v_1 .

    **The economic cost is ours** (no EMPC use of this process with a
    published economic cost could be confirmed): pumping energy at price
    ``c_e`` against the water delivered by the two lower tanks at price
    ``p_w``,

    .. math:: ℓ_c = c_e (v_1^2 + v_2^2) - p_w (a_1 \sqrt{2 g h_1} + a_2 \sqrt{2 g h_2}),

    integrated over each interval.  At a steady state the outflow equals the
    pumped flow ``k_1 v_1 + k_2 v_2``, so the optimal steady state is
    ``v̄_i = p_w k_i / (2 c_e)`` in closed form (``(2.997, 3.015)`` V for the
    defaults, next to Johansson's operating point ``v₀ = (3, 3)`` V); the
    levels follow from the mass balances.  The bounds ``h_max = 20`` cm and
    ``v_max = 10`` V are ours (the tank height and pump range of the
    published rig could not be confirmed).

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> ss = lq.solve_steady_state(lq.models.quadruple_tank())
    >>> print(np.round(ss.u, 3))
    [2.997 3.015]
    """
    if setting not in ("minimum_phase", "nonminimum_phase"):
        raise ModelError(f"unknown quadruple-tank setting {setting!r}: expected 'minimum_phase' or "
                         "'nonminimum_phase'")
    q = QUADRUPLE_TANK
    A, a, g = q["A"], q["a"], q["g"]
    k, gam = q[setting]["k"], q[setting]["gamma"]

    def out(x, i):
        return a[i] * ca.sqrt(2 * g * x[i])

    def ode(x, u):
        return ca.vertcat(
            (-out(x, 0) + out(x, 2) + gam[0] * k[0] * u[0]) / A[0],
            (-out(x, 1) + out(x, 3) + gam[1] * k[1] * u[1]) / A[1],
            (-out(x, 2) + (1 - gam[1]) * k[1] * u[1]) / A[2],
            (-out(x, 3) + (1 - gam[0]) * k[0] * u[0]) / A[3],
        )

    def cost(x, u):
        return energy_price * (u[0] ** 2 + u[1] ** 2) - water_price * (out(x, 0) + out(x, 1))

    return EconomicOCP.from_ode(
        ode, cost, 4, 2, h, method=method, steps=steps,
        x_bounds=([0.0] * 4, [h_max] * 4), u_bounds=([0.0, 0.0], [v_max, v_max]),
        name=f"quadruple-tank-{setting}", x_names=("h_1", "h_2", "h_3", "h_4"), u_names=("v_1", "v_2"))


# --------------------------------------------------------------------------------------
# Linear example of Grüne (2013) / Grüne & Pannek (2017)
# --------------------------------------------------------------------------------------

def gruene_linear(x_max: float = 2.0, u_max: float = 3.0) -> EconomicOCP:
    r"""The scalar linear economic example ``x⁺ = 2x + u``, ``ℓ = u²`` (Grüne 2013; Grüne & Pannek 2017).

    Parameters
    ----------
    x_max, u_max : float
        Bounds ``X = [-x_max, x_max]``, ``U = [-u_max, u_max]`` (published:
        2 and 3).

    Returns
    -------
    EconomicOCP
        State ``x ∈ [-2, 2]``, input ``u ∈ [-3, 3]``.

    Notes
    -----
    Grüne & Pannek, *Nonlinear Model Predictive Control*, 2nd ed., Springer
    (2017), Example 8.1 (confirmed against the book's published MATLAB code,
    ``example_8_1.m``); also in Grüne, Automatica 49 (2013).

    .. math:: x^+ = 2x + u, \qquad ℓ(x, u) = u^2 .

    The cost does not penalise the state, so it is not positive definite
    with respect to the optimal steady state ``x̄ = ū = 0`` (every steady
    state has ``u = -x``, cost ``x²``); its Hessian ``diag(0, 2)`` is
    positive *semi*definite and singular, not indefinite.  The system is
    open-loop unstable; ``λ̄ = 0``.  (A published linear example with an
    indefinite cost, and a published non-dissipative linear one, could not
    be confirmed from the sources available; see
    :func:`lqempc.models.lq_example` and :func:`lqempc.models.indefinite_storage`
    for lqempc's own indefinite examples.)

    Examples
    --------
    >>> import lqempc as lq
    >>> ss = lq.solve_steady_state(lq.models.gruene_linear())
    >>> print(round(float(ss.x[0]), 8) + 0.0, round(float(ss.u[0]), 8) + 0.0)
    0.0 0.0
    """

    def dynamics(x, u):
        return ca.vertcat(2 * x[0] + u[0])

    def stage_cost(x, u):
        return u[0] ** 2

    return EconomicOCP(dynamics, stage_cost, 1, 1, x_bounds=([-x_max], [x_max]), u_bounds=([-u_max], [u_max]),
                       name="gruene-linear", x_names=("x",), u_names=("u",))


# --------------------------------------------------------------------------------------
# Diehl–Amrit–Rawlings CSTR with a CVODES integrator
# --------------------------------------------------------------------------------------

def cstr_cvodes(h: float = 0.1, *, cost: str = "integrate", abstol: float = 1e-10,
                reltol: float = 1e-10) -> EconomicOCP:
    r"""The Diehl–Amrit–Rawlings reactor with a CVODES integrator as dynamics.

    Parameters
    ----------
    h : float
        Sampling time (min); the paper's Euler model is ``h = 0.1``.
    cost : {"integrate", "sample"}
        ``"integrate"`` (default): the stage cost is the integral of the
        running cost over the interval, a quadrature of the same CVODES
        integrator (a ``casadi.Function`` of ``(x, u)``); ``"sample"``:
        ``h · ℓ_c(x_k, u_k)``.
    abstol, reltol : float
        CVODES tolerances.

    Returns
    -------
    EconomicOCP
        State ``x = [x_A, x_B] ∈ [0, 1]²``, input ``u ∈ [0, 20]``; ``dynamics``
        is the ``casadi.integrator`` itself (called as ``F(x0=x, p=u)["xf"]``).
        lqempc warns once per integrator that the call cannot be expanded to
        SX (each evaluation, and every derivative, goes through CVODES).

    Notes
    -----
    Diehl, Amrit & Rawlings, "A Lyapunov function for economic optimizing
    model predictive control", IEEE Trans. Autom. Control 56 (2011) 703–707:

    .. math::

        ẋ_A = u (1 - x_A)/10 - 1.2 x_A, \qquad ẋ_B = -u x_B/10 + 1.2 x_A,

    with the running cost of the paper's example (eq. (18), see
    :func:`lqempc.models.cstr`) ``ℓ_c = -2 u x_B + 0.5 u + 0.1 (u - 12)²``.
    The equilibria are ``x_A = u/(u + 12)``, ``x_B = 12/(u + 12)``; the
    optimal one is ``x̄ = (0.5, 0.5)``, ``ū = 12`` with ``ℓ_c = -6``, so
    ``ℓ(x̄, ū) = -6 h`` for either cost option.  With the integrated cost the
    steady-state multiplier is the continuous-time adjoint,
    ``λ̄ = (-10, -20)``: ``h`` times the paper's ``λ̄ = (-100, -200)`` of its
    Euler model (whose stage cost is ``ℓ_c`` per step of length ``h``).

    Examples
    --------
    >>> import warnings
    >>> import lqempc as lq
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     prob = lq.models.cstr_cvodes()
    ...     ss = lq.solve_steady_state(prob)
    >>> print(ss.x.round(6), ss.u.round(6), round(ss.cost, 8))
    [0.5 0.5] [12.] -0.6
    """
    if cost not in ("integrate", "sample"):
        raise ModelError(f"unknown cost option {cost!r}: expected 'integrate' or 'sample'")
    x, u = ca.MX.sym("x", 2), ca.MX.sym("u", 1)
    rhs = ca.vertcat(u[0] * (1 - x[0]) / 10 - 1.2 * x[0], -u[0] * x[1] / 10 + 1.2 * x[0])
    lc = -2 * u[0] * x[1] + 0.5 * u[0] + 0.1 * (u[0] - 12) ** 2
    opts = {"abstol": abstol, "reltol": reltol}
    dae = {"x": x, "p": u, "ode": rhs}
    if cost == "integrate":
        dae["quad"] = lc
    F = ca.integrator(f"cstr_cvodes_{cost}", "cvodes", dae, 0.0, float(h), opts)
    if cost == "integrate":
        xs, us = ca.MX.sym("x", 2), ca.MX.sym("u", 1)
        stage = ca.Function(f"cstr_cvodes_{cost}_cost", [xs, us], [F(x0=xs, p=us)["qf"]], ["x", "u"], ["l"])
    else:
        def stage(xx, uu):
            return h * (-2 * uu[0] * xx[1] + 0.5 * uu[0] + 0.1 * (uu[0] - 12) ** 2)
    return EconomicOCP(F, stage, 2, 1, x_bounds=([0.0, 0.0], [1.0, 1.0]), u_bounds=([0.0], [20.0]),
                       name=f"cstr-cvodes-{cost}", x_names=("x_A", "x_B"), u_names=("u",))


class ModelZoo(dict):
    """A registry of model factories: short name → factory returning an :class:`EconomicOCP`.

    ``lqempc.models.ZOO`` holds the built-in models (the paper's reactor, the
    benchmark ODEs and the literature models of :mod:`lqempc.models.literature`);
    every factory takes keyword arguments for its published variants.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.ZOO["evaporator"]()
    >>> prob.name, prob.nx, prob.nu
    ('evaporator', 2, 2)
    >>> {"cstr", "williams_otto", "growth"} <= set(lq.models.ZOO)
    True
    """

    def build(self, name: str, **kwargs) -> EconomicOCP:
        """Call the factory registered as ``name`` with ``kwargs``.

        Raises
        ------
        ModelError
            For an unknown name.

        Examples
        --------
        >>> import lqempc as lq
        >>> lq.models.ZOO.build("growth", A=5.0).name
        'growth'
        """
        if name not in self:
            raise ModelError(f"unknown model {name!r}: expected one of {sorted(self)}")
        return self[name](**kwargs)
