"""The sweeps' process pool: workers from a fork server, silent, and gone when the driver is killed."""

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

import lqempc as lq
from lqempc.loops.parallel import process_pool, run_tasks


def _descendants(pid: int) -> set:
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        try:
            kids = pathlib.Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        out |= {int(k) for k in kids}
        todo += [int(k) for k in kids]
    return out


def _alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not pathlib.Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_workers_exit_when_the_driver_is_killed():
    driver = subprocess.Popen([sys.executable, "-c", "import time; from lqempc.loops.parallel import run_tasks; "
                               "run_tasks(time.sleep, [120, 120], lambda r: None, workers=2)"])
    try:
        deadline = time.time() + 60
        while time.time() < deadline and len(_descendants(driver.pid)) < 3:  # the fork server and two workers
            time.sleep(0.2)
        kids = _descendants(driver.pid)
        assert len(kids) >= 3, kids
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(10)
        deadline = time.time() + 15
        while time.time() < deadline and any(_alive(p) for p in kids):
            time.sleep(0.2)
        assert not [p for p in kids if _alive(p)]
    finally:
        if driver.poll() is None:
            driver.kill()


def test_pool_workers_are_not_forked_from_the_driver():
    """A forked child inherits the driver's threads' locks; the pool starts its workers from a fork server."""
    ex = process_pool(1)
    try:
        assert ex._mp_context.get_start_method() in ("forkserver", "spawn")
        assert ex.submit(os.getppid).result(timeout=60) != os.getpid()
    finally:
        ex.shutdown()


def test_worker_results_equal_serial_ones():
    prob = lq.models.cstr()
    X0 = [[0.3, 0.7], [0.6, 0.2]]
    par = lq.stabilizing_horizon(prob, "iii", X0, [2], quiet=True, workers=2)
    ser = lq.stabilizing_horizon(prob, "iii", X0, [2], quiet=True, serial=True)
    same = lambda r: {k: (v["success"], v["x_final"]) for k, v in r.results.items()}
    assert same(par) == same(ser) and len(par.results) == 2


def test_run_tasks_serial_and_pooled_agree():
    got = {"serial": [], "pool": []}
    run_tasks(abs, [-1, -2, -3], got["serial"].append, serial=True)
    run_tasks(abs, [-1, -2, -3], got["pool"].append, workers=2)
    assert sorted(got["serial"]) == sorted(got["pool"]) == [1, 2, 3]


# -- calling contexts: a script without a main guard, a forked child, a notebook -----------------------------------
SWEEP = ('lq.stabilizing_horizon(lq.models.cstr(), "iii", [[0.45, 0.55], [0.55, 0.45], [0.4, 0.6]], [1, 2], '
         'steps=15, workers=2).deviation(2)')


def _script(tmp_path, text: str, name: str = "user_script.py"):
    path = tmp_path / name
    path.write_text(text)
    return subprocess.run([sys.executable, str(path)], capture_output=True, text=True, timeout=300, cwd=tmp_path)


def test_a_script_without_a_main_guard_runs_serially_with_one_warning(tmp_path):
    """Without `if __name__ == "__main__":` each pool worker would import the script and run its sweep again
    (it died with BrokenProcessPool): the sweep runs in the script's process, with one warning line that
    names the fix, and gives the same numbers as a serial sweep."""
    r = _script(tmp_path, f"import lqempc as lq\nprint('dev', {SWEEP})\n"
                          f"print('serial', {SWEEP.replace('workers=2', 'serial=True')})\n")
    assert r.returncode == 0, r.stderr[-2000:]
    out = dict(line.split() for line in r.stdout.splitlines() if line.split()[0] in ("dev", "serial"))
    assert float(out["dev"]) == float(out["serial"])
    warn = [ln for ln in r.stderr.splitlines() if "no process pool" in ln]
    assert len(warn) == 1 and 'if __name__ == "__main__":' in warn[0] and "user_script.py" in warn[0]


def test_a_guarded_script_uses_the_pool(tmp_path):
    r = _script(tmp_path, "import os\nimport lqempc as lq\nfrom lqempc.loops import parallel\n"
                          "if __name__ == '__main__':\n    assert parallel.pool_obstacle() is None\n"
                          f"    print('dev', {SWEEP})\n")
    assert r.returncode == 0 and "no process pool" not in r.stderr, r.stderr[-2000:]


def test_a_sweep_in_a_forked_child_after_one_in_the_parent(tmp_path):
    """The parent ran a sweep (its fork server runs); a child forked afterwards (os.fork, and a
    multiprocessing worker of the fork start method) runs its own sweep: it died with ChildProcessError
    from the parent's fork server."""
    r = _script(tmp_path, f"""import multiprocessing as mp
import os
import lqempc as lq

def sweep(q=None):
    d = {SWEEP}
    if q is not None:
        q.put(d)
    return d

if __name__ == "__main__":
    a = sweep()
    pid = os.fork()
    if pid == 0:
        try:
            os._exit(0 if sweep() == a else 3)
        except BaseException:
            os._exit(4)
    print("fork", os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]))
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=sweep, args=(q,))
    p.start()
    b = q.get(timeout=240)
    p.join(60)
    print("process", p.exitcode, b == a)
""", "forked.py")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "fork 0" in r.stdout and "process 0 True" in r.stdout, (r.stdout, r.stderr[-3000:])


def test_a_sweep_in_a_notebook_kernel(tmp_path):
    """In a Jupyter kernel (no main file) the pool runs, and gives the serial sweep's numbers."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("import lqempc as lq\nfrom lqempc.loops import parallel\n"
                                          "assert parallel.pool_obstacle() is None\n"
                                          f"a = {SWEEP}\nb = {SWEEP.replace('workers=2', 'serial=True')}\n"
                                          "assert a == b, (a, b)\nprint('ok', a)")]
    NotebookClient(nb, timeout=240, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    out = "".join(o.get("text", "") for o in nb.cells[0].outputs)
    assert "ok" in out
