"""Skogestad's distillation column A: 41 stages, 82 states, a model of real-plant size.

Written here from the published equations (below); the tests check its steady
state against an independently written NLP and its LQ data against finite
differences.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..model.problem import EconomicOCP

__all__ = ["distillation_column", "COLUMN_A"]

#: Column A (Skogestad & Morari 1988; Skogestad's ``colamod.m``): stages (1 the reboiler, NT the total
#: condenser), feed stage, relative volatility, liquid time constant (min), feed (kmol/min, mole fraction,
#: liquid fraction), nominal holdup (kmol), nominal reflux and boilup (kmol/min), level-controller gains
COLUMN_A = {"NT": 41, "NF": 21, "alpha": 1.5, "taul": 0.063, "F": 1.0, "zF": 0.5, "qF": 1.0, "M0": 0.5,
            "L0": 2.70629, "V0": 3.20629, "KD": 10.0, "KB": 10.0, "D0": 0.5, "B0": 0.5}
#: the economic prices ($/kmol) of feed, boilup, distillate and bottoms
PRICES = {"pF": 1.0, "pV": 0.01, "pD": 2.0, "pB": 1.0}


def _rhs(p: dict):
    """``(x, u) -> (ẋ, ℓ_c)`` of column A in the LV configuration, vectorised over the stages."""
    NT, NF, a, taul, F, zF, qF, M0 = (p[k] for k in ("NT", "NF", "alpha", "taul", "F", "zF", "qF", "M0"))
    L0b = p["L0"] + qF * F  # liquid flow below the feed at the nominal point

    def flows(x):
        M = x[NT:]
        return p["D0"] + p["KD"] * (M[NT - 1] - M0), p["B0"] + p["KB"] * (M[0] - M0)

    def ode(x, u):
        c, M = x[:NT], x[NT:]
        LT, VB = u[0], u[1]
        D, B = flows(x)
        y = a * c[:NT - 1] / (1 + (a - 1) * c[:NT - 1])  # vapour leaving stages 1..NT-1
        stage = np.arange(1, NT)  # 1-based stage of each vapour stream
        V = ca.vertcat(*[VB + ((1 - qF) * F if s >= NF else 0.0) for s in stage])  # vapour from stage s to s+1
        # liquid leaving stages 2..NT-1 (Francis weir, linearised), then the reflux from the condenser
        inner = np.arange(2, NT)
        L = ca.vertcat(*[(L0b if s <= NF else p["L0"]) + (M[s - 1] - M0) / taul for s in inner], LT)  # stages 2..NT
        # total and light-component balances of stages 1..NT
        Lin, cin = ca.vertcat(L, 0), ca.vertcat(c[1:], 0)  # liquid into stage s comes from s+1
        Vin, yin = ca.vertcat(0, V), ca.vertcat(0, y)  # vapour into stage s comes from s-1
        Lout = ca.vertcat(B, L[:NT - 2], LT + D)  # liquid (or product) leaving stage s
        Vout = ca.vertcat(V, 0)
        yout = ca.vertcat(y, 0)
        feed = np.zeros(NT)
        feed[NF - 1] = F
        dM = Lin - Lout + Vin - Vout + feed
        dMc = Lin * cin - Lout * c + Vin * yin - Vout * yout + feed * zF
        return ca.vertcat((dMc - c * dM) / M, dM)

    def cost(x, u):
        D, B = flows(x)
        return PRICES["pF"] * F + PRICES["pV"] * u[1] - PRICES["pD"] * D - PRICES["pB"] * B

    return ode, cost


def distillation_column(steps: int = 15, h: float = 1.0, *, method: str = "rk4", evaluation: str = "auto",
                        x_D_min: float = 0.99, **data) -> EconomicOCP:
    r"""Skogestad's column A in the LV configuration, with an economic cost: 82 states, 2 inputs.

    Parameters
    ----------
    steps : int
        Integrator steps per sample (the model is stiff: explicit RK4 needs
        about 15 per minute).
    h : float
        Sampling time (min).
    method, evaluation
        Of :meth:`EconomicOCP.from_ode` (``auto`` composes the 15 RK4 substeps:
        written out, the map has 60 000 SX nodes and its Lagrangian Hessian
        9.3 million).
    x_D_min : float
        The distillate purity bound ``x_D = x_41 >= 0.99``, active at the optimum.
    **data
        Changes to :data:`COLUMN_A` (the feed ``F``, ``zF``, ``qF``, …).

    Returns
    -------
    EconomicOCP
        States ``x_1..x_41`` (light-component liquid mole fractions, stage 1
        the reboiler, 41 the condenser) and ``M_1..M_41`` (holdups, kmol);
        inputs ``L_T`` (reflux) and ``V_B`` (boilup), kmol/min, in ``[0, 10]``.

    Notes
    -----
    Column A of S. Skogestad and M. Morari, "Understanding the dynamic
    behavior of distillation columns", Ind. Eng. Chem. Res. 27 (1988)
    1848–1862, as in Skogestad's MATLAB files ``colamod.m`` and ``cola_lv.m``
    (S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*,
    Wiley 2005): a binary mixture, constant relative volatility
    :math:`\alpha = 1.5`, :math:`y = \alpha x / (1 + (\alpha - 1) x)`,
    constant molar flows, no vapour holdup, the feed (saturated liquid,
    :math:`F = 1`, :math:`z_F = 0.5`) on stage 21, and linearised Francis weir
    flows :math:`L_i = L_{0,i} + (M_i - M_0)/\tau_L`, :math:`\tau_L = 0.063` min.
    Stage balances, :math:`i = 1..41`,

    .. math:: \dot M_i = L_{i+1} - L_i + V_{i-1} - V_i + F\delta_{i,21}, \qquad
              \tfrac{d}{dt}(M_i x_i) = L_{i+1}x_{i+1} - L_i x_i + V_{i-1}y_{i-1} - V_i y_i + F z_F\delta_{i,21},

    with the bottoms :math:`B` leaving the reboiler and the distillate
    :math:`D` the condenser.  LV configuration: the levels are held by
    proportional controllers, :math:`D = 0.5 + 10(M_D - 0.5)`,
    :math:`B = 0.5 + 10(M_B - 0.5)`.  At the nominal inputs
    :math:`L_T = 2.70629`, :math:`V_B = 3.20629` the steady state has
    :math:`x_D = 0.99`, :math:`x_B = 0.01`.

    The economic stage cost (integrated over the sample) is
    :math:`p_F F + p_V V_B - p_D D - p_B B` with :math:`p_F = 1`,
    :math:`p_V = 0.01`, :math:`p_D = 2`, :math:`p_B = 1` $/kmol, the prices
    of the public code of E. Suwartadi, V. Kungurtsev and J. Jäschke,
    "Sensitivity-based economic NMPC with a path-following approach",
    Processes 5 (2017) 8 (read from that code, not checked against the
    paper's text); the purity bound :math:`x_D \ge 0.99` holds it at the
    optimum.  Our bounds: compositions in :math:`[0, 1]`, tray holdups in
    :math:`[0.2, 1.5]`, reboiler and condenser holdups in :math:`[0.45, 1.5]`
    (so that :math:`B, D \ge 0`), :math:`0 \le L_T, V_B \le 10`.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.distillation_column()
    >>> prob.nx, prob.nu, prob.evaluation
    (82, 2, 'compose')
    """
    p = dict(COLUMN_A)
    unknown = set(data) - set(p)
    if unknown:
        from ..exceptions import ModelError

        raise ModelError(f"unknown column data {sorted(unknown)}: expected some of {sorted(p)}")
    p.update(data)
    NT = int(p["NT"])
    ode, cost = _rhs(p)
    xlb = np.concatenate([np.zeros(NT), np.full(NT, 0.2)])
    xub = np.concatenate([np.ones(NT), np.full(NT, 1.5)])
    xlb[NT - 1] = x_D_min
    xlb[NT] = xlb[2 * NT - 1] = 0.45
    names = [f"x{i + 1}" for i in range(NT)] + [f"M{i + 1}" for i in range(NT)]
    return EconomicOCP.from_ode(ode, cost, 2 * NT, 2, h, method=method, steps=steps, evaluation=evaluation,
                                x_bounds=(xlb, xub), u_bounds=([0.0, 0.0], [10.0, 10.0]), x_names=names,
                                u_names=["L_T", "V_B"], name="distillation-column-A")


def nominal_guess(prob: EconomicOCP) -> np.ndarray:
    """``[x; u]`` at Skogestad's nominal inputs: the steady state of the ODE (a rootfinder), a start for the
    steady-state problem."""
    NT = prob.nx // 2
    fc = prob.continuous["fc"]
    x = ca.SX.sym("x", prob.nx)
    u = np.array([COLUMN_A["L0"], COLUMN_A["V0"]])
    rf = ca.rootfinder("column_nominal", "newton", ca.Function("g", [x], [fc(x, u)[0]]), {"abstol": 1e-13})
    guess = np.concatenate([np.linspace(0.01, 0.99, NT), np.full(NT, COLUMN_A["M0"])])
    return np.concatenate([np.asarray(rf(guess), float).ravel(), u])
