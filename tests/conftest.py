import numpy as np
import pytest

import lqempc as lq


@pytest.fixture(scope="session")
def cstr():
    return lq.models.cstr()


@pytest.fixture(scope="session")
def quick_report(tmp_path_factory):
    """``(folder, report dict)`` of one ``reproduce --quick``, shared by every test that reads a report."""
    from lqempc.study.reproduce import reproduce

    out = tmp_path_factory.mktemp("rep")
    rep = reproduce(out, quick=True, quiet=True)
    return out, rep


@pytest.fixture(scope="session")
def cstr_ss(cstr):
    return lq.solve_steady_state(cstr)


@pytest.fixture(scope="session")
def lqex():
    return lq.models.lq_example()


@pytest.fixture(scope="session")
def lqex_ss(lqex):
    return lq.solve_steady_state(lqex)


def lq_example_closed_form():
    """Steady state of models.lq_example from its linear KKT system (numpy only)."""
    d = lq.models.examples.LQ_EXAMPLE_DATA
    A, B, H, h = d["A"], d["B"], d["H"], d["h"]
    nx, nu = B.shape
    E = np.hstack([A - np.eye(nx), B])  # (A - I) x + B u = 0
    K = np.block([[H, E.T], [E, np.zeros((nx, nx))]])
    sol = np.linalg.solve(K, np.concatenate([-h, np.zeros(nx)]))
    return sol[:nx], sol[nx:nx + nu], sol[nx + nu:]


@pytest.fixture
def start_spy(monkeypatch):
    """``start_spy(name)``: the list of what ``lqempc.ocp.newton.method.<name>`` (a fused start) returns from then on:
    ``"result"``, ``"continue"`` (an iterate handed to the stepwise path) or ``"none"``."""
    import lqempc.ocp.newton.method as newton_mod

    def spy(name: str) -> list:
        kinds, real = [], getattr(newton_mod, name)

        def wrapped(*args):
            r = real(*args)
            kinds.append("result" if isinstance(r, newton_mod.NewtonResult) else "none" if r is None else "continue")
            return r

        monkeypatch.setattr(newton_mod, name, wrapped)
        return kinds

    return spy
