"""`lqempc analyze --scheduler`: a quick study on a real Dask cluster (two worker processes) equals the serial one."""

import json
import pathlib
import sqlite3
import subprocess
import sys

from distributed import Client, LocalCluster

MODELS = str(pathlib.Path(__file__).parent / "data" / "hostile_models.py")


def _analyze(out, *extra):
    r = subprocess.run([sys.executable, "-m", "lqempc.cli", "analyze", f"{MODELS}:myopic", "--quick", "--quiet",
                        "--out", str(out), *extra], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads((out / "report.json").read_text())


def _pids(store: pathlib.Path) -> set:
    con = sqlite3.connect(store)
    try:
        return {json.loads(r)["pid"] for (r,) in con.execute("SELECT result FROM samples")}
    finally:
        con.close()


def test_study_on_a_dask_cluster_equals_the_serial_study(tmp_path):
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        on_cluster = _analyze(tmp_path / "dask", "--scheduler", cluster.scheduler_address)
        worker_pids = set(client.run(lambda: __import__("os").getpid()).values())
    assert on_cluster["executor"] == {"scheduler": cluster.scheduler_address}
    used = _pids(tmp_path / "dask" / "sweep_ii.sqlite")
    assert used and used <= worker_pids  # the closed loops ran on the cluster's workers
    serial = _analyze(tmp_path / "serial", "--workers", "1")
    for key in ("table1", "min_time", "min_time_tolerance", "assumptions", "invariance"):
        assert on_cluster[key] == serial[key], key


def test_unreachable_scheduler_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "lqempc.cli", "analyze", f"{MODELS}:myopic", "--quick", "--out",
                        str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "cannot connect to the Dask scheduler at tcp://127.0.0.1:9" in r.stderr
