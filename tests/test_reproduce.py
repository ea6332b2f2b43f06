import json
import pathlib
import subprocess
import sys
import textwrap

import pytest

import lqempc as lq
from lqempc.reproduce import reproduce

ROOT = pathlib.Path(__file__).parent.parent


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep")
    rep = reproduce(out, quick=True, quiet=True)
    return out, rep


def test_quick_reproduce_writes_report(quick_report):
    out, rep = quick_report
    data = json.loads((out / "report.json").read_text())
    for key in ("steady_state", "assumptions", "table1", "min_time", "lq_vs_nl", "invariance",
                "versions", "settings"):
        assert key in data
    assert set(data["steady_state"]) >= {"x", "u", "lam"}
    t = data["table1"]
    assert set(t["i"]) >= {"N_min", "deviation"} and set(t["iii"]) >= {"N_min", "deviation"}
    assert {"N", "rho"} <= set(t["ii"]["deviations"][0]) and {"c", "a"} <= set(t["ii"]["fit"])
    assert all({"x0", "N"} <= set(m) for m in data["min_time"])
    assert any(m["N"] is None for m in data["min_time"])  # infeasible states are kept, as null
    for s in ("i", "ii", "iii"):
        assert {"x", "u", "lam"} <= set(data["lq_vs_nl"][s]["order"])
        assert {"u0", "lam0", "invariant"} <= set(data["invariance"][s])
    assert data["versions"]["casadi"] and data["versions"]["lqempc"]
    assert data["settings"]["quick"] is True and data["settings"]["grid"] == 11
    for name in ("fig1_left", "fig1_right", "adjoints", "lq_errors", "lq_trajectories"):
        png = out / data["figures"][name]
        assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    md = (out / "report.md").read_text()
    assert "Table 1" in md and "paper" in md and "![Figure 1 left](fig1_left.png)" in md


def test_quick_reproduce_numbers(quick_report):
    """Checked against the paper and against closed forms, not against earlier runs."""
    _, rep = quick_report
    t = rep["table1"]
    assert t["iii"]["N_min"] == 1 and t["iii"]["deviation"] < 1e-8
    d = [x["rho"] for x in t["ii"]["deviations"]]
    assert all(a > b for a, b in zip(d, d[1:]))  # ρ(N) decreases
    assert 0.2 < t["ii"]["fit"]["a"] < 0.4
    # scheme (i): only the line x_A + x_B = 1 reaches x̄ within 1e-6 (closed form, README)
    feas = [m["x0"] for m in rep["min_time"] if m["N"] is not None]
    assert feas and all(abs(sum(x) - 1) < 1e-9 for x in feas)
    assert t["i"]["closed_loops_feasible"] is True and t["i"]["deviation"] < 1e-8
    inv = rep["invariance"]
    assert inv["iii"]["invariant"] and not inv["ii"]["invariant"] and inv["i"]["invariant"]


def _run(args, cwd, timeout=300):
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def test_cli_analyze_user_model(tmp_path):
    (tmp_path / "mymodel.py").write_text(textwrap.dedent("""
        import lqempc as lq

        def factory():
            return lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: (x[0] - 1) ** 2 + u[0] ** 2 - 2 * x[0],
                                  1, 1, x_bounds=([-3], [3]), u_bounds=([-2], [2]), name="scalar")

        def not_a_model():
            return 42
    """))
    r = _run(["-m", "lqempc.cli", "analyze", "mymodel.py:factory", "--quick", "--quiet", "--N", "6",
              "--out", "res"], tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "res" / "report.json").read_text())
    assert data["model"] == "scalar" and "paper" not in data and data["settings"]["N"] == 6
    r = _run(["-m", "lqempc.cli", "analyze", "mymodel.py:not_a_model", "--quick"], tmp_path)
    assert r.returncode == 2 and "returned int, expected an lqempc.EconomicOCP" in r.stderr
    r = _run(["-m", "lqempc.cli", "analyze", "no_such_module_xyz:f"], tmp_path)
    assert r.returncode == 2 and "cannot import module 'no_such_module_xyz'" in r.stderr
    r = _run(["-m", "lqempc.cli", "analyze", "mymodel.py:missing"], tmp_path)
    assert r.returncode == 2 and "has no attribute 'missing'" in r.stderr
    r = _run(["-m", "lqempc.cli", "analyze", "nocolon"], tmp_path)
    assert r.returncode == 2 and "expected MODULE:FACTORY" in r.stderr


def test_load_factory_module_and_file(tmp_path):
    from lqempc.cli import load_factory

    assert load_factory("lqempc.models:cstr") is lq.models.cstr
    (tmp_path / "m.py").write_text("def f():\n    return 1\n")
    assert load_factory(f"{tmp_path / 'm.py'}:f")() == 1
    with pytest.raises(ValueError, match="cannot import module 'no_such_module_xyz': ModuleNotFoundError"):
        load_factory("no_such_module_xyz:f")


@pytest.mark.parametrize("script", ["fig1_left.py", "fig1_right.py", "adjoints.py", "lq_errors.py",
                                    "assumptions.py"])
def test_analysis_scripts_smoke(script, tmp_path):
    r = _run([str(ROOT / "analysis" / script), "--quick", "--out", str(tmp_path)], ROOT / "analysis")
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip()


def test_scheme_keys_accept_strings(cstr, cstr_ss):
    inv = lq.adjoint_invariance(cstr, 5, steady_state=cstr_ss)
    assert inv["iii"] is inv[lq.Scheme.LINEAR_PENALTY]
