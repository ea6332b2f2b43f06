import casadi as ca
import numpy as np
import pytest

import lqempc as lq
from lqempc import ModelError


def f_ok(x, u):
    return 0.5 * x + u


def l_ok(x, u):
    return x[0] ** 2 + u[0] ** 2


def test_attributes_kept_and_replace():
    p = lq.EconomicOCP(f_ok, l_ok, 1, 1, x_bounds=([-1], [1]), u_bounds=([-2], [2]), name="m")
    assert p.dynamics is f_ok and p.stage_cost is l_ok and p.nx == 1 and p.nu == 1
    assert p.x_bounds == ([-1], [1]) and p.constraints is None and p.name == "m"
    q = p.replace(name="other", u_bounds=([-3], [3]))
    assert q.name == "other" and np.array_equal(q.u_ub, [3.0]) and q.dynamics is f_ok
    assert p.ng == 4 and p.g_names()[2] == "u[0] <= ub"


@pytest.mark.parametrize("kwargs, match", [
    (dict(nx=0), "nx must be an integer >= 1"),
    (dict(nu=1.5), "nu must be an integer >= 1"),
    (dict(dynamics=3), "dynamics must be callable"),
    (dict(dynamics=lambda x, u: ca.vertcat(x, x)), r"dynamics\(x, u\) must return 1 entry"),
    (dict(stage_cost=lambda x, u: ca.vertcat(x, u)), r"stage_cost\(x, u\) must return 1 entry"),
    (dict(dynamics=lambda x, u: x[5]), r"dynamics\(x, u\) failed on CasADi symbols"),
    (dict(stage_cost=lambda x, u: "cost"), "must return a CasADi expression"),
    (dict(x_bounds=([0.0, 1.0], [1.0, 2.0])), "x_bounds lower bound must have length 1"),
    (dict(x_bounds=([2.0], [1.0])), "lower bound exceeds upper bound"),
    (dict(u_bounds=([np.nan], [1.0])), "contains NaN"),
    (dict(u_bounds=[1.0]), r"must be a pair \(lb, ub\)"),
    (dict(constraints="g"), "constraints must be callable"),
])
def test_bad_model_parts(kwargs, match):
    base = dict(dynamics=f_ok, stage_cost=l_ok, nx=1, nu=1)
    base.update(kwargs)
    with pytest.raises(ModelError, match=match):
        lq.EconomicOCP(**base)


def test_model_error_is_value_error():
    assert issubclass(ModelError, ValueError) and issubclass(lq.SolverError, RuntimeError)


@pytest.mark.parametrize("s, expected", [("i", lq.Scheme.TERMINAL_EQUALITY), ("ii", lq.Scheme.FREE),
                                          ("iii", lq.Scheme.LINEAR_PENALTY),
                                          (lq.Scheme.FREE, lq.Scheme.FREE)])
def test_scheme_strings(s, expected):
    assert lq.as_scheme(s) is expected


def test_unknown_scheme():
    with pytest.raises(ModelError, match="unknown scheme 'iv'"):
        lq.as_scheme("iv")


def test_none_side_means_no_bound():
    prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 + u[0] ** 2, 1, 1,
                          x_bounds=(None, [1.0]), u_bounds=([-2.0], None))
    assert prob.x_lb[0] == -np.inf and prob.x_ub[0] == 1.0
    assert prob.u_lb[0] == -2.0 and prob.u_ub[0] == np.inf
    p2 = lq.EconomicOCP(lambda x, u: 0.5 * x + u[0], lambda x, u: x[0] ** 2 + u[0] ** 2, 2, 1,
                        x_bounds=([0, None], [None, 4]))
    assert p2.x_lb.tolist() == [0, -np.inf] and p2.x_ub.tolist() == [np.inf, 4]


@pytest.mark.parametrize("argv", [[], ["analyze", "x.py:f", "--N", "0"], ["analyze", "x.py:f", "--N", "-2"],
                                  ["reproduce", "--workers", "-3"]])
def test_cli_argument_errors_exit_2(argv, capsys):
    from lqempc.cli import main

    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse reports a bad value with a one-line error and exit 2
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip()
