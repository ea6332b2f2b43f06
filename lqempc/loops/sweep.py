"""Sampled sweeps over (horizon, initial state): parallel, resumable, with progress.

The work unit is one closed loop for one ``(N, x̂_0)``.  It runs on any
:class:`concurrent.futures.Executor`: a process pool over the cores by
default, or a Dask ``distributed`` client's ``client.get_executor()`` for a
cluster.  **How a model reaches the workers:** an :class:`EconomicOCP`
pickles through its CasADi functions (serialised expression graphs), so any
model — lambdas included — can be shipped; each worker process keeps the
OCP solvers it has built in a cache keyed by the model's fingerprint, so a
solver is built once per (worker, N, scheme) and not once per sample.

With ``store="study.sqlite"`` each finished sample is committed to SQLite the
moment its result arrives; running the same study again skips the samples
already stored and computes only the rest.  A different study on the same
file is refused.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Iterable, Optional, Sequence

import numpy as np

from .._compat import keyword_only
from ..core.cache import cached_by_value, make_key
from ..exceptions import ModelError, StudyError
from ..options import OCPOptions
from .parallel import model_payload, process_pool, run_tasks, worker_model
from ..model.problem import EconomicOCP, Scheme, as_scheme, check_horizon, check_state, check_steps
from ..core.results import Result
from ..steady.sop import SteadyState, default_steady_state

__all__ = ["HorizonStudy", "stabilizing_horizon", "grid_states", "sobol_states", "StudyStore", "process_pool",
           "fit_exponential", "run_tasks", "model_payload"]  # the last three live in lqempc.loops.parallel


# -- initial states ----------------------------------------------------------------
def grid_states(prob: EconomicOCP, n: int | Sequence[int] = 11, *, lb=None, ub=None) -> np.ndarray:
    """A regular grid over the state box (the x-projection of Z's box).

    Parameters
    ----------
    n : int or sequence of int
        Points per axis.
    lb, ub : array_like, optional
        Override the box (default: the state bounds, and the model's
        ``sample_box`` where they are infinite).

    Examples
    --------
    >>> import lqempc as lq
    >>> X = lq.grid_states(lq.models.cstr(), 3)     # 3 points per axis of [0, 1]²
    >>> X.shape
    (9, 2)
    >>> print(X[:3])
    [[0.  0. ]
     [0.  0.5]
     [0.  1. ]]
    """
    blo, bhi = prob.finite_box()
    lo = np.asarray(blo[:prob.nx] if lb is None else lb, float)
    hi = np.asarray(bhi[:prob.nx] if ub is None else ub, float)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ModelError("grid_states needs a finite box: give the model a sample_box, or pass lb and ub")
    ns = [int(n)] * prob.nx if np.isscalar(n) else [int(k) for k in n]
    axes = [np.linspace(a, b, k) for a, b, k in zip(lo, hi, ns)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, prob.nx)


def sobol_states(prob: EconomicOCP, n: int, *, seed: int = 0, lb=None, ub=None) -> np.ndarray:
    """``n`` scrambled Sobol points in the state box, deterministic by ``seed``.

    Examples
    --------
    >>> import lqempc as lq
    >>> X = lq.sobol_states(lq.models.cstr(), 4, seed=0)
    >>> X.shape, bool(((X >= 0) & (X <= 1)).all())
    ((4, 2), True)
    """
    from scipy.stats import qmc

    blo, bhi = prob.finite_box()
    lo = np.asarray(blo[:prob.nx] if lb is None else lb, float)
    hi = np.asarray(bhi[:prob.nx] if ub is None else ub, float)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ModelError("sobol_states needs a finite box: give the model a sample_box, or pass lb and ub")
    import warnings

    with warnings.catch_warnings():  # n need not be a power of 2 for a sample of states
        warnings.simplefilter("ignore", UserWarning)
        pts = qmc.Sobol(d=prob.nx, scramble=True, seed=seed).random(n)
    return qmc.scale(pts, lo, hi)


def fit_exponential(N: Sequence[float], rho: Sequence[float]) -> dict:
    """Least-squares fit ``ρ ≈ c e^{-a N}`` on ``log ρ`` (positive finite values only)."""
    N = np.asarray(N, float)
    r = np.asarray(rho, float)
    ok = np.isfinite(r) & (r > 0)
    if ok.sum() < 2:
        return {"c": float("nan"), "a": float("nan"), "points": int(ok.sum())}
    slope, icpt = np.polyfit(N[ok], np.log(r[ok]), 1)
    return {"c": float(np.exp(icpt)), "a": float(-slope), "points": int(ok.sum())}


#: a closed loop that did not settle at a fixed point is judged by its last TAIL states (a cycle of up to
#: this period counts by its envelope, not by the phase it happened to end in)
TAIL = 12


def tail_envelope(cl, x_bar: np.ndarray) -> np.ndarray:
    """Per state, ``max |x_k − x̄|`` over the loop's last :data:`TAIL` states, or ``|x_T − x̄|`` where the loop
    stopped at a fixed point: the eventual deviation of a loop that cycles (a period-2 oscillation on a
    bound, a loop sensitive to round-off) does not depend on the step it stopped at."""
    X = np.asarray(cl.x, float)
    if cl.stopped_early or X.shape[0] == 0:
        return np.abs(X[-1] - x_bar)
    return np.abs(X[-TAIL:] - x_bar).max(axis=0)


# -- worker side ----------------------------------------------------------------------
def _run_sample(payload: dict) -> dict:
    """One closed loop; runs in a worker process (or inline).  The solver is found again by value:
    model fingerprint, steady state, N, scheme and options (storage included)."""
    from .closed_loop import simulate_closed_loop
    from ..ocp.solver import OCPSolver

    key = payload["model_key"]
    prob = worker_model(payload["model"], key)
    ss, opts = payload["steady_state"], payload["options"]
    N, scheme = payload["N"], payload["scheme"]
    solver = cached_by_value(make_key("OCPSolver", model=key, steady_state=ss, N=N, scheme=scheme, options=opts),
                             lambda: OCPSolver(prob, N, scheme, steady_state=ss, options=opts), "OCPSolver")
    t0 = time.perf_counter()
    cl = simulate_closed_loop(prob, payload["x0"], N, scheme, payload["steps"], steady_state=ss,
                              solver=solver, fixed_point_tol=payload["fixed_point_tol"],
                              accelerate=payload.get("accelerate", False))
    return {"N": N, "idx": payload["idx"], "x0": list(map(float, payload["x0"])),
            "success": bool(cl.success), "deviation": float(cl.deviation), "steps": int(cl.steps),
            "stopped_early": bool(cl.stopped_early), "failed_step": cl.failed_step,
            "status": str(cl.statuses[-1]) if cl.statuses else "", "x_final": cl.x[-1].tolist(),
            "x_tail": tail_envelope(cl, payload["steady_state"].x).tolist(),
            "fallbacks": int(sum(s == "ipopt" for s in cl.solvers)) if opts.method == "sqp" else 0,
            "solves": len(cl.statuses), "jumps": len(cl.jumps), "time": time.perf_counter() - t0, "pid": os.getpid(),
            "stage_cost_sum": _stage_cost_sum(prob, cl), "u_final": cl.u[-1].tolist() if len(cl.u) else None}


def _stage_cost_sum(prob: EconomicOCP, cl) -> float:
    """``Σ_k ℓ(x_k, u_k)`` over the loop's steps, for its economic performance (:mod:`lqempc.outlook`); NaN
    where Steffensen's jumps make the states not a trajectory, or where the loop failed."""
    from .closed_loop import stage_cost_sum

    if cl.jumps or not cl.success or len(cl.u) == 0:
        return float("nan")
    return stage_cost_sum(prob, cl.x, cl.u)


# -- store ----------------------------------------------------------------------------
class StudyStore:
    """SQLite file holding one study's settings and its finished samples.

    Notes
    -----
    Table ``meta`` keeps the study fingerprint; table ``samples`` has one row
    per ``(N, idx)`` (primary key, so a sample can never be stored twice),
    committed as soon as it is written.
    """

    def __init__(self, path: str, fingerprint: dict):
        self.path = str(path)
        try:
            self.con = sqlite3.connect(self.path, timeout=30)
            self.con.execute("PRAGMA journal_mode=WAL")
            self.con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self.con.execute("CREATE TABLE IF NOT EXISTS samples (N INTEGER, idx INTEGER, result TEXT, "
                             "PRIMARY KEY (N, idx))")
            self.con.commit()
            row = self.con.execute("SELECT value FROM meta WHERE key='study'").fetchone()
        except sqlite3.DatabaseError as exc:
            raise StudyError(f"{self.path} is damaged ({exc}); delete it to recompute its samples") from None
        fp = json.dumps(fingerprint, sort_keys=True)
        if row is None:
            self.con.execute("INSERT INTO meta VALUES ('study', ?)", (fp,))
            self.con.commit()
        elif row[0] != fp:
            old = json.loads(row[0])
            diff = sorted(k for k in set(old) | set(fingerprint) if old.get(k) != json.loads(fp).get(k))
            self.con.close()
            raise StudyError(f"{self.path} holds a different study (differs in: {', '.join(diff)}); "
                             "use another file or delete it")

    def done(self) -> dict:
        return {(n, i): json.loads(r) for n, i, r in self.con.execute("SELECT N, idx, result FROM samples")}

    def add(self, result: dict) -> None:
        self.con.execute("INSERT INTO samples VALUES (?, ?, ?)",
                         (int(result["N"]), int(result["idx"]), json.dumps(result)))
        self.con.commit()

    def close(self) -> None:
        self.con.close()


# -- the study ------------------------------------------------------------------------
@dataclass(frozen=True)
class HorizonStudy(Result):
    """Closed loops for every (N, initial state) of one scheme.

    Attributes
    ----------
    scheme : Scheme
    N_values : tuple of int
    initial_states : ndarray
    results : dict
        ``(N, idx) → dict`` with ``success``, ``deviation``, ``steps``,
        ``status``, ``x_final``, … of each closed loop.
    steps : int
    computed, resumed : int
        Samples computed in this call, and taken from the store.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> X0 = np.array([[0.3, 0.7], [0.6, 0.4]])
    >>> hs = lq.stabilizing_horizon(lq.models.cstr(), "ii", X0, [1, 4], serial=True, quiet=True)
    >>> round(hs.deviation(1), 4), round(hs.deviation(4), 4)
    (0.0568, 0.0234)
    >>> hs.minimal_horizon(0.03)
    4
    """

    scheme: Scheme
    N_values: tuple
    initial_states: np.ndarray
    results: dict
    steps: int
    computed: int = 0
    resumed: int = 0
    settings: dict = field(default_factory=dict)
    x_bar: Optional[np.ndarray] = None
    x_scale: Optional[np.ndarray] = None

    def sample(self, N: int, idx: int) -> dict:
        return self.results[(int(N), int(idx))]

    def feasible_states(self) -> np.ndarray:
        """Indices of initial states whose closed loop succeeded for some N."""
        return np.array(sorted({i for (n, i), r in self.results.items() if r["success"]}), int)

    def deviation(self, N: int, *, feasible_only: bool = True, relative: bool = False) -> float:
        """Worst eventual deviation ``|x̂_T - x̄|`` over the initial states at horizon ``N``.

        Failed closed loops count as ``inf``; with ``feasible_only`` states
        that failed for every N in the study are left out.  ``relative``:
        ``max_i e_i / s_i`` with ``s`` the states' scales (their ranges,
        :mod:`lqempc.model.scaling`), a number that does not depend on units, and
        ``e`` the eventual deviation: at the loop's fixed point, or the
        envelope of its last :data:`TAIL` states where it did not settle
        (:func:`tail_envelope`).
        """
        idx = self.feasible_states() if feasible_only else np.arange(len(self.initial_states))
        if idx.size == 0:
            return float("inf")
        vals = [self.results[(int(N), int(i))] for i in idx]
        if relative:
            if self.x_bar is None or self.x_scale is None:
                raise ModelError("this study has no state scales: relative deviations need x_bar and x_scale")
            dev = lambda r: float(np.max(np.asarray(r.get("x_tail", np.abs(np.asarray(r["x_final"]) - self.x_bar)))
                                         / self.x_scale))
        else:
            dev = lambda r: r["deviation"]
        return float(max(dev(r) if r["success"] else np.inf for r in vals))

    def deviations(self, **kw) -> dict:
        return {int(N): self.deviation(N, **kw) for N in self.N_values}

    def minimal_horizon(self, rho: float, *, feasible_only: bool = True, relative: bool = False) -> Optional[int]:
        """Smallest N of the study such that for it and every larger N in the study the
        worst eventual deviation is ``<= rho`` (None if there is none)."""
        Ns = sorted(self.N_values)
        best = None
        for N in reversed(Ns):
            if self.deviation(N, feasible_only=feasible_only, relative=relative) <= rho:
                best = N
            else:
                break
        return best

    def to_dataframe(self, x_names=None):
        """One row per (N, sample) as a pandas ``DataFrame`` (:func:`lqempc.interop.frames.to_dataframe`).

        Examples
        --------
        >>> import lqempc as lq
        >>> hs = lq.stabilizing_horizon(lq.models.cstr(), "ii", [[0.3, 0.7]], [1], serial=True, quiet=True)
        >>> hs.to_dataframe(x_names=["x_A", "x_B"]).shape[0]
        1
        """
        from ..core.frames import pandas, study_frame

        return study_frame(pandas(), self, x_names)

    def fit(self) -> dict:
        """``c e^{-aN}`` fitted to ``deviation(N)`` (meaningful for scheme (ii))."""
        d = self.deviations()
        return fit_exponential(list(d), list(d.values()))

    _exclude = ("results",)  # keyed by (N, idx): written as the list "samples"

    def _extra_dict(self) -> dict:
        return {"deviation": self.deviations(), "fit": self.fit(),
                "samples": [self.results[k] for k in sorted(self.results)]}


def _digest(key) -> str:
    return hashlib.sha256(repr(key).encode()).hexdigest()


def _fingerprint(model_key: str, scheme: Scheme, N_values, X0, steps, fixed_point_tol, opts: OCPOptions,
                 ss, accelerate: bool = False) -> dict:
    """Everything that changes a sample's result: a store with another fingerprint is refused."""
    from ..core.cache import steady_state_key

    return {"model": model_key, "scheme": scheme.value,
            "N_values": [int(n) for n in N_values], "steps": int(steps),
            "initial_states": hashlib.sha256(np.ascontiguousarray(X0, float).tobytes()).hexdigest(),
            "n_states": int(len(X0)), "fixed_point_tol": fixed_point_tol, "fixed_point_tol_in": "state scales",
            "eventual": f"envelope of the last {TAIL} states",
            "method": opts.method,
            "options": _digest(opts.key()), "steady_state": _digest(steady_state_key(ss)),
            "x_bar": [round(float(v), 10) for v in ss.x], "accelerate": bool(accelerate)}


@keyword_only("steady_state", "executor", "store")
def stabilizing_horizon(prob: EconomicOCP, scheme, initial_states, N_values: Iterable[int], *,
                        steady_state: Optional[SteadyState] = None, executor: Optional[Executor] = None,
                        store: Optional[str] = None, steps: int = 300, fixed_point_tol: float = 1e-10,
                        options: Optional[OCPOptions] = None, method: Optional[str] = None,
                        quiet: bool = False, workers: Optional[int] = None, serial: bool = False,
                        accelerate: bool = False) -> HorizonStudy:
    r"""Closed loops of one scheme for every (N, initial state): the paper's problems (13)–(15), sampled.

    Parameters
    ----------
    prob : EconomicOCP
    scheme : Scheme or str
    initial_states : array_like, shape (M, nx)
        The sample ``X̃_0`` (see :func:`grid_states`, :func:`sobol_states`).
    N_values : iterable of int
    steady_state : SteadyState, optional
    executor : concurrent.futures.Executor, optional
        Where the samples run; default a process pool with ``workers``
        processes (``os.cpu_count()``).  For a cluster pass
        ``distributed.Client(...).get_executor()``.
    store : str, optional
        SQLite file; finished samples are committed at once and skipped when
        the same study runs again.
    steps : int
        Closed-loop length ``N_cl`` (runs stop earlier at a fixed point).
    fixed_point_tol : float
    options : OCPOptions, optional
        The OCP solver's settings (default: the rotated SQP's storage computed once here).
    method : str, optional
        Shorthand for ``options.method``.
    quiet : bool
        No progress bar (it shows only when stderr is a terminal anyway).
    serial : bool
        Run in this process, no executor.
    accelerate : bool
        Reach each loop's fixed point by Steffensen's acceleration
        (:func:`lqempc.simulate_closed_loop`, :mod:`lqempc.core.fixed_point`): the
        same eventual state, verified by a closed-loop step, in a fraction of
        the steps where the loop converges slowly along real modes.

    Returns
    -------
    HorizonStudy

    Notes
    -----
    The paper approximates the minimal stabilizing horizon by
    :math:`\max_j N(\hat x_0^j)` over a sample.  For (ii) and (iii) the
    eventual deviation :math:`|\hat x_{N_{cl}} - \bar x|` is recorded per
    :math:`(N, \hat x_0)`; :meth:`HorizonStudy.minimal_horizon` gives the
    smallest :math:`N` that keeps it below :math:`\rho` for all sampled
    states, and :meth:`HorizonStudy.fit` fits
    :math:`\rho(N) \approx c\, e^{-aN}` (the paper's bound is
    :math:`7.6\cdot 10^{-2} e^{-0.29 N}`).  For (i) a closed loop fails when
    its first OCP is infeasible (:math:`x_N = \bar x` unreachable in
    :math:`N` steps).

    Examples
    --------
    Scheme (ii)'s eventual deviation ``ρ(N)`` decays exponentially in ``N``
    (run in this process here; by default a process pool runs the samples):

    >>> import numpy as np
    >>> import lqempc as lq
    >>> X0 = np.array([[0.3, 0.7], [0.6, 0.4]])
    >>> hs = lq.stabilizing_horizon(lq.models.cstr(), "ii", X0, [1, 2, 4], serial=True, quiet=True)
    >>> fit = hs.fit()
    >>> round(fit["c"], 3), round(fit["a"], 2)
    (0.077, 0.3)
    """
    s = as_scheme(scheme)
    Ns = tuple(sorted({check_horizon(n, "each of N_values") for n in N_values}))
    X0 = np.atleast_2d(np.asarray(initial_states, float))
    if X0.shape[1] != prob.nx:
        raise ModelError(f"initial_states must have shape (M, {prob.nx}), got {X0.shape}")
    for x in X0:
        check_state(prob, x, "initial state")
    steps = check_steps(steps)
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    from ..ocp.solver import ocp_options

    opts = ocp_options(options, method)
    if opts.method == "sqp" and opts.storage is None:
        from ..lq.dissipativity import storage_for
        from ..lq.approximation import linearize

        opts = opts.replace(storage=storage_for(linearize(prob, ss), psd=True))  # one SDP, shipped to the workers
    prob_bytes, model_key = model_payload(prob)
    fp = _fingerprint(model_key, s, Ns, X0, steps, fixed_point_tol, opts, ss, accelerate)
    db = StudyStore(store, fp) if store is not None else None
    results = db.done() if db is not None else {}
    resumed = len(results)
    todo = [(N, i) for N in Ns for i in range(len(X0)) if (N, i) not in results]
    payloads = [{"model": prob_bytes, "model_key": model_key, "steady_state": ss, "options": opts,
                 "N": N, "scheme": s.value, "x0": X0[i], "idx": i, "steps": int(steps),
                 "fixed_point_tol": fixed_point_tol, "accelerate": bool(accelerate)} for N, i in todo]
    computed = 0

    def record(r: dict) -> None:
        nonlocal computed
        results[(r["N"], r["idx"])] = r
        if db is not None:
            db.add(r)  # committed at once: an interrupted study loses nothing finished
        computed += 1

    try:
        run_tasks(_run_sample, payloads, record, executor=executor, serial=serial, workers=workers,
                  desc=f"scheme ({s.value})", total=len(Ns) * len(X0), initial=resumed, quiet=quiet)
    finally:
        if db is not None:
            db.close()
    from ..lq.approximation import linearize

    return HorizonStudy(scheme=s, N_values=Ns, initial_states=X0, results=results, steps=int(steps),
                        computed=computed, resumed=resumed, x_bar=ss.x.copy(),
                        x_scale=linearize(prob, ss).scaling.x.copy(),
                        settings={"steps": int(steps), "fixed_point_tol": fixed_point_tol,
                                  "method": opts.method, "accelerate": bool(accelerate)})
