"""`lqempc analyze` end to end on hostile models: degrade, lose nothing, resume."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np

import lqempc as lq

MODELS = str(pathlib.Path(__file__).parent / "data" / "hostile_models.py")


def run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "lqempc.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_not_dissipative_model_gets_a_full_report(tmp_path):
    out = tmp_path / "nd"
    r = run("analyze", f"{MODELS}:not_dissipative", "--quick", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    assert all(v["status"] == "done" for v in rep["stages"].values())
    a = rep["assumptions"]
    assert a["local_strict_dissipativity"]["holds"] is False
    assert "not convex (reduced Hessian eigenvalue" in a["lq_nl_second_order"]["detail"]
    md = (out / "report.md").read_text()
    assert "not computed: the LQ-OCP of scheme (ii)" in md
    assert "no theorem of the paper backs these horizons" in md  # Table 1 says what backs it
    assert "Traceback" not in r.stderr


def _best_periodic_average(P: int) -> float:
    """Independent of lqempc: x+ = x + u, ℓ = x² − 3u², |x|, |u| ≤ 1, P-periodic, by SLSQP from many starts."""
    import numpy as np
    from scipy.optimize import minimize

    def states(z):  # z = (x_0, u_0..u_{P-1}); the orbit's states x_0..x_P
        return np.cumsum(np.r_[z[0], z[1:]])

    def avg(z):
        x = states(z)[:-1]
        return float(np.mean(x ** 2 - 3 * z[1:] ** 2))

    cons = [{"type": "eq", "fun": lambda z: states(z)[-1] - z[0]},
            {"type": "ineq", "fun": lambda z: 1 - np.abs(states(z))}]
    rng = np.random.default_rng(0)
    best = np.inf
    for _ in range(40):
        r = minimize(avg, rng.uniform(-1, 1, P + 1), method="SLSQP", bounds=[(-1, 1)] * (P + 1),
                     constraints=cons, options={"ftol": 1e-12, "maxiter": 500})
        if r.success and max(abs(states(r.x)[-1] - r.x[0]), np.max(np.abs(states(r.x))) - 1) < 1e-8:
            best = min(best, r.fun)
    return best


def test_periodic_operation_section_when_an_orbit_wins(tmp_path):
    """The not-dissipative model earns more on a period-2 orbit: the report says so, with the figure, and the
    orbit's average cost is the best one found by independent code (SciPy, P = 1..4)."""
    out = tmp_path / "per"
    r = run("analyze", f"{MODELS}:not_dissipative", "--quick", "--out", str(out), "--periods", "1:4")
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    per = rep["periodic"]
    want = min(_best_periodic_average(P) for P in range(1, 5))
    assert abs(per["orbit"]["average_cost"] - want) < 1e-7 and want < -1
    assert per["search"]["beats"] and per["witness"]["holds"] is False
    assert [rec["period"] for rec in per["search"]["records"]] == [1, 2, 3, 4]
    md = (out / "report.md").read_text()
    assert f"## Periodic operation" in md and "### Periodic Table 1" in md and "](orbit.png)" in md
    assert "cost scale" in md  # ℓ(x̄, ū) = 0: the gain is relative to the model's cost scale, and says so
    assert (out / "orbit.png").stat().st_size > 10_000
    bad = run("analyze", f"{MODELS}:not_dissipative", "--quick", "--out", str(tmp_path / "bad"), "--periods", "0:3")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "--periods" in bad.stderr


def test_no_steady_state_reports_just_that(tmp_path):
    out = tmp_path / "nss"
    r = run("analyze", f"{MODELS}:no_steady_state", "--quick", "--out", str(out))
    assert r.returncode == 1
    assert "not computed: steady state (and 11 stages that need it)" in r.stdout
    md = (out / "report.md").read_text()
    assert "Infeasible_Problem_Detected" in md and "Table 1" not in md
    rep = json.loads((out / "report.json").read_text())
    assert rep["stages"]["steady state"]["reason"]["type"] == "SolverError"


def test_unwritable_out_is_an_argument_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = run("analyze", f"{MODELS}:not_dissipative", "--quick", "--out", str(blocker / "sub"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "cannot write to the output folder" in r.stderr
    r = run("reproduce", "--quick", "--out", str(blocker / "sub"))
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_failed_argument_check_removes_the_folder_it_created(tmp_path):
    out = tmp_path / "new"
    r = run("analyze", f"{MODELS}:does_not_exist", "--out", str(out))
    assert r.returncode == 2 and "has no attribute" in r.stderr
    assert not out.exists()
    for bad in (["--samples", "0"], ["--box", "1,2"], ["--N", "-2"]):
        r = run("analyze", f"{MODELS}:tank3", "--out", str(out), *bad)
        assert r.returncode == 2 and r.stderr.strip().count("\n") == 0, r.stderr  # one line
        assert "Traceback" not in r.stderr


def test_three_states_use_sobol_samples(tmp_path):
    out = tmp_path / "t3"
    r = run("analyze", f"{MODELS}:tank3", "--quick", "--out", str(out), "--samples", "12")
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    assert rep["sampling"]["kind"] == "sobol" and rep["sampling"]["count"] == 12
    assert rep["sampling"]["box"][1][2] == 4.0  # the unbounded third level uses the sample box
    assert set(rep["figures"]) >= {"fig1_left", "fig1_right", "adjoints", "lq_errors"}
    # progress lines on a non-terminal stderr, one per stage start and end at least
    assert r.stderr.count("started") == len(rep["stages"])


def test_solver_noise_is_counted_not_printed(tmp_path):
    out = tmp_path / "noisy"
    r = run("analyze", f"{MODELS}:noisy", "--quick", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "NaN detected" not in r.stderr and "WARNING" not in r.stdout
    rep = json.loads((out / "report.json").read_text())
    assert rep["solver_warnings"]["warnings"] > 0
    assert "--verbose" in (out / "report.md").read_text()
    r = run("analyze", f"{MODELS}:noisy", "--quick", "--out", str(tmp_path / "noisy2"), "--verbose")
    assert "NaN detected" in r.stderr + r.stdout


def test_killed_run_resumes_without_recomputing(tmp_path):
    ref = tmp_path / "ref"
    r = run("analyze", "lqempc.models:cstr", "--quick", "--out", str(ref), "--workers", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    # a conservation law (x_A + x_B = 1 is invariant): scheme (i) is sampled on its reachable set
    want = json.loads((ref / "report.json").read_text())
    assert want["sampling"]["kind"] == "reachable" and want["sampling"]["count"] > 0
    assert all(abs(sum(m["x0"]) - 1) < 1e-6 and m["N"] is not None for m in want["min_time"])
    assert want["table1"]["i"]["N_min"] is not None and want["stages"]["closed loops (i)"]["status"] == "done"
    out = tmp_path / "killed"
    p = subprocess.Popen([sys.executable, "-m", "lqempc.cli", "analyze", "lqempc.models:cstr", "--quick",
                          "--out", str(out), "--workers", "1"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    try:
        while time.time() < deadline:
            try:
                rep = json.loads((out / "report.json").read_text())
            except (OSError, ValueError):
                rep = {}
            if rep.get("stages", {}).get("invariance", {}).get("status") == "done":
                break
            time.sleep(0.05)
        os.killpg(p.pid, signal.SIGKILL)
    finally:
        p.wait()
    before = json.loads((out / "report.json").read_text())["stages"]
    assert before["invariance"]["status"] == "done" and "figures" not in before
    r = run("analyze", "lqempc.models:cstr", "--quick", "--out", str(out), "--resume", "--workers", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "done in an earlier run, kept" in r.stderr
    after = json.loads((out / "report.json").read_text())
    for k, v in before.items():
        assert after["stages"][k] == v  # finished stages were not recomputed
    want = json.loads((ref / "report.json").read_text())
    assert after["table1"] == want["table1"]
    assert after["assumptions"] == want["assumptions"]
    r = run("analyze", "lqempc.models:cstr", "--quick", "--out", str(out), "--resume", "--N", "5")
    assert r.returncode == 2 and "different study" in r.stderr


def _table1(out) -> dict:
    return json.loads((out / "report.json").read_text())["table1"]


def test_scheme_ii_minimal_horizon_is_defined_by_a_threshold(tmp_path):
    """The myopic model: ρ(N) = 4·2^{1−N} in closed form (see its docstring), 2/3 of the state box at
    N = 1, so scheme (ii) is not "N ≥ 1": the first N with ρ(N) ≤ 0.1·6 for every larger N is 4."""
    out = tmp_path / "my"
    r = run("analyze", f"{MODELS}:myopic", "--quick", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    ii = _table1(out)["ii"]
    for d in ii["deviations"]:
        assert abs(d["rho"] - 4 * 2.0 ** (1 - d["N"]) / 6) < 1e-6  # relative to the box range 6
    assert ii["threshold"] == 0.1 and ii["N_min"] == 4
    assert ii["fit"]["max_ratio"] < 1.01 and not ii["fit"]["misses"]  # exactly exponential
    md = (out / "report.md").read_text()
    assert "N ≥ 4 (ρ(N) ≤ 0.1 of the state box from N = 4 on)" in md and "N ≥ 1" not in md


def test_slow_mode_closed_loops_run_long_enough(tmp_path):
    """An uncontrollable mode at 0.95: 300 steps end at 0.95^300 ≈ 2e-7 > ρ; the study runs longer."""
    import numpy as np

    out = tmp_path / "slow"
    r = run("analyze", f"{MODELS}:slow_mode", "--quick", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    cl = rep["closed_loop_length"]
    assert abs(cl["slowest_mode"] - 0.95) < 1e-9 and cl["steps"] >= np.log(1e-8) / np.log(0.95)
    iii = rep["table1"]["iii"]
    assert iii["N_min"] == 1 and iii["deviation"] <= 1e-8
    assert iii["deviation"] == iii["deviation_by_N"][str(iii["N_min"])]  # the deviation at that N
    assert "takes about 360 steps" in (out / "report.md").read_text()  # log(1e-8)/log(0.95) = 359.1



def _table1_only(prob, out):
    """Table 1's stages alone (steady state, min-time, the three sweeps) on a small grid, in this process."""
    from lqempc.study.reproduce import StudySettings
    from lqempc.study import STAGES, StudyContext, run_stages

    st = StudySettings.make(quick=True)
    st.grid, st.cl_states_i, st.N_ii, st.N_iii, st.tol_sweep = 5, 2, (1, 2, 3), (1, 2), ()
    wanted = {"steady state", "min-time (i)", "closed loops (i)", "closed loops (ii)", "closed loops (iii)"}
    from lqempc.loops.parallel import study_executor

    with study_executor(2) as ex:
        ctx = StudyContext(prob=prob, settings=st, out=out, quiet=True, executor=ex, rep={})
        out.mkdir(parents=True, exist_ok=True)
        run_stages(ctx, [s for s in STAGES if s.name in wanted])
    assert all(v["status"] == "done" for v in ctx.rep["stages"].values()), ctx.rep["stages"]
    return ctx.rep["table1"]


def test_table1_does_not_depend_on_units(tmp_path):
    """The jacketed CSTR in K, kJ/h and hours, and in mK, J/h and minutes (the same discrete model up to those
    factors): the same Table 1 — the horizons exactly, the deviations (in the state box's units) to 1 %, or
    both below ρ. Before, scheme (i) read 16 in mK against 8 in K (an absolute |x_N − x̄| ≤ 1e-6) and
    scheme (ii)'s ρ(2) 0.0035 against 0.0058 (Newton–Riccati's weak-row test in absolute units and a
    cycling loop read at its last step)."""
    from data.hostile_models import jacketed_cstr_units

    a = _table1_only(lq.models.jacketed_cstr(), tmp_path / "K")
    b = _table1_only(jacketed_cstr_units(), tmp_path / "mK")
    for s in ("i", "ii", "iii"):
        assert a[s].get("N_min") == b[s].get("N_min"), (s, a[s], b[s])
    assert a["i"]["feasible_states"] == b["i"]["feasible_states"] > 0
    assert (a["i"]["deviation"] or 0) < 1e-8 and (b["i"]["deviation"] or 0) < 1e-8
    ra = {d["N"]: (d["rho"], d["unsettled"]) for d in a["ii"]["deviations"]}
    rb = {d["N"]: (d["rho"], d["unsettled"]) for d in b["ii"]["deviations"]}
    assert ra.keys() == rb.keys()
    for N in ra:
        (x, ua), (y, ub) = ra[N], rb[N]
        assert ua == ub, N
        # a loop that settles at a fixed point ends at the same point; one that never settles (here N = 2 cycles
        # on T = T_max and amplifies round-off by about 1.2 a step) is judged by its envelope, the same to 5 %
        rel = 0.05 if ua else 1e-6
        assert (x == y == np.inf) or abs(x - y) <= rel * x, (N, x, y, ua)
