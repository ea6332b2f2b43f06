"""Benchmarks of lqempc (a script, not a test).

    python analysis/bench.py [--section lq|closed-loop|sweep|all] [--repeats K]

Every ratio is measured side by side in one run; medians over ``--repeats``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import lqempc as lq
from lqempc.qp import LQOCPSolver


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def bench_lq(repeats: int) -> None:
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    storage = lq.quadratic_storage(lqa)
    x0 = np.array([0.3, 0.6])
    print("LQ-OCP (scheme iii) against one nonlinear solve, reactor, x0 = [0.3, 0.6]")
    print(f"{'N':>4} {'solver':>9} {'setup [ms]':>11} {'re-solve [ms]':>14} {'Ipopt NLP [ms]':>15} {'NLP/re-solve':>13}")
    for N in (10, 20, 50, 100):
        nl = lq.OCPSolver(prob, N, "iii", ss)
        t_nl = _median_time(lambda: nl.solve(x0), repeats)
        for solver in ("osqp", "clarabel"):
            t_setup = _median_time(lambda: LQOCPSolver(lqa, N, "iii", solver, storage=storage), max(3, repeats // 3))
            s = LQOCPSolver(lqa, N, "iii", solver, storage=storage)
            xs = [x0 + 0.01 * np.array([np.cos(i), np.sin(i)]) for i in range(repeats)]
            it = iter(xs * 2)
            t_solve = _median_time(lambda: s.solve(next(it)), repeats)
            print(f"{N:>4} {solver:>9} {1e3 * t_setup:>11.2f} {1e3 * t_solve:>14.3f} {1e3 * t_nl:>15.2f} {t_nl / t_solve:>13.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--section", default="all", choices=["lq", "closed-loop", "sweep", "all"])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    if args.section in ("lq", "all"):
        bench_lq(args.repeats)


if __name__ == "__main__":
    main()
