"""The O(n³) Riccati certificate against the SDP: same verdict and margin."""

import numpy as np
import pytest

import lqempc as lq
from lqempc.lq.dissipativity import quadratic_storage, rotation_hessian
from lqempc.lq import LQApproximation


def model(rng, nx, nu, shift, kind):
    A = rng.normal(size=(nx, nx))
    A *= 0.9 / max(1.0, np.abs(np.linalg.eigvals(A)).max())  # stable, so uncontrollable modes are too
    B = rng.normal(size=(nx, nu))
    if kind == "uncontrollable":
        B[0] = 0.0
        A[0, 1:] = 0.0
    G = rng.normal(size=(nx + nu, nx + nu))
    W = G @ G.T / (nx + nu) - shift * np.eye(nx + nu)
    z = np.zeros
    return LQApproximation(A=A, B=B, C=z((0, nx)), D=z((0, nu)), Q=W[:nx, :nx], S=W[:nx, nx:], R=W[nx:, nx:],
                           q=z(nx), r=z(nu), g_bar=z(0), x_bar=z(nx), u_bar=z(nu), lam_bar=z(nx), mu_bar=z(0))


@pytest.mark.parametrize("kind", ["controllable", "uncontrollable"])
def test_riccati_equals_sdp_on_random_models(kind):
    rng = np.random.default_rng(3 if kind == "controllable" else 4)
    signs = {True: 0, False: 0}
    for _ in range(25):
        nx, nu = int(rng.integers(1, 5)), int(rng.integers(1, 3))
        lqa = model(rng, nx, nu, rng.uniform(-0.1, 0.8), kind)
        sdp = quadratic_storage(lqa, psd=False, method="sdp")
        ric = quadratic_storage(lqa, psd=False, method="riccati")
        assert sdp.success
        if not ric.success:
            continue  # the Riccati test could not decide: "auto" falls back to the SDP
        assert ric.solver == "DARE"
        # the margin is the smallest eigenvalue of W̃(P) at the returned P, recomputed
        w = np.linalg.eigvalsh(rotation_hessian(lqa, ric.P)).min()
        assert w == pytest.approx(ric.margin, abs=1e-9)
        assert (ric.margin > 1e-7) == (sdp.margin > 1e-7)
        # both normalise the margin by t <= 1: above it, the value is that of whichever P was found
        assert min(ric.margin, 1.0) == pytest.approx(min(sdp.margin, 1.0),
                                                     abs=1e-5 * max(1.0, np.linalg.norm(lqa.W, 2)))
        signs[bool(sdp.margin > 0)] += 1
    assert signs[True] >= 3 and signs[False] >= 3, signs  # both verdicts were exercised


def test_riccati_on_the_reactor_and_critical_cone(cstr, cstr_ss):
    lqa = lq.linearize(cstr, cstr_ss)
    ric = quadratic_storage(lqa, psd=False, method="riccati", scaled=False)
    sdp = quadratic_storage(lqa, psd=False, method="sdp", scaled=False)
    assert ric.margin == pytest.approx(sdp.margin, abs=1e-5) and ric.margin == pytest.approx(0.1943, abs=1e-3)
    prob = lq.models.active_indefinite()
    ss = lq.solve_steady_state(prob)
    la = lq.linearize(prob, ss)
    act = la.active_rows()
    ric = quadratic_storage(la, psd=False, active=act, method="riccati")
    sdp = quadratic_storage(la, psd=False, active=act, method="sdp")
    assert ric.success and ric.solver == "DARE" and ric.active_rows == tuple(act)
    assert min(ric.margin, 1.0) == pytest.approx(min(sdp.margin, 1.0), abs=1e-5)  # normalised by t <= 1
    full = quadratic_storage(la, psd=False, method="riccati")
    assert full.margin == pytest.approx(quadratic_storage(la, psd=False, method="sdp").margin, abs=1e-5)
    assert full.margin < 0  # not dissipative on all of R^3


def test_state_rows_in_the_cone_fall_back_to_the_sdp():
    prob = lq.EconomicOCP(lambda x, u: 0.9 * x + u, lambda x, u: -x[0] ** 2 + 0.01 * u[0] ** 2, 1, 1,
                          x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    ss = lq.solve_steady_state(prob)
    la = lq.linearize(prob, ss)
    act = la.active_rows()
    assert act.size and act[0] < 2  # a state bound
    st = quadratic_storage(la, psd=False, active=act)
    # x on its bound at every stage fixes u = (1 - 0.9) x̄ too: the critical subspace is {0}
    assert st.success and st.solver == "none" and st.margin == np.inf
    # with a second, free state and input the subspace is not trivial, and the SDP decides
    import casadi as ca

    prob2 = lq.EconomicOCP(lambda x, u: ca.vertcat(0.9 * x[0] + u[0], 0.5 * x[1] + u[1]),
                           lambda x, u: -x[0] ** 2 + 0.01 * u[0] ** 2 + x[1] ** 2 + u[1] ** 2, 2, 2,
                           x_bounds=([-1, -1], [1, 1]), u_bounds=([-1, -1], [1, 1]))
    la2 = lq.linearize(prob2, lq.solve_steady_state(prob2))
    act2 = la2.active_rows()
    assert act2.size and act2[0] < 4  # a state bound
    st2 = quadratic_storage(la2, psd=False, active=act2)
    assert st2.solver == "CLARABEL" and st2.success and st2.margin > 0


@pytest.mark.parametrize("kind", ["controllable", "uncontrollable"])
def test_frequency_bound_is_an_upper_bound_of_the_sdp_margin(kind):
    """The KYP frequency condition bounds the margin from above; for controllable pairs it is tight."""
    from lqempc.lq.riccati.dare import frequency_bound

    rng = np.random.default_rng(5 if kind == "controllable" else 6)
    gaps = []
    for _ in range(12):
        nx, nu = int(rng.integers(1, 5)), int(rng.integers(1, 3))
        lqa = model(rng, nx, nu, rng.uniform(-0.1, 0.8), kind)
        sdp = quadratic_storage(lqa, psd=False, method="sdp")
        bound = frequency_bound(lqa.A, lqa.B, lqa.W)
        scale = max(1.0, np.linalg.norm(lqa.W, 2))
        if sdp.margin < 1.0:  # above 1 the SDP's margin is capped by its normalisation
            assert bound >= sdp.margin - 1e-6 * scale
            gaps.append(bound - sdp.margin)
    if kind == "controllable":
        assert gaps and max(gaps) < 1e-4 * max(1.0, max(abs(g) for g in gaps))
