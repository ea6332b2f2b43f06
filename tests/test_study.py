"""`lqempc analyze` end to end on hostile models: degrade, lose nothing, resume."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time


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
    assert "not computed: the LQ-OCP of scheme (ii)" in (out / "report.md").read_text()
    assert "Traceback" not in r.stderr


def test_no_steady_state_reports_just_that(tmp_path):
    out = tmp_path / "nss"
    r = run("analyze", f"{MODELS}:no_steady_state", "--quick", "--out", str(out))
    assert r.returncode == 1
    assert "not computed: steady state (and 8 stages that need it)" in r.stdout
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
