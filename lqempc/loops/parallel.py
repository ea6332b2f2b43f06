"""Parallel execution of independent tasks: executors, worker-side caches, progress.

The sweeps (:mod:`lqempc.loops.sweep`, :mod:`lqempc.loops.horizon`) hand each task to a
:class:`concurrent.futures.Executor`: a process pool over the cores by
default (:func:`process_pool`), or a Dask ``distributed`` client's executor
for a cluster.  A model reaches the workers pickled (:func:`model_payload`);
each worker keeps what it builds in :func:`lqempc.core.cache.cached_by_value`,
keyed by the model's fingerprint, the steady state and the options, so a
solver is built once per (worker, settings) and a changed setting rebuilds.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import sys
import time
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from typing import Optional

from ..model.problem import EconomicOCP

__all__ = ["model_payload", "worker_model", "process_pool", "run_tasks", "study_executor", "pool_obstacle",
           "PoolUnavailable"]


def model_payload(prob: EconomicOCP) -> tuple[bytes, str]:
    """The pickled model and its fingerprint (the key of the workers' caches)."""
    b = pickle.dumps(prob)
    return b, hashlib.sha256(b).hexdigest()


def _worker_init(parent: int, verbose: bool) -> None:
    """Pool-worker initializer: the driver's :mod:`lqempc.noise` mode, and an exit when the driver dies."""
    from .. import noise

    noise.set_verbose(verbose)
    if not verbose:  # the workers' solver chatter is counted and dropped, as in the driver
        noise.count_streams()
    _exit_with_parent(parent)


def _exit_with_parent(parent: int) -> None:
    """End this worker when the driver process ``parent`` dies.

    On Linux the kernel sends SIGTERM when the worker's parent (the fork
    server, which itself exits with the driver) dies (``PR_SET_PDEATHSIG``);
    everywhere a daemon thread also checks every 0.5 s that the driver is
    still alive.  Without this, workers of a killed driver stay alive blocked
    on the task queue.
    """
    import threading

    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: the thread below still does it
        pass

    def alive() -> bool:
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # a process of another user has the pid: not ours, but it exists
            return True
        return True

    def watch() -> None:
        while alive():
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="lqempc-parent-watch").start()


class PoolUnavailable(RuntimeError):
    """A process pool cannot run here; the message says why and what fixes it."""


def process_pool(workers: Optional[int] = None) -> ProcessPoolExecutor:
    """The default executor of sweeps: a process pool whose workers exit when the driver dies.

    A Dask ``distributed`` client's executor manages its own workers: they
    outlive a killed driver until the scheduler notices it is gone (its
    heartbeat timeout), and a ``LocalCluster`` started by the driver dies
    with it.

    Raises
    ------
    PoolUnavailable
        Where a pool cannot work (:func:`pool_obstacle`); the sweeps then run
        serially with one warning line.
    """
    from .. import noise

    why = pool_obstacle()
    if why is not None:
        raise PoolUnavailable(why)
    return ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1, mp_context=_context(),
                               initializer=_worker_init, initargs=(os.getpid(), noise.is_verbose()))


GUARD_FIX = 'put the script\'s calls under `if __name__ == "__main__":`'


def pool_obstacle() -> Optional[str]:
    """Why a process pool cannot run here, or None.

    - In a process that is still importing its main module for
      :mod:`multiprocessing` (a worker that runs a script's unguarded code):
      starting processes there is an error.
    - Under a main script (or ``python -m`` module) without an
      ``if __name__ == "__main__":`` block: each worker would import the
      script again and run its sweep again (``BrokenProcessPool``).  The
      file is read, not run: a guard anywhere at its top level counts.

    Notebooks, ``python -c`` and interactive sessions have no main file and
    are never an obstacle.
    """
    import multiprocessing as mp

    if getattr(mp.current_process(), "_inheriting", False):
        return "this process is still starting (a worker importing the main script), so it cannot start workers"
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path or not str(path).endswith(".py") or not os.path.isfile(path):
        return None
    if _has_main_guard(path):
        return None
    return (f"the main script {os.path.basename(path)} has no `if __name__ == \"__main__\":` block, and each "
            "worker process would import it again and rerun it")


def _has_main_guard(path: str) -> bool:
    """The file has a top-level ``if __name__ == "__main__":`` (either order of the comparison); a file that
    cannot be read or parsed counts as guarded (the pool is tried, and a broken one falls back)."""
    import ast

    try:
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read(), filename=path)
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return True
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Compare) and len(node.test.ops) == 1 \
                and isinstance(node.test.ops[0], ast.Eq):
            sides = [node.test.left, node.test.comparators[0]]
            names = [v.id for v in sides if isinstance(v, ast.Name)]
            consts = [v.value for v in sides if isinstance(v, ast.Constant)]
            if names == ["__name__"] and consts == ["__main__"]:
                return True
    return False


_WARNED: set = set()


def warn_serial(why: str) -> None:
    """One warning line per reason and process: the sweeps run serially, and how to have the pool back."""
    import warnings

    if why in _WARNED:
        return
    _WARNED.add(why)
    fix = f"; {GUARD_FIX} to run them in parallel" if "__main__" in why or "main script" in why else ""
    warnings.warn(f"lqempc: no process pool ({why}); the sweeps run serially in this process{fix}",
                  RuntimeWarning, stacklevel=3)


def _warm_up() -> int:
    """A study's first task on each worker: matplotlib imported (0.4 s) while the driver solves the steady
    state, so that the figures, drawn on the workers at the end, do not wait for it."""
    from .. import plotting

    plotting._plt()
    return os.getpid()


def _context():
    """The workers' start method: ``forkserver`` where there is one, else ``spawn``; never ``fork``.

    A forked child inherits the driver's threads' locks in whatever state they
    were (Dask's client threads, a Jupyter kernel's, BLAS thread pools), and can
    hang on its first task.  The fork server is a clean single-threaded process
    started once per driver, with CasADi and the sweeps imported, so a pool
    still starts in a fraction of a second.  Its workers import the user's
    main script again (as ``__mp_main__``), so a script needs the
    ``if __name__ == "__main__":`` guard for a pool; without one
    (:func:`pool_obstacle`) the sweeps run serially with one warning line.
    In a process forked from one that started the server, the server is the
    parent's: :func:`_own_forkserver` starts one of the child's own.
    """
    import multiprocessing as mp

    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    _own_forkserver()
    ctx = mp.get_context("forkserver")
    with contextlib.suppress(ValueError, RuntimeError):  # the server may already run: its preload is kept
        ctx.set_forkserver_preload(["lqempc.loops.sweep", "lqempc.loops.horizon", "lqempc.study"])
    return ctx


_SERVER_OWNER = [None]  # the pid whose fork server multiprocessing's state describes


def _own_forkserver() -> None:
    """In a process forked from one that started the fork server, forget the parent's server.

    ``multiprocessing.forkserver`` keeps the server's pid and socket in a module-level object; a forked
    child inherits it, and its next pool dies with ``ChildProcessError: No child processes`` (the server is
    its parent's child, not its own).  Written by hand because the standard library has no call for it:
    the inherited state is reset so that the child starts a server of its own.
    """
    import multiprocessing.forkserver as fsm

    pid = os.getpid()
    if _SERVER_OWNER[0] not in (None, pid):
        fs = getattr(fsm, "_forkserver", None)
        if fs is not None and getattr(fs, "_forkserver_pid", None) is not None:
            with contextlib.suppress(OSError, TypeError):
                os.close(fs._forkserver_alive_fd)
            for name in ("_forkserver_pid", "_forkserver_alive_fd", "_forkserver_address"):
                if hasattr(fs, name):
                    setattr(fs, name, None)
            import threading

            fs._lock = threading.Lock()
    _SERVER_OWNER[0] = pid


@contextlib.contextmanager
def study_executor(workers: Optional[int] = None, scheduler: Optional[str] = None):
    """The executor of a study: a process pool, or the executor of a Dask ``distributed`` client connected to
    ``scheduler`` (an address such as ``tcp://10.0.0.5:8786``); shut down or closed on exit.

    Raises
    ------
    StudyError
        When Dask ``distributed`` is not installed or the scheduler cannot be reached.
    """
    from ..exceptions import StudyError

    if scheduler is None:
        try:
            ex = process_pool(workers)
        except PoolUnavailable as exc:
            warn_serial(str(exc))
            yield None  # the stages run their sweeps in this process
            return
        for _ in range(workers or os.cpu_count() or 1):  # start the workers now, beside the first serial stages
            ex.submit(_warm_up)
        try:
            yield ex
        finally:
            ex.shutdown(cancel_futures=True)
        return
    try:
        from distributed import Client
    except ImportError:
        raise StudyError("--scheduler needs Dask distributed: pip install 'lqempc[dask]'") from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise StudyError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from None
    try:
        yield client.get_executor()
    finally:
        client.close()


class _ProgressLines:
    """Off a terminal: a line ``desc: done/total samples`` on stderr every ``period`` seconds."""

    def __init__(self, desc: str, total: int, done: int, enabled: bool, period: float = 10.0):
        self.desc, self.total, self.done, self.enabled, self.period = desc, total, done, enabled, period
        self.t0 = self.last = time.perf_counter()

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if self.enabled and now - self.last >= self.period:
            self.last = now
            print(f"    {self.desc or 'samples'}: {self.done}/{self.total} samples ({now - self.t0:.0f} s)",
                  file=sys.__stderr__, flush=True)


def run_tasks(fn, payloads: list, on_result, *, executor: Optional[Executor] = None, serial: bool = False,
              workers: Optional[int] = None, desc: str = "", total: Optional[int] = None, initial: int = 0,
              quiet: bool = False, weight=lambda p: 1) -> None:
    """Run ``fn`` on every payload, in this process or on an executor, with a progress bar.

    ``on_result`` is called in this process as each result arrives (in completion
    order).  Without ``executor`` a process pool with ``workers`` processes is
    started and shut down.  The bar shows only on a terminal and not when ``quiet``.
    """
    from tqdm import tqdm  # a terminal bar: it is shown only when stderr is a tty

    total = sum(weight(p) for p in payloads) + initial if total is None else total
    tty = sys.__stderr__ is not None and sys.__stderr__.isatty()
    bar = tqdm(total=total, initial=initial, desc=desc, disable=quiet or not tty, leave=False)
    lines = _ProgressLines(desc, total, initial, enabled=not quiet and not tty)
    own = None
    left = list(payloads)

    def inline(todo):
        for p in todo:
            on_result(fn(p))
            bar.update(weight(p)); lines.update(weight(p))

    try:
        ex = executor
        if not (serial or not payloads) and ex is None:
            try:
                own = ex = process_pool(workers)
            except PoolUnavailable as exc:
                warn_serial(str(exc))
                serial = True
        if serial or not payloads:
            inline(left)
        else:
            left = _on_pool(ex, fn, payloads, on_result, bar, lines, weight)
            inline(left)
    finally:
        bar.close()
        if own is not None:
            own.shutdown(wait=True, cancel_futures=True)


def _on_pool(ex, fn, payloads: list, on_result, bar, lines, weight) -> list:
    """Run the payloads on ``ex``; the payloads still to do where the pool broke (a worker died, or could not
    start: each is then run in this process after one warning line), else ``[]``."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        futs = {ex.submit(fn, p): i for i, p in enumerate(payloads)}
    except (BrokenProcessPool, RuntimeError, OSError) as exc:
        warn_serial(f"the process pool could not start: {type(exc).__name__}: {str(exc).splitlines()[0][:160]}")
        return list(payloads)
    done = set()
    try:
        for f in as_completed(futs):
            res = f.result()
            done.add(futs[f])
            on_result(res)
            p = payloads[futs[f]]
            bar.update(weight(p)); lines.update(weight(p))
    except BrokenProcessPool as exc:
        warn_serial(f"a worker process died ({str(exc).splitlines()[0][:160]})")
        return [p for i, p in enumerate(payloads) if i not in done]
    return []


def worker_model(payload_bytes: bytes, key: str) -> EconomicOCP:
    """The model of a task, unpickled once per worker process (:func:`lqempc.core.cache.cached_by_value`)."""
    from ..core.cache import cached_by_value

    return cached_by_value(("model", key), lambda: pickle.loads(payload_bytes), "WorkerModel")
