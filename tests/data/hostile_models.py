import casadi as ca
import lqempc as lq


def not_dissipative():
    """x+ = x + u, ℓ = x² - 3u²: interior steady state, no storage."""
    return lq.EconomicOCP(lambda x, u: x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
                          x_bounds=([-1], [1]), u_bounds=([-1], [1]), name="not-dissipative")


def no_steady_state():
    """x+ = x + 1: no steady state exists."""
    return lq.EconomicOCP(lambda x, u: x + 1 + 0 * u, lambda x, u: x[0] ** 2 + u[0] ** 2, 1, 1,
                          x_bounds=([-5], [5]), u_bounds=([-1], [1]), name="no-steady-state")


def tank3():
    """Three tanks in series, continuous time, economic cost, unbounded third level."""
    def ode(x, u):
        return ca.vertcat(u[0] - 0.5 * ca.sqrt(x[0] + 1e-6), 0.5 * ca.sqrt(x[0] + 1e-6) - 0.4 * ca.sqrt(x[1] + 1e-6),
                          0.4 * ca.sqrt(x[1] + 1e-6) - 0.3 * x[2])
    return lq.EconomicOCP.from_ode(ode, lambda x, u: (u[0] - 0.6) ** 2 - 0.5 * x[2] + 0.1 * x[0] ** 2, 3, 1, 0.5,
                                   x_bounds=([0, 0, 0], [4, 4, None]), u_bounds=([0], [2]),
                                   sample_box=([0, 0, 0], [4, 4, 4]), name="tank3",
                                   x_names=["h1", "h2", "h3"], u_names=["q_in"])


def noisy():
    """ℓ has sqrt(x + 0.5): the multi-start evaluates it below -0.5 and CasADi warns (NaN)."""
    return lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: (x[0] - 0.5) ** 2 + u[0] ** 2
                          + 0.1 * ca.sqrt(x[0] + 0.5), 1, 1, x_bounds=([-1], [1]), u_bounds=([-1], [1]),
                          name="noisy")


def slow_mode():
    """Three states, the first uncontrollable with eigenvalue 0.95: every closed loop converges like 0.95^k.

    ℓ is strictly convex, so the model is strictly dissipative; a closed loop of 300 steps ends at
    0.95^300 ≈ 2e-7 > ρ = 1e-8, so Table 1 needs closed loops long enough for that mode."""
    import numpy as np

    A = np.diag([0.95, 0.5, 0.3])
    B = np.array([[0.0], [1.0], [0.5]])
    return lq.EconomicOCP(lambda x, u: ca.mtimes(A, x) + ca.mtimes(B, u),
                          lambda x, u: 0.5 * ca.sumsqr(x) + 0.5 * u[0] ** 2 - 0.3 * x[1] + 0.1 * x[2], 3, 1,
                          x_bounds=([-1, -1, -1], [1, 1, 1]), u_bounds=([-2], [2]), name="slow-mode")


def myopic():
    """x+ = x/2 + u, ℓ = u² − 2x: the optimal steady state (x̄, ū) = (4, 2).

    Scheme (ii) with horizon N applies u_0 = 2(1 − 2^{1−N}) (the free end sets the last input to 0,
    each earlier one adds half as much again), so its closed loop settles at x = 4(1 − 2^{1−N}):
    ρ(N) = 4·2^{1−N}, two thirds of the state box [0, 6] at N = 1."""
    return lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: u[0] ** 2 - 2 * x[0], 1, 1,
                          x_bounds=([0], [6]), u_bounds=([0], [3]), name="myopic")


def fishery(c=0.2, h=0.5, r=1.0, K=1.0, p=1.0):
    """A harvested fishery, x⁺ = x + h(r x(1 − x/K) − u), ℓ = −h(p − c/x)u: a singular OCP.

    The harvest u enters f and ℓ linearly (R = 0). The steady state is interior: x̄ = (K + c/p)/2,
    ū = r x̄(1 − x̄/K); S = −h c/x̄² and B = −h, so S B ≠ 0 iff c ≠ 0."""
    return lq.EconomicOCP(lambda x, u: x + h * (r * x * (1 - x / K) - u),
                          lambda x, u: -h * (p - c / x[0]) * u[0], 1, 1,
                          x_bounds=([0.05], [1.5]), u_bounds=([0.0], [1.0]), name=f"fishery-c{c:g}")


def storage_tanks():
    """Two storage tanks, linear dynamics and a linear cost: an LP at every horizon, optima at vertices.

    Each tank meets a fixed demand of 1 per step from two pumps of capacity 0.5 (prices 1 and 1 in tank 1,
    2 and 2 in tank 2) and a transfer t from tank 1 to tank 2 (price 0.5); storage costs 0.1 per unit and
    step. The steady state is x̄ = 0 with every pump at its bound: unique in (x̄, ū), but the two pumps of a
    tank are interchangeable, so from x̂ = x̄ + Δ the OCP's solutions (which pump buys less) are not unique,
    nor are the steady state's multipliers (the vertex is degenerate)."""
    import numpy as np

    def f(x, u):
        return ca.vertcat(x[0] + u[0] + u[1] - u[4] - 1.0, x[1] + u[2] + u[3] + u[4] - 1.0)

    def ell(x, u):
        return u[0] + u[1] + 2.0 * u[2] + 2.0 * u[3] + 0.5 * u[4] + 0.1 * x[0] + 0.1 * x[1]

    return lq.EconomicOCP(f, ell, 2, 5, x_bounds=([0, 0], [10, 10]),
                          u_bounds=(np.zeros(5), [0.5, 0.5, 0.5, 0.5, 1.0]), name="storage-tanks",
                          x_names=["V1", "V2"], u_names=["p1a", "p1b", "p2a", "p2b", "transfer"])


def explicit_cubic():
    """ẋ = −x³ + u by explicit Euler, 5 substeps of 0.2 over h = 1: stable at x̄ = 1 but the integrator blows
    up from the box's far corner (x = 4: −17, 1.7e3, −1.7e9, 1.5e27, −1.2e81), finite but meaningless."""
    return lq.EconomicOCP.from_ode(lambda x, u: -x ** 3 + u, lambda x, u: (x[0] - 1) ** 2 + (u[0] - 1) ** 2, 1, 1,
                                   1.0, method="euler", steps=5, x_bounds=([0], [4]), u_bounds=([0], [3]),
                                   name="explicit-cubic")


def oscillator(theta=None, c=10.0):
    """x⁺ = R(θ)x + u, θ = 2π/10, ℓ = −|x|² + c|u|², |x_i|, |u_i| ≤ 1: the steady state x̄ = ū = 0 costs 0.

    The free motion is a rotation by 36°: a circle of radius 1 is a period-10 orbit with u = 0 and cost −1 per
    step. An orbit of period P must be closed by inputs against R^P − I, whose cost c|u|² outweighs the
    reward for every P ≤ 6; the best orbit has period 10 (2..12 searched)."""
    import numpy as np

    theta = 2 * np.pi / 10 if theta is None else theta
    R = ca.DM([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    return lq.EconomicOCP(lambda x, u: ca.mtimes(R, x) + u,
                          lambda x, u: -(x[0] ** 2 + x[1] ** 2) + c * (u[0] ** 2 + u[1] ** 2), 2, 2,
                          x_bounds=([-1, -1], [1, 1]), u_bounds=([-1, -1], [1, 1]), name="oscillator")


def jacketed_cstr_units(T_unit: float = 1000.0, Q_unit: float = 1000.0, time_unit: float = 60.0, steps: int = 2):
    """``models.jacketed_cstr()`` written in other units: T in K/T_unit (mK for 1000), Q in kJ/h·Q_unit (J/h),
    time in h/time_unit (minutes for 60): the same discrete model up to those factors, so every verdict
    and every horizon of Table 1 must be the same."""
    from lqempc.models.literature import ELLIS_CSTR as p

    a, q, b = T_unit, Q_unit, time_unit
    rate = lambda x: p["k0"] * ca.exp(-p["E"] / (p["R"] * x[1] / a)) * x[0] ** 2

    def ode(x, u):
        T, Q = x[1] / a, u[1] / q
        r = rate(x)
        dT = (p["F"] / p["V"]) * (p["T0"] - T) - p["dH"] / (p["rho"] * p["Cp"]) * r + Q / (p["rho"] * p["Cp"] * p["V"])
        return ca.vertcat((p["F"] / p["V"]) * (u[0] - x[0]) - r, a * dT) / b

    return lq.EconomicOCP.from_ode(
        ode, lambda x, u: -rate(x) / b, 2, 2, 0.01 * b, method="rk4", steps=steps,
        x_bounds=([0.0, None], [None, 420.0 * a]), u_bounds=([0.5, -5e5 * q], [7.5, 5e5 * q]),
        constraints=lambda x, u: (-u[1] / q - 1000.0 * (x[1] / a - 300.0)) / 1e5, name="jacketed-cstr-units",
        x_names=("C_A", "T"), u_names=("C_A0", "Q"), sample_box=([0.5, 330.0 * a], [4.0, 420.0 * a]))
