"""One cache keyed by every setting: a changed option, steady state or λ̄ rebuilds; an identical call does not."""

import dataclasses

import numpy as np
import pytest

import lqempc as lq
from lqempc.core import cache


@pytest.fixture()
def fresh():
    lq.clear_cache()
    yield
    lq.clear_cache()


def builds(kind):
    return cache.BUILDS[kind]


OCP_CHANGES = {
    "method": dict(method="ipopt"),
    "newton": dict(newton=False),
    "ipopt": dict(ipopt={"max_iter": 77}),
    "sqp": dict(sqp={"max_iter": 7}),
    "fatrop": dict(fatrop={"max_iter": 7}),
    "storage": "storage",
    "recall": dict(recall=0),
}


def test_every_ocp_option_is_in_the_key():
    assert set(OCP_CHANGES) == {f.name for f in dataclasses.fields(lq.OCPOptions)}


@pytest.mark.parametrize("field", list(OCP_CHANGES))
def test_a_changed_ocp_option_rebuilds(fresh, cstr, cstr_ss, field):
    base = lq.OCPOptions()
    change = OCP_CHANGES[field]
    if change == "storage":
        lqa = lq.linearize(cstr, cstr_ss)
        change = dict(storage=lq.quadratic_storage(lqa, psd=True, central=True))
    a = lq.ocp_solver(cstr, 5, "ii", steady_state=cstr_ss, options=base)
    n = builds("OCPSolver")
    assert lq.ocp_solver(cstr, 5, "ii", steady_state=cstr_ss, options=lq.OCPOptions()) is a  # no rebuild
    assert builds("OCPSolver") == n
    b = lq.ocp_solver(cstr, 5, "ii", steady_state=cstr_ss, options=base.replace(**change))
    assert b is not a and builds("OCPSolver") == n + 1


@pytest.mark.parametrize("what", ["x", "u", "lam", "mu"])
def test_a_changed_steady_state_rebuilds(fresh, cstr, cstr_ss, what):
    a = lq.ocp_solver(cstr, 5, "iii", steady_state=cstr_ss)
    other = dataclasses.replace(cstr_ss, **{what: getattr(cstr_ss, what) * 0.5 + 1e-3})
    b = lq.ocp_solver(cstr, 5, "iii", steady_state=other)
    assert b is not a and lq.ocp_solver(cstr, 5, "iii", steady_state=cstr_ss) is a
    assert lq.linearize(cstr, other) is not lq.linearize(cstr, cstr_ss)


@pytest.mark.parametrize("change", [dict(method="clarabel"), dict(method="riccati"), dict(method="osqp"),
                                    dict(settings={"max_iter": 1234})])
def test_a_changed_lq_option_rebuilds(fresh, cstr, cstr_ss, change):
    lqa = lq.linearize(cstr, cstr_ss)
    a = lq.lq_solver(lqa, 5, "ii", options=lq.LQOptions())
    assert lq.lq_solver(lqa, 5, "ii", options=lq.LQOptions()) is a
    assert lq.lq_solver(lqa, 5, "ii", options=lq.LQOptions(**change)) is not a


def test_clear_cache_empties_everything(fresh, cstr, cstr_ss):
    lqa = lq.linearize(cstr, cstr_ss)
    st = lq.storage_for(lqa)
    lq.min_time_map(cstr, [[0.5, 0.5]], 3, steady_state=cstr_ss, serial=True)
    assert cache._BY_VALUE  # the worker-side store, used inline by serial sweeps
    lq.clear_cache()
    assert not cache._BY_VALUE and not cache._STORE
    assert lq.storage_for(lq.linearize(cstr, cstr_ss)) is not st


# -- the three reproducers of the issue ------------------------------------------------------------------
def test_newton_option_is_not_stale(fresh, cstr, cstr_ss):
    a = lq.solve_ocp(cstr, [0.3, 0.6], 5, "ii", steady_state=cstr_ss)
    b = lq.solve_ocp(cstr, [0.3, 0.6], 5, "ii", steady_state=cstr_ss, options=lq.OCPOptions(newton=False))
    assert a.solver == "newton-riccati" and b.solver != "newton-riccati"


def test_min_time_worker_cache_is_keyed_by_the_steady_state(fresh):
    prob = lq.EconomicOCP(lambda x, u: x + u, lambda x, u: (x[0] - 3) ** 2 + u[0] ** 2, 1, 1,
                          x_bounds=([-10], [10]), u_bounds=([-1], [1]))
    s3 = lq.solve_steady_state(prob)
    s0 = dataclasses.replace(s3, x=np.array([0.0]), u=np.array([0.0]))
    a = lq.min_time_map(prob, [[0.0]], 10, steady_state=s0, serial=True)[0].N
    b = lq.min_time_map(prob, [[0.0]], 10, steady_state=s3, serial=True)[0].N
    lq.clear_cache()
    fresh_b = lq.min_time_map(prob, [[0.0]], 10, steady_state=s3, serial=True)[0].N
    assert a == 0 and b == fresh_b == 3


def test_sweep_worker_cache_is_keyed_by_lambda(fresh, cstr, cstr_ss):
    X0 = np.array([[0.3, 0.7]])
    half = dataclasses.replace(cstr_ss, lam=cstr_ss.lam / 2)
    a = lq.stabilizing_horizon(cstr, "iii", X0, [2], steady_state=cstr_ss, serial=True, quiet=True)
    b = lq.stabilizing_horizon(cstr, "iii", X0, [2], steady_state=half, serial=True, quiet=True)
    lq.clear_cache()
    c = lq.stabilizing_horizon(cstr, "iii", X0, [2], steady_state=half, serial=True, quiet=True)
    assert b.deviation(2) == pytest.approx(c.deviation(2), rel=1e-9, abs=1e-12)
    assert abs(b.deviation(2) - a.deviation(2)) > 1e-3


def test_the_affine_lq_law_is_keyed_by_its_data_horizon_and_scheme(fresh, cstr, cstr_ss):
    from lqempc.lq.riccati.affine import affine_law

    lqa = lq.linearize(cstr, cstr_ss)
    a = affine_law(lqa, 5, lq.Scheme.LINEAR_PENALTY)
    assert affine_law(lqa, 5, lq.Scheme.LINEAR_PENALTY) is a
    assert affine_law(lqa, 6, lq.Scheme.LINEAR_PENALTY) is not a
    assert affine_law(lqa, 5, lq.Scheme.FREE) is not a
    other = lq.linearize(cstr, dataclasses.replace(cstr_ss, lam=cstr_ss.lam * 0.5))
    assert affine_law(other, 5, lq.Scheme.LINEAR_PENALTY) is not a
    lq.clear_cache()
    assert affine_law(lqa, 5, lq.Scheme.LINEAR_PENALTY) is not a
