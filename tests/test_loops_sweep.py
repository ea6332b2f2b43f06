import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import lqempc as lq
from lqempc import ModelError

NS = (1, 2, 4)


@pytest.fixture(scope="module")
def states(cstr):
    return lq.sobol_states(cstr, 4, seed=3)


@pytest.fixture(scope="module")
def serial_ii(cstr, cstr_ss, states):
    return lq.stabilizing_horizon(cstr, "ii", states, NS, steady_state=cstr_ss, serial=True, quiet=True)


def test_samples_helpers(cstr):
    g = lq.grid_states(cstr, 3)
    assert g.shape == (9, 2) and g.min() == 0 and g.max() == 1
    a, b = lq.sobol_states(cstr, 8, seed=1), lq.sobol_states(cstr, 8, seed=1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, lq.sobol_states(cstr, 8, seed=2))


def test_study_quantities(serial_ii, states):
    hs = serial_ii
    assert len(hs.results) == len(NS) * len(states) and hs.computed == len(hs.results)
    d = hs.deviations()
    assert d[1] > d[2] > d[4] > 0
    fit = hs.fit()
    assert fit["a"] > 0 and fit["c"] > 0
    assert hs.minimal_horizon(1.0) == 1 and hs.minimal_horizon(1e-9) is None
    # the deviation does not depend on the initial state: the loop ends at one fixed point
    devs = [hs.sample(4, i)["deviation"] for i in range(len(states))]
    assert np.ptp(devs) < 1e-8
    import json

    json.dumps(hs.to_dict())


def test_process_pool_matches_serial(cstr, cstr_ss, states, serial_ii):
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as ex:
        hs = lq.stabilizing_horizon(cstr, "ii", states, NS, steady_state=cstr_ss, executor=ex, quiet=True)
    for k, r in serial_ii.results.items():
        assert hs.results[k]["deviation"] == pytest.approx(r["deviation"], abs=1e-12)
    assert len({r["pid"] for r in hs.results.values()}) >= 1


def test_dask_local_cluster_matches_serial(cstr, cstr_ss, states, serial_ii):
    distributed = pytest.importorskip("distributed")  # installed by the test extra
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None, processes=True) as cluster, \
            distributed.Client(cluster) as client:
        hs = lq.stabilizing_horizon(cstr, "ii", states, NS, steady_state=cstr_ss,
                                    executor=client.get_executor(), quiet=True)
    for k, r in serial_ii.results.items():
        assert hs.results[k]["deviation"] == pytest.approx(r["deviation"], abs=1e-12)
        assert hs.results[k]["success"] == r["success"]


def test_scheme_i_infeasible_states_recorded(cstr, cstr_ss):
    X0 = np.array([[0.3, 0.7], [0.2, 0.2]])
    hs = lq.stabilizing_horizon(cstr, "i", X0, (3, 6), steady_state=cstr_ss, serial=True, quiet=True)
    assert not hs.sample(6, 1)["success"] and hs.sample(6, 1)["status"]
    assert hs.sample(6, 0)["success"]
    assert list(hs.feasible_states()) == [0]
    assert hs.deviation(6) < 1e-8


def test_resume_after_kill(tmp_path, cstr, cstr_ss):
    """Kill a sweep part-way (SIGKILL), resume: nothing lost, nothing twice, same result."""
    db = tmp_path / "study.sqlite"
    script = textwrap.dedent(f"""
        import lqempc as lq
        p = lq.models.cstr()
        X0 = lq.sobol_states(p, 6, seed=5)
        lq.stabilizing_horizon(p, "ii", X0, (1, 2, 3, 4, 5), store={str(db)!r}, serial=True,
                               quiet=True, steps=300)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    n_before = 0
    t0 = time.time()
    try:
        while time.time() - t0 < 120:
            time.sleep(0.05)
            if db.exists():
                try:
                    with sqlite3.connect(db) as con:
                        n_before = con.execute("SELECT COUNT(*) FROM samples").fetchone()[0]
                except sqlite3.OperationalError:
                    continue
                if n_before >= 5:
                    break
            if proc.poll() is not None:
                break
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    with sqlite3.connect(db) as con:
        n_before = con.execute("SELECT COUNT(*) FROM samples").fetchone()[0]
    total = 5 * 6
    assert 0 < n_before < total, n_before
    X0 = lq.sobol_states(cstr, 6, seed=5)
    hs = lq.stabilizing_horizon(cstr, "ii", X0, (1, 2, 3, 4, 5), store=str(db), serial=True,
                                quiet=True, steps=300)
    assert hs.resumed == n_before and hs.computed == total - n_before
    with sqlite3.connect(db) as con:
        rows = con.execute("SELECT N, idx FROM samples").fetchall()
    assert len(rows) == total == len(set(rows))
    ref = lq.stabilizing_horizon(cstr, "ii", X0, (1, 2, 3, 4, 5), steady_state=cstr_ss, serial=True,
                                 quiet=True, steps=300)
    for k, r in ref.results.items():
        assert hs.results[k]["deviation"] == pytest.approx(r["deviation"], abs=1e-12)
    # a second resume computes nothing
    again = lq.stabilizing_horizon(cstr, "ii", X0, (1, 2, 3, 4, 5), store=str(db), serial=True,
                                   quiet=True, steps=300)
    assert again.computed == 0 and again.resumed == total


def test_different_study_refused(tmp_path, cstr, cstr_ss, states):
    db = str(tmp_path / "s.sqlite")
    lq.stabilizing_horizon(cstr, "iii", states[:1], (1,), steady_state=cstr_ss, store=db, serial=True, quiet=True)
    with pytest.raises(lq.StudyError, match="holds a different study.*scheme"):
        lq.stabilizing_horizon(cstr, "ii", states[:1], (1,), steady_state=cstr_ss, store=db, serial=True,
                               quiet=True)


def test_a_store_of_plain_loops_is_not_taken_for_accelerated_ones(tmp_path, cstr, cstr_ss, states):
    """accelerate changes what a sample holds (its trajectory after a jump): it is part of the store's key."""
    db = str(tmp_path / "s.sqlite")
    plain = lq.stabilizing_horizon(cstr, "ii", states[:1], (3,), steady_state=cstr_ss, store=db, serial=True,
                                   quiet=True)
    with pytest.raises(lq.StudyError, match="holds a different study.*accelerate"):
        lq.stabilizing_horizon(cstr, "ii", states[:1], (3,), steady_state=cstr_ss, store=db, serial=True,
                               quiet=True, accelerate=True)
    fast = lq.stabilizing_horizon(cstr, "ii", states[:1], (3,), steady_state=cstr_ss, serial=True, quiet=True,
                                  accelerate=True)
    a, b = plain.results[(3, 0)], fast.results[(3, 0)]
    assert b["jumps"] > 0 and b["steps"] < a["steps"] and a["jumps"] == 0
    assert b["deviation"] == pytest.approx(a["deviation"], rel=1e-7)


def test_bad_initial_states(cstr, cstr_ss):
    with pytest.raises(ModelError, match=r"initial_states must have shape \(M, 2\)"):
        lq.stabilizing_horizon(cstr, "ii", [[0.1, 0.2, 0.3]], (1,), steady_state=cstr_ss, serial=True)
    with pytest.raises(ModelError, match="outside the state bounds"):
        lq.stabilizing_horizon(cstr, "ii", [[0.1, 2.0]], (1,), steady_state=cstr_ss, serial=True)


def test_progress_bar_on_terminal_only(cstr, cstr_ss, states, capsys):
    lq.stabilizing_horizon(cstr, "iii", states[:1], (1,), steady_state=cstr_ss, serial=True)
    assert "scheme (iii)" not in capsys.readouterr().err  # stderr is not a terminal under pytest


def test_pool_workers_die_with_their_driver(tmp_path):
    """SIGKILL the driver of a default pool: its workers exit within seconds."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "driver.py"
    script.write_text(
        "import os, sys, time\n"
        "from lqempc.loops.sweep import process_pool\n"
        "if __name__ == '__main__':\n"
        "    ex = process_pool(2)\n"
        "    futs = [ex.submit(time.sleep, 60) for _ in range(4)]\n"
        "    time.sleep(1.0)\n"
        "    print(' '.join(str(p) for p in ex._processes), flush=True)\n"
        "    time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    pids = [int(v) for v in p.stdout.readline().split()]
    assert len(pids) == 2
    p.send_signal(signal.SIGKILL)
    p.wait()

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        try:  # a zombie waiting for its reaper counts as gone
            with open(f"/proc/{pid}/stat") as f:
                return f.read().split()[2] != "Z"
        except OSError:
            return False

    deadline = time.time() + 10
    while time.time() < deadline and any(alive(q) for q in pids):
        time.sleep(0.2)
    assert not any(alive(q) for q in pids)
