"""The zoo's row of one model (lqempc.study.survey): Table 1's horizons only where x̄ is the optimal operation."""

import lqempc as lq
from lqempc.study.survey import survey, survey_markdown


def test_a_cheaper_orbit_stops_the_horizons_and_says_why():
    """x+ = x + u, ℓ = x² − 3u² on [−1, 1]: the period-2 orbit x = ±1/2, u = ∓1 averages −2.75 < ℓ̄ = 0."""
    prob = lq.EconomicOCP(lambda x, u: x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
                          x_bounds=([-1], [1]), u_bounds=([-1], [1]), name="two-cycle")
    row = survey(prob, N=3, quick=True)
    assert row.steady_state_optimal is False and row.horizons == {}
    assert row.notes["optimal operation"].startswith("period 2,")
    md = survey_markdown([row])
    assert "| no: period 2, " in md and "| not computed |" in md


def test_a_dissipative_model_gets_its_horizons():
    row = survey(lq.models.lq_example(), N=3, quick=True)
    assert row.steady_state_optimal is not False and set(row.horizons) == {"i", "ii", "iii"}


def test_reachable_set_at_the_accuracy_of_the_jacobians():
    """The reactor through CVODES: its c_A + c_B mode is uncontrollable, but the Jacobians are accurate only to
    the integrator's tolerance, so a round-off rank test sees two reachable directions.  The reachable basis
    uses the accuracy the check `controllable` uses, and finds the exact reactor's one direction."""
    import warnings

    import numpy as np

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the CVODES model warns that it keeps a call node
        cv = lq.models.cstr_cvodes()
    exact = lq.models.cstr()
    Zs = []
    for prob in (cv, exact):
        ss = lq.solve_steady_state(prob)
        lqa = lq.linearize(prob, ss)
        Zs.append(lqa.scaling.x[:, None] * lq.reachable_basis(prob, lqa, 8))  # back to the model's units
        rep = lq.check_assumptions(prob, steady_state=ss, N=3, compare=False)
        assert rep["controllable"].holds is False and Zs[-1].shape[1] == 1
    cos = abs(float(((Zs[0] / np.linalg.norm(Zs[0])).T @ (Zs[1] / np.linalg.norm(Zs[1])))[0, 0]))
    assert cos > 1 - 1e-6
