r"""Closed-loop economic performance per scheme: what each closed loop earns against the best achievable.

The paper's outlook: "a formal proof of supremacy in terms of closed-loop performance is currently not
available".  This measures it.

Notes
-----
From :math:`x_0` a closed loop of scheme ``s`` and horizon ``N`` runs ``T`` steps; its transient cost is

.. math:: J_{cl} = \sum_{k<T} \bigl(\ell(x_k, u_k) - \ell(\bar x, \bar u)\bigr).

The benchmark is the best of all input sequences over the same ``T`` steps from :math:`x_0`, with the end
state priced by :math:`\bar\lambda` (the OCP of scheme (iii) with horizon ``T``):

.. math:: J^\star = \min_{u} \sum_{k<T} \bigl(\ell(x_k, u_k) - \ell(\bar x, \bar u)\bigr)
          + \bar\lambda^\top (x_T - \bar x).

The closed loop's own trajectory is a candidate of that problem, so the **regret**

.. math:: J_{cl} + \bar\lambda^\top (x_T^{cl} - \bar x) - J^\star \;\ge\; 0

holds exactly at a global minimum; the terminal term :math:`\bar\lambda^\top(x_T^{cl} - \bar x)` is what the
closed loop's end state is worth (zero where the loop reaches :math:`\bar x`, scheme (ii)'s offset where it
does not).  A negative regret beyond the solvers' tolerance means the benchmark is a local solution, or the
loop found another operating point; the row says so.  A loop stopped at a fixed point before ``T`` steps is
continued at that point (its remaining steps repeat it, to the fixed-point tolerance).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..core.results import Result
from ..exceptions import ModelError
from ..model.problem import EconomicOCP, Scheme, as_scheme, check_horizon
from ..steady.sop import SteadyState, default_steady_state

__all__ = ["PerformanceRow", "ClosedLoopPerformance", "closed_loop_performance"]

#: a regret below ``-REGRET_TOL · (1 + |J⋆|)`` is not the solvers' tolerance
REGRET_TOL = 1e-6


@dataclass(frozen=True)
class PerformanceRow(Result):
    """One closed loop against its benchmark (module Notes).

    Examples
    --------
    >>> import lqempc as lq
    >>> perf = lq.closed_loop_performance(lq.models.cstr(), [[0.6, 0.4]], [3], schemes=("iii",), T=40,
    ...                                   serial=True)
    >>> r = perf.rows[0]
    >>> r.scheme, r.N, r.status, bool(0 <= r.regret < 1e-2)
    ('iii', 3, 'ok', True)
    """

    scheme: str
    N: int
    x0: tuple
    T: int
    closed_loop_cost: float
    terminal_term: float
    benchmark_cost: float
    regret: float
    status: str
    note: str = ""


@dataclass(frozen=True, eq=False)
class ClosedLoopPerformance(Result):
    """Closed-loop economic performance of the schemes over horizons and initial states.

    Attributes
    ----------
    rows : tuple of PerformanceRow
    T : int
        Closed-loop length.
    benchmark : str
        What the benchmark is.
    stage_cost : float
        ``ℓ(x̄, ū)``.

    Examples
    --------
    >>> import lqempc as lq
    >>> perf = lq.closed_loop_performance(lq.models.cstr(), [[0.6, 0.4]], [2, 5], schemes=("ii",), T=60,
    ...                                   serial=True)
    >>> s = perf.summary()
    >>> bool(s[("ii", 5)]["worst"] < s[("ii", 2)]["worst"])      # (ii)'s regret falls with N
    True
    """

    rows: tuple
    T: int
    benchmark: str
    stage_cost: float
    solves: dict = field(default_factory=dict)

    def _extra_dict(self) -> dict:
        return {"summary": [{"scheme": s, "N": N, **v} for (s, N), v in sorted(self.summary().items())]}

    def summary(self) -> dict:
        """``{(scheme, N): {"mean", "worst", "count", "of"}}``: the regret over the initial states (rows with
        a regret)."""
        out = {}
        for r in self.rows:
            d = out.setdefault((r.scheme, r.N), {"regrets": [], "of": 0})
            d["of"] += 1
            if np.isfinite(r.regret):
                d["regrets"].append(r.regret)
        return {k: {"mean": float(np.mean(v["regrets"])) if v["regrets"] else float("nan"),
                    "worst": float(np.max(v["regrets"])) if v["regrets"] else float("nan"),
                    "count": len(v["regrets"]), "of": v["of"]} for k, v in out.items()}


def _benchmark(prob: EconomicOCP, ss: SteadyState, x0: np.ndarray, T: int, ell_bar: float) -> tuple:
    """``(J⋆, status)``: scheme (iii) with horizon ``T`` from ``x0``, its cost recomputed from its trajectory."""
    from ..loops.closed_loop import stage_cost_sum
    from ..ocp.solver import solve_ocp

    sol = solve_ocp(prob, x0, T, "iii", steady_state=ss)
    if not sol.success:
        return float("nan"), str(sol.status)
    J = stage_cost_sum(prob, sol.x, sol.u) - T * ell_bar + float(ss.lam @ (sol.x[-1] - ss.x))
    return J, "solved"


def closed_loop_performance(prob: EconomicOCP, X0, Ns: Sequence[int], *, schemes=("i", "ii", "iii"),
                            steady_state: Optional[SteadyState] = None, T: Optional[int] = None,
                            benchmark: Optional[str] = None, executor=None, store: Optional[str] = None,
                            serial: bool = False, quiet: bool = True) -> ClosedLoopPerformance:
    """The closed loops' transient economic cost per scheme and horizon, against the best achievable.

    Parameters
    ----------
    prob : EconomicOCP
    X0 : array_like, shape (M, nx)
        Initial states.
    Ns : sequence of int
        Horizons.
    schemes : sequence of str
    steady_state : SteadyState, optional
    T : int, optional
        Closed-loop length; default the length the study picks from the slowest LQ mode
        (:func:`lqempc.loops.closed_loop.closed_loop_steps`, ρ = 1e-8, at least 100 steps).
    benchmark : {"iii"}, optional
        The benchmark (module Notes); the only one, named in the result.
    executor, store, serial, quiet
        As :func:`lqempc.stabilizing_horizon`: the closed loops run there (one SQLite store per scheme,
        ``perf.sqlite`` → ``perf_i.sqlite``, …), resumable.

    Returns
    -------
    ClosedLoopPerformance

    Examples
    --------
    >>> import lqempc as lq
    >>> from lqempc.outlook.performance import closed_loop_performance
    >>> perf = closed_loop_performance(lq.models.cstr(), [[0.6, 0.4]], [2], schemes=("ii", "iii"), T=60,
    ...                                serial=True)
    >>> s = perf.summary()
    >>> bool(s[("iii", 2)]["worst"] < s[("ii", 2)]["worst"]), bool(min(r.regret for r in perf.rows) > -1e-6)
    (True, True)
    """
    from ..lq.approximation import linearize
    from ..loops.closed_loop import closed_loop_steps
    from ..loops.sweep import stabilizing_horizon

    if benchmark not in (None, "iii"):
        raise ModelError(f"benchmark must be 'iii' (the OCP of horizon T with λ̄ᵀx_T), got {benchmark!r}")
    ss = steady_state if steady_state is not None else default_steady_state(prob)
    X0 = np.atleast_2d(np.asarray(X0, float))
    if X0.shape[1] != prob.nx:
        raise ModelError(f"X0 must have {prob.nx} columns, got shape {X0.shape}")
    Ns = [check_horizon(N) for N in Ns]
    if T is None:
        T = closed_loop_steps(linearize(prob, ss), 1e-8, 100)[0]
    T = check_horizon(T)
    ell_bar = float(prob.ell(ss.x, ss.u))
    bench = [_benchmark(prob, ss, x0, T, ell_bar) for x0 in X0]
    rows = []
    for sch in schemes:
        s = as_scheme(sch)
        hs = stabilizing_horizon(prob, s, X0, Ns, steady_state=ss, executor=executor, serial=serial, quiet=quiet,
                                 steps=T, store=_store(store, s), accelerate=False)
        for (N, idx), r in sorted(hs.results.items()):
            rows.append(_row(prob, ss, s, N, X0[idx], T, r, bench[idx], ell_bar))
    return ClosedLoopPerformance(rows=tuple(rows), T=T, stage_cost=ell_bar,
                                 benchmark=f"the OCP of scheme (iii) with horizon T = {T} from each x0: the best "
                                           "input sequence over the same T steps, its end state priced by λ̄",
                                 solves={"closed_loops": len(rows), "benchmarks": len(bench)})


def _store(store, s: Scheme):
    """One SQLite store per scheme: ``perf.sqlite`` → ``perf_i.sqlite``, ``perf_ii.sqlite``, …"""
    if not store:
        return None
    p = str(store)
    stem, ext = (p[:-7], ".sqlite") if p.endswith(".sqlite") else (p, ".sqlite")
    return f"{stem}_{s.value}{ext}"


def _row(prob, ss, s: Scheme, N: int, x0, T: int, r: dict, bench: tuple, ell_bar: float) -> PerformanceRow:
    J_star, bstat = bench
    base = dict(scheme=s.value, N=int(N), x0=tuple(map(float, x0)), T=T, benchmark_cost=J_star)
    total = r.get("stage_cost_sum", float("nan"))
    if not r.get("success") or not np.isfinite(total):
        why = r.get("status", "") if not r.get("success") else "no stage costs recorded (a store of an earlier run)"
        return PerformanceRow(**base, closed_loop_cost=float("nan"), terminal_term=float("nan"),
                              regret=float("nan"), status="closed loop failed" if not r.get("success") else
                              "not computed", note=why)
    steps = int(r["steps"])
    x_end = np.asarray(r["x_final"], float)
    if steps < T:  # stopped at a fixed point: the remaining steps repeat it
        total += (T - steps) * float(prob.ell(x_end, np.asarray(r["u_final"], float)))
    J = total - T * ell_bar
    term = float(ss.lam @ (x_end - ss.x))
    if not np.isfinite(J_star):
        return PerformanceRow(**base, closed_loop_cost=J, terminal_term=term, regret=float("nan"),
                              status="benchmark failed", note=bstat)
    regret = J + term - J_star
    note = ""
    if regret < -REGRET_TOL * (1 + abs(J_star)):
        note = ("the closed loop beats the benchmark: the benchmark's NLP stopped at a local solution, or the "
                "loop found another operating point")
    return PerformanceRow(**base, closed_loop_cost=J, terminal_term=term, regret=float(regret),
                          status="ok" if not note else "benchmark not global", note=note)
