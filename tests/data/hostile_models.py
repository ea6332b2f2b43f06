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
