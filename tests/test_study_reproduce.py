import json
import pathlib
import subprocess
import sys
import textwrap

import pytest

import lqempc as lq
from lqempc.study.reproduce import reproduce

ROOT = pathlib.Path(__file__).parent.parent

# quick_report: conftest.py (one `reproduce --quick` for the whole session)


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


def _cells(line: str) -> list:
    """The cells of a GFM table row: split on pipes that are not escaped."""
    import re

    return re.split(r"(?<!\\)\|", line.strip())[1:-1]


def _tables(md: str) -> list:
    out, cur = [], []
    for line in md.splitlines() + [""]:
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            out.append(cur)
            cur = []
    return out


def test_report_tables_have_the_header_cell_count(quick_report):
    out, _ = quick_report
    tables = _tables((out / "report.md").read_text())
    assert len(tables) >= 7
    for t in tables:
        n = len(_cells(t[0]))
        assert set(t[1].replace("|", "")) <= set("-:") and len(_cells(t[1])) == n
        for row in t[2:]:
            assert len(_cells(row)) == n, row  # a cell with an unescaped | would split
    md = (out / "report.md").read_text()
    assert "largest \\|λ\\| = 0.88" in md  # stabilizable's detail keeps its |λ|, escaped


def test_report_table1_counts_agree_with_the_tolerance_table(quick_report):
    out, rep = quick_report
    tol = rep["settings"]["tol"]
    row = next(d for d in rep["min_time_tolerance"] if d["tol"] == tol)
    i = rep["table1"]["i"]
    assert i["feasible_states"] == row["feasible"] and i["sampled_states"] == row["of"]
    assert i["N_min"] == row["N_max_feasible"]
    assert row["feasible"] == sum(m["N"] is not None for m in rep["min_time"])
    md = (out / "report.md").read_text()
    assert f"over the {row['feasible']} of {row['of']} grid states that reach x̄" in md
    assert f"| {tol:.0e} | {row['feasible']} of {row['of']} |" in md
    # scheme (iii): the deviation printed is the one at the minimal N
    iii = rep["table1"]["iii"]
    assert iii["deviation"] == iii["deviation_by_N"][str(iii["N_min"])]


def test_report_numbers_are_formatted(quick_report):
    import re

    out, _ = quick_report
    md = (out / "report.md").read_text()
    for m in re.finditer(r"(?<![\w.])-?\d+\.\d+(?:e[-+]?\d+)?", md):
        digits = re.sub(r"e.*|[-.]", "", m.group()).lstrip("0")
        assert len(digits) <= 6, m.group()  # no 0.8800000000000153
    assert not re.search(r"(?<![\w.])-0(?:\.0*)?(?![\d.e])", md)  # no -0 or -0.


def test_report_per_scheme_checks_have_per_scheme_columns(quick_report):
    out, rep = quick_report
    md = (out / "report.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| lq_receding_horizon_stabilizing"))
    cells = [c.strip() for c in _cells(row)]
    per = rep["assumptions"]["lq_receding_horizon_stabilizing"]["data"]["per_scheme"]
    want = {True: "yes", False: "**no**", None: "?"}
    assert cells[2:5] == [want[per[s]["stabilizing"]] for s in ("i", "ii", "iii")]
    assert cells[2] == "**no**" and cells[5] == "yes"  # (i) no, and the verdict (some scheme) yes


def test_report_html_is_self_contained(quick_report):
    import re

    out, _ = quick_report
    page = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    assert page.count("<table>") == len(_tables(md))
    assert page.count('src="data:image/png;base64,') == md.count("![") and ".png\"" not in page
    heads = re.findall(r"<h2>(.*?)</h2>", page)
    assert heads[-1] == "Run"
    # an escaped pipe inside a cell stays one cell
    assert "largest |λ| = 0.88" in page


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


def test_settings_are_sized_to_a_composed_model():
    """A composed model (82 states) gets a thinned study, named in the settings; a small one is untouched,
    and settings the user chose (samples, periods) are kept."""
    from lqempc.study.reproduce import StudySettings

    small = lq.models.cstr()
    st = StudySettings.make(quick=True)
    assert st.sized_to(small) is st
    col = lq.models.distillation_column()
    assert col.evaluation == "compose"
    sized = st.sized_to(col)
    assert sized.sized and "composed model (82 states)" in sized.sized
    assert sized.sobol <= 4 and sized.n_states == 1 and sized.samples == 2 and sized.steps <= 40
    assert set(sized.N_ii) <= set(st.N_ii) and len(sized.N_ii) <= 4 and sized.periods == (1, 2, 3, 4)
    assert sized.sized_to(col) is sized  # once
    mine = StudySettings.make(quick=True, samples=7, periods="1:6").sized_to(col)
    assert mine.samples == 7 and mine.periods == tuple(range(1, 7))
