"""Parallel execution of independent tasks: executors, worker-side caches, progress.

The sweeps (:mod:`lqempc.sweep`, :mod:`lqempc.horizon`) hand each task to a
:class:`concurrent.futures.Executor`: a process pool over the cores by
default (:func:`process_pool`), or a Dask ``distributed`` client's executor
for a cluster.  A model reaches the workers pickled (:func:`model_payload`);
each worker keeps what it builds in :func:`lqempc.cache.cached_by_value`,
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

from .problem import EconomicOCP

__all__ = ["model_payload", "worker_model", "process_pool", "run_tasks", "study_executor"]


def model_payload(prob: EconomicOCP) -> tuple[bytes, str]:
    """The pickled model and its fingerprint (the key of the workers' caches)."""
    b = pickle.dumps(prob)
    return b, hashlib.sha256(b).hexdigest()


def _worker_init(parent: int, verbose: bool) -> None:
    """Pool-worker initializer: the driver's :mod:`lqempc.noise` mode, and an exit when the driver dies."""
    from . import noise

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


def process_pool(workers: Optional[int] = None) -> ProcessPoolExecutor:
    """The default executor of sweeps: a process pool whose workers exit when the driver dies.

    A Dask ``distributed`` client's executor manages its own workers: they
    outlive a killed driver until the scheduler notices it is gone (its
    heartbeat timeout), and a ``LocalCluster`` started by the driver dies
    with it.
    """
    from . import noise

    return ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1, mp_context=_context(),
                               initializer=_worker_init, initargs=(os.getpid(), noise.is_verbose()))


def _warm_up() -> int:
    """A study's first task on each worker: matplotlib imported (0.4 s) while the driver solves the steady
    state, so that the figures, drawn on the workers at the end, do not wait for it."""
    from . import plotting

    plotting._plt()
    return os.getpid()


def _context():
    """The workers' start method: ``forkserver`` where there is one, else ``spawn``; never ``fork``.

    A forked child inherits the driver's threads' locks in whatever state they
    were (Dask's client threads, a Jupyter kernel's, BLAS thread pools), and can
    hang on its first task.  The fork server is a clean single-threaded process
    started once per driver, with CasADi and the sweeps imported, so a pool
    still starts in a fraction of a second; the user's ``__main__`` is not
    imported again (no ``if __name__ == "__main__"`` guard is needed).
    """
    import multiprocessing as mp

    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    with contextlib.suppress(ValueError, RuntimeError):  # the server may already run: its preload is kept
        ctx.set_forkserver_preload(["lqempc.sweep", "lqempc.horizon", "lqempc.study"])
    return ctx


@contextlib.contextmanager
def study_executor(workers: Optional[int] = None, scheduler: Optional[str] = None):
    """The executor of a study: a process pool, or the executor of a Dask ``distributed`` client connected to
    ``scheduler`` (an address such as ``tcp://10.0.0.5:8786``); shut down or closed on exit.

    Raises
    ------
    StudyError
        When Dask ``distributed`` is not installed or the scheduler cannot be reached.
    """
    from .exceptions import StudyError

    if scheduler is None:
        ex = process_pool(workers)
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
    try:
        if serial or not payloads:
            for p in payloads:
                on_result(fn(p))
                bar.update(weight(p)); lines.update(weight(p))
        else:
            ex = executor
            if ex is None:
                own = ex = process_pool(workers)
            futs = {ex.submit(fn, p): p for p in payloads}
            for f in as_completed(futs):
                on_result(f.result())
                bar.update(weight(futs[f])); lines.update(weight(futs[f]))
    finally:
        bar.close()
        if own is not None:
            own.shutdown(wait=True, cancel_futures=True)


def worker_model(payload_bytes: bytes, key: str) -> EconomicOCP:
    """The model of a task, unpickled once per worker process (:func:`lqempc.cache.cached_by_value`)."""
    from .cache import cached_by_value

    return cached_by_value(("model", key), lambda: pickle.loads(payload_bytes), "WorkerModel")
