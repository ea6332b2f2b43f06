"""Benchmarks of lqempc (a script, not a test).

    python analysis/bench.py [--section ocp|lq|closed-loop|sweep|models|reproduce|scale|plants|chain200|peers|warm|all]
                             [--repeats K]
                             [--rows TEXT]   (peers: only the rows whose label contains TEXT)
                             [--docs]        (also write each section to docs/performance/SECTION.md)

Every ratio is measured side by side in one run; medians over ``--repeats``. With ``--docs`` each section's
output, headed by its docstring, the command, the date and the machine, becomes a file of the docs'
Performance page (never edited by hand).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import pathlib
import statistics
import sys
import time

import numpy as np

import lqempc as lq
from lqempc.core.machine import stamp
from lqempc.lq.qp.solver import LQOCPSolver

PERFORMANCE = pathlib.Path(__file__).resolve().parent.parent / "docs" / "performance"


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def bench_lq(repeats: int) -> None:
    """LQ-OCP re-solves (``LQOCPSolver`` with OSQP, Clarabel, the Riccati affine law, and "auto") against one
    warm-started Ipopt step."""
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    lqa = lq.linearize(prob, ss)
    storage = lq.quadratic_storage(lqa)
    x0 = np.array([0.3, 0.6])
    xs = [x0 + 0.01 * np.array([np.cos(i), np.sin(i)]) for i in range(max(repeats, 2))]
    print("LQ-OCP (scheme iii) re-solves against one warm-started nonlinear step, reactor, x0 ≈ [0.3, 0.6]")
    print(f"{'N':>4} {'solver':>9} {'setup [ms]':>11} {'re-solve [ms]':>14} {'warm Ipopt [ms]':>16} "
          f"{'Ipopt/QP':>9} {'lqempc NL [ms]':>15} {'NL/QP':>7}")
    for N in (10, 20, 50, 100):
        t_nl, t_sq = (_warm_step_time(lq.OCPSolver(prob, N, "iii", steady_state=ss, method=m), xs)
                      for m in ("ipopt", "sqp"))
        for solver in ("osqp", "clarabel", "riccati", "auto"):
            make = lambda: LQOCPSolver(lqa, N, "iii", method=solver, storage=storage)
            t_setup = _median_time(make, max(3, repeats // 3))
            s = make()
            it = iter(xs * 3)
            t_solve = _median_time(lambda: s.solve(next(it)), repeats)
            print(f"{N:>4} {solver:>9} {1e3 * t_setup:>11.2f} {1e3 * t_solve:>14.3f} {1e3 * t_nl:>16.3f} "
                  f"{t_nl / t_solve:>9.1f} {1e3 * t_sq:>15.3f} {t_sq / t_solve:>7.1f}", flush=True)


def _warm_step_time(solver, xs) -> float:
    """Median time of solves from neighbouring states, each warm-started from the previous solution."""
    sol = solver.solve(xs[0])
    ts = []
    for x in xs[1:] + xs[:1]:
        t0 = time.perf_counter()
        sol = solver.solve(x, warm_start=sol)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def bench_ocp(repeats: int) -> None:
    """SOP values, Euler–Lagrange residuals and nonlinear OCP solve times (median)."""
    from lqempc.lq.euler_lagrange import euler_lagrange_residuals, max_residual

    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    print(f"SOP: x̄ = {ss.x.tolist()}, ū = {ss.u.tolist()}, λ̄ = {ss.lam.tolist()}, cost {ss.cost:.12g}")
    print(f"     |x̄ - [0.5, 0.5]| = {np.abs(ss.x - 0.5).max():.1e}, |λ̄ - [-100, -200]| = "
          f"{np.abs(ss.lam - [-100, -200]).max():.1e}; {ss.message}")
    print(f"\n{'N':>4} {'scheme':>6} {'method':>6} {'x0':>12} {'KKT residual':>13} {'rel.':>9} {'median [ms]':>12}")
    for N in (10, 50):
        for scheme, x0 in (("i", [0.3, 0.7]), ("ii", [0.2, 0.8]), ("iii", [0.2, 0.8])):
            for method in ("ipopt", "sqp"):
                solver = lq.OCPSolver(prob, N, scheme, steady_state=ss, method=method)
                sol = solver.solve(x0)
                res = euler_lagrange_residuals(prob, sol, scheme, x0, x_bar=ss.x, lam_bar=ss.lam)
                r = max_residual(res)
                rel = r / (1 + max(np.abs(sol.lam).max(), np.abs(sol.mu).max()))
                t = _median_time(lambda: solver.solve(x0), repeats)
                print(f"{N:>4} {scheme:>6} {method:>6} {str(x0):>12} {r:>13.2e} {rel:>9.1e} {1e3 * t:>12.2f}")


def bench_closed_loop(repeats: int) -> None:
    """Closed-loop step time: default method (Newton–Riccati, then rotated SQP) against plain Ipopt with default options."""

    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    x0 = np.array([0.2, 0.8])
    steps = 40
    print(f"\nClosed loop, reactor, scheme (iii), x0 = {x0.tolist()}, {steps} steps, median step time")
    print(f"{'N':>4} {'method':>32} {'step [ms]':>10} {'speed-up':>9} {'max |Δu| vs plain':>19}")
    for N in (20, 80):
        plain = lq.OCPSolver(prob, N, "iii", steady_state=ss, method="ipopt",
                             ipopt_options={"tol": 1e-8, "bound_relax_factor": 1e-8, "mu_strategy": "monotone"})
        # "plain Ipopt with default options": lqempc's tighter defaults undone, primal warm start only
        runs = {}
        for name, solver, warm in (("plain Ipopt (defaults)", plain, "primal"),
                                   ("lqempc ipopt (tight, warm)", lq.OCPSolver(prob, N, "iii", steady_state=ss, method="ipopt"), "full"),
                                   ("lqempc default (Newton–Riccati)", lq.OCPSolver(prob, N, "iii", steady_state=ss), "full"),
                                   ("lqempc rotated SQP", lq.OCPSolver(prob, N, "iii", steady_state=ss, newton=False), "full")):
            best = None
            for _ in range(max(1, repeats // 5)):
                x, guess, us, ts = x0.copy(), None, [], []
                for i in range(steps):
                    sol = solver.solve(x, warm_start=guess)
                    ts.append(sol.solve_time)
                    us.append(sol.u[0, 0])
                    sh = lq.shift_solution(sol)
                    guess = sh if warm == "full" else solver.layout.pack(sh.x, sh.u, sh.u_terminal)
                    x = np.asarray(prob.f(x, sol.u[0]), float).ravel()
                t = statistics.median(ts)
                best = t if best is None else min(best, t)
            runs[name] = (best, np.array(us))
        t0, u0 = runs["plain Ipopt (defaults)"]
        for name, (t, u) in runs.items():
            print(f"{N:>4} {name:>32} {1e3 * t:>10.3f} {t0 / t:>9.1f} {np.abs(u - u0).max():>19.2e}")


def bench_sweep(repeats: int) -> None:
    """Sweep throughput (closed-loop OCP solves per second) with 1 and 2 worker processes."""
    from concurrent.futures import ProcessPoolExecutor

    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)
    X0 = lq.sobol_states(prob, 8, seed=0)
    Ns = tuple(range(1, 9))
    print(f"\nSweep, reactor, scheme (ii), {len(X0)} states x {len(Ns)} horizons, closed loops to a fixed point")
    print(f"{'workers':>8} {'wall [s]':>9} {'OCP solves':>11} {'solves/s':>9}")
    for w in (1, 2):
        with ProcessPoolExecutor(w) as ex:
            ex.submit(int, 0).result()  # start the workers before timing
            t0 = time.perf_counter()
            hs = lq.stabilizing_horizon(prob, "ii", X0, Ns, steady_state=ss, executor=ex, quiet=True)
            dt = time.perf_counter() - t0
        n = sum(r["solves"] for r in hs.results.values())
        print(f"{w:>8} {dt:>9.2f} {n:>11d} {n / dt:>9.0f}")


def _vdv_integrator_model():
    """The van de Vusse reactor with a CasADi integrator object as dynamics (same RK4, same steps)."""
    import casadi as ca

    ref = lq.models.van_de_vusse()
    c = ref.continuous
    x, u = ca.MX.sym("x", 4), ca.MX.sym("u", 2)
    F = ca.integrator("vdv", "rk", {"x": x, "p": u, "ode": c["ode"](x, u)}, 0, c["h"],
                      {"number_of_finite_elements": c["steps"], "simplify": True})
    return lq.EconomicOCP(F, ref.stage_cost, 4, 2, x_bounds=ref.x_bounds, u_bounds=ref.u_bounds,
                          name="van-de-vusse (integrator)", x_names=ref.x_names, u_names=ref.u_names)


def bench_models(repeats: int) -> None:
    """Each pipeline stage on the van de Vusse reactor: (a) from_ode, (b) a CasADi integrator
    object, (c) the first and (d) a second plain call on the same model (cache)."""
    from lqempc.core.cache import clear_cache

    stages = {
        "steady state": lambda p: lq.solve_steady_state(p),
        "linearize": lambda p: lq.linearize(p, lq.solve_steady_state(p)),
        "check_assumptions": lambda p: lq.check_assumptions(p, N=10, compare=False),
        "solve_ocp N=20": lambda p: lq.solve_ocp(p, X0_VDV, 20, "iii"),
        "closed loop 30 steps": lambda p: lq.simulate_closed_loop(p, X0_VDV, 20, "iii", 30),
        "compare_lq_nl (iii)": lambda p: lq.compare_lq_nl(p, 10, "iii"),
    }
    lq.check_assumptions(lq.models.van_de_vusse(), N=5, compare=False)  # warm-up: imports, first solves
    print("van de Vusse reactor (4 states, 2 inputs, RK4 with 2 steps per 20 s): seconds per stage")
    print(f"{'stage':<22} {'(a) from_ode':>13} {'(b) integrator':>15} {'(b)/(a)':>8} "
          f"{'(c) 1st call':>13} {'(d) 2nd call':>13} {'(d)/(c)':>8}")
    for name, fn in stages.items():
        clear_cache()
        a = lq.models.van_de_vusse()
        t0 = time.perf_counter(); fn(a); ta = time.perf_counter() - t0
        clear_cache()
        b = _vdv_integrator_model()
        t0 = time.perf_counter(); fn(b); tb = time.perf_counter() - t0
        clear_cache()
        c = lq.models.van_de_vusse()
        t0 = time.perf_counter(); fn(c); tc = time.perf_counter() - t0
        t0 = time.perf_counter(); fn(c); td = time.perf_counter() - t0
        print(f"{name:<22} {ta:>13.3f} {tb:>15.3f} {tb / ta:>8.2f} {tc:>13.3f} {td:>13.3f} {td / tc:>8.2f}")


#: initial state of the model benchmarks: off the optimum, inside the box
X0_VDV = np.array([2.5, 1.0, 112.0, 110.0])


def bench_reproduce(repeats: int) -> None:
    """Wall and CPU time of the command-line studies, each in a fresh process (what a user waits for)."""
    import os
    import pathlib
    import resource
    import subprocess
    import sys
    import tempfile

    models = pathlib.Path(__file__).resolve().parent.parent / "tests" / "data" / "hostile_models.py"
    runs = [("reproduce", ["reproduce"]), ("reproduce --quick", ["reproduce", "--quick"]),
            ("analyze 3-state tank", ["analyze", f"{models}:tank3"]),
            ("analyze 3-state tank --quick", ["analyze", f"{models}:tank3", "--quick"])]
    print(f"command-line studies on {os.cpu_count()} cores (fresh process each; wall and CPU seconds)")
    print(f"{'command':<30} {'wall [s]':>9} {'CPU [s]':>8} {'rc':>3}")
    for name, args in runs:
        with tempfile.TemporaryDirectory() as d:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            # run from the temporary folder: "-m" puts the working directory first on sys.path, and a
            # checkout's lqempc there would shadow the one on PYTHONPATH (a previous release side by side)
            r = subprocess.run([sys.executable, "-m", "lqempc.cli", *args, "--out", d, "--quiet"],
                               capture_output=True, text=True, cwd=d)
            wall = time.perf_counter() - t0
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        print(f"{name:<30} {wall:>9.1f} {cpu:>8.1f} {r.returncode:>3}")


def _exponent(ns, ts) -> float:
    """Fitted growth exponent of ``ts`` against ``ns`` (log-log least squares)."""
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = ts > 0
    return float(np.polyfit(np.log(ns[ok]), np.log(ts[ok]), 1)[0]) if ok.sum() >= 2 else float("nan")


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def bench_scale(repeats: int) -> None:
    """The reactor chain (``models.cstr_chain``): how costs grow with nx and N, beside plain CasADi/Ipopt."""
    from lqempc.lq.dissipativity import quadratic_storage
    from lqempc.lq.qp.solver import lq_feedback

    print("\nStorage certificate (margin of local strict dissipativity), reactor chain, one input")
    print(f"{'nx':>4} {'Riccati [s]':>12} {'SDP [s]':>9} {'margin (Riccati)':>17} {'margin (SDP)':>13}")
    ns, tr = [], []
    for n_t in (1, 4, 16, 32):
        prob = lq.models.cstr_chain(n_t)
        ss = lq.solve_steady_state(prob, n_starts=2)
        lqa = lq.linearize(prob, ss)
        r, t_r = _timed(lambda: quadratic_storage(lqa, psd=False, method="riccati"))
        if 2 * n_t <= 32:
            d, t_d = _timed(lambda: quadratic_storage(lqa, psd=False, method="sdp"))
            sdp = f"{t_d:>9.2f} {'':>17} {d.margin:>13.4g}"
        else:
            sdp = f"{'skipped':>9} {'':>17} {'':>13}"
        ns.append(2 * n_t); tr.append(t_r)
        print(f"{2 * n_t:>4} {t_r:>12.3f} " + sdp.replace(f"{'':>17}", f"{r.margin:>17.4g}"))
    print("  (beyond 64 states the chain's steady state is degenerate: x_A of the last tanks is below 1e-20,")
    print("   on its bound, and Ipopt's λ̄ grows to 1e6 (128) and 1e13 (256); the larger sizes use random models)")
    print(f"{'nx':>4} {'Riccati [s]':>12} {'margin':>9}   random stable A, nu = 4, W = GGᵀ/n - 0.05 I")
    rng = np.random.default_rng(0)
    for nx in (64, 128, 256):
        lqa = _random_lqa(rng, nx, 4)
        r, t_r = _timed(lambda: quadratic_storage(lqa, psd=False, method="riccati"))
        ns.append(nx); tr.append(t_r)
        print(f"{nx:>4} {t_r:>12.3f} {r.margin:>9.4g}")
    print(f"growth exponent of the Riccati certificate over nx: {_exponent(ns, tr):.2f}")

    print("\nOCP build (N = 20 and nx = 8 over N) against a plain nlpsol build of the same OCP;")
    print("'+ solve' adds the first solve from 0.9 x̄ + 0.05 (cold), where lazily built parts are built")
    print(f"{'nx':>4} {'N':>4} {'scheme':>6} {'OCPSolver [s]':>14} {'+ solve [s]':>12} {'plain nlpsol [s]':>17} "
          f"{'+ solve [s]':>12} {'ratio':>6} {'ratio + solve':>14}")
    for n_t, N, scheme in ((1, 20, "iii"), (4, 20, "iii"), (16, 20, "iii"), (32, 20, "iii"), (4, 100, "iii"),
                           (4, 400, "iii"), (4, 20, "i"), (32, 20, "i")):
        prob = lq.models.cstr_chain(n_t)
        ss = lq.solve_steady_state(prob, n_starts=2)
        lqa = lq.linearize(prob, ss)
        st = lq.storage_for(lqa)  # the storage is not part of the build here
        x0 = 0.9 * ss.x + 0.05
        S, t_l = _timed(lambda: lq.OCPSolver(prob, N, scheme, steady_state=ss, storage=st))
        _, t_ls = _timed(lambda: S.solve(x0))
        (T, lbx, ubx), t_p = _timed(lambda: _plain_ocp(prob, N, ss, scheme))
        guess = np.concatenate([np.tile(ss.x, N + 1), np.tile(ss.u, N)])
        _, t_ps = _timed(lambda: T(x0=guess, p=x0, lbx=lbx, ubx=ubx, lbg=0, ubg=0))
        print(f"{2 * n_t:>4} {N:>4} {scheme:>6} {t_l:>14.3f} {t_ls:>12.3f} {t_p:>17.3f} {t_ps:>12.3f} "
              f"{t_l / t_p:>6.2f} {(t_l + t_ls) / (t_p + t_ps):>14.2f}")

    bench_scale_closed_loop(repeats)

    print("\nLQ feedback (Riccati) and LQ-QP set-up over N, nx = 8")
    print(f"{'N':>5} {'lq_feedback [ms]':>17} {'LQOCPSolver set-up [ms]':>24}")
    prob = lq.models.cstr_chain(4)
    ss = lq.solve_steady_state(prob, n_starts=2)
    lqa = lq.linearize(prob, ss)
    Ns, tf, tq = (10, 50, 100, 200, 400), [], []
    for N in Ns:
        _, a = _timed(lambda: lq_feedback(lqa, N, "iii"))
        _, b = _timed(lambda: LQOCPSolver(lqa, N, "iii", method="osqp"))
        tf.append(a); tq.append(b)
        print(f"{N:>5} {1e3 * a:>17.2f} {1e3 * b:>24.2f}")
    print(f"growth exponents over N: lq_feedback {_exponent(Ns, tf):.2f}, set-up {_exponent(Ns, tq):.2f}")

    print("\ncompare_lq_nl (scheme iii) and check_assumptions (every scheme) over N, nx = 8")
    print(f"{'N':>5} {'compare_lq_nl [s]':>18} {'check_assumptions [s]':>22}")
    Ns, tc, ta = (10, 50, 200, 400), [], []
    for N in Ns:
        lq.clear_cache()
        _, t = _timed(lambda: lq.compare_lq_nl(prob, N, "iii", steady_state=ss))
        lq.clear_cache()
        _, t2 = _timed(lambda: lq.check_assumptions(prob, N=N, steady_state=ss))
        tc.append(t); ta.append(t2)
        print(f"{N:>5} {t:>18.2f} {t2:>22.2f}")
    print(f"growth exponents over N: compare_lq_nl {_exponent(Ns, tc):.2f}, check_assumptions {_exponent(Ns, ta):.2f}")


def _random_lqa(rng, nx: int, nu: int):
    """A well-scaled random LQ approximation: stable A, W with a negative eigenvalue."""
    from lqempc.lq import LQApproximation

    A = rng.normal(size=(nx, nx))
    A *= 0.9 / np.abs(np.linalg.eigvals(A)).max()
    B = rng.normal(size=(nx, nu))
    G = rng.normal(size=(nx + nu, nx + nu))
    W = G @ G.T / (nx + nu) - 0.05 * np.eye(nx + nu)
    z = np.zeros
    return LQApproximation(A=A, B=B, C=z((0, nx)), D=z((0, nu)), Q=W[:nx, :nx], S=W[:nx, nx:], R=W[nx:, nx:],
                           q=z(nx), r=z(nu), g_bar=z(0), x_bar=z(nx), u_bar=z(nu), lam_bar=z(nx), mu_bar=z(0))


def _plain_ocp(prob, N, ss, scheme: str = "iii"):
    """The OCP as a user would write it for plain CasADi/Ipopt: SX, multiple shooting.

    Scheme (iii), or (i) with ``x_N = x̄``.
    """
    import casadi as ca

    xhat = ca.SX.sym("xhat", prob.nx)
    nlp = _plain_nlp(prob, N, ss, scheme)
    X0 = nlp["x"][:prob.nx]
    nlp.update(p=xhat, g=ca.vertcat(X0 - xhat, nlp["g"]))
    S = ca.nlpsol("plain", "ipopt", nlp, {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False})
    lbx = np.concatenate([np.tile(prob.x_lb, N + 1), np.tile(prob.u_lb, N)])
    ubx = np.concatenate([np.tile(prob.x_ub, N + 1), np.tile(prob.u_ub, N)])
    lbx[:prob.nx], ubx[:prob.nx] = -np.inf, np.inf
    return S, lbx, ubx


def bench_scale_closed_loop(repeats: int) -> None:
    """Closed-loop step, prebuilt solvers: lqempc's default against plain warm-started Ipopt."""
    steps = 50
    print(f"\nClosed loop, reactor chain, scheme (iii), {steps} steps, median step time, prebuilt solvers")
    print(f"{'nx':>4} {'N':>4} {'plain Ipopt [ms]':>17} {'lqempc [ms]':>12} {'speed-up':>9} {'max |Δu|':>9}")
    for n_t in (1, 4, 16, 32):
        prob = lq.models.cstr_chain(n_t)
        ss = lq.solve_steady_state(prob, n_starts=2)
        x0 = 0.9 * ss.x + 0.05
        for N in (20, 100):
            S, lbx, ubx = _plain_ocp(prob, N, ss)
            nx, nu = prob.nx, prob.nu
            x, w, tp, up = x0.copy(), None, [], []
            for _ in range(steps):
                guess = w if w is not None else np.concatenate([np.tile(ss.x, N + 1), np.tile(ss.u, N)])
                t0 = time.perf_counter()
                r = S(x0=guess, p=x, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
                tp.append(time.perf_counter() - t0)
                z = np.asarray(r["x"]).ravel()
                X, U = z[:(N + 1) * nx].reshape(N + 1, nx), z[(N + 1) * nx:].reshape(N, nu)
                up.append(U[0].copy())
                w = np.concatenate([X[1:].ravel(), X[-1], U[1:].ravel(), U[-1]])  # shifted primal guess
                x = np.asarray(prob.f(x, U[0]), float).ravel()
            solver = lq.OCPSolver(prob, N, "iii", steady_state=ss)
            x, guess, tl, ul = x0.copy(), None, [], []
            for _ in range(steps):
                sol = solver.solve(x, warm_start=guess)
                tl.append(sol.solve_time)
                ul.append(sol.u[0].copy())
                guess = lq.shift_solution(sol)
                x = np.asarray(prob.f(x, sol.u[0]), float).ravel()
            a, b = statistics.median(tp), statistics.median(tl)
            du = np.abs(np.array(up) - np.array(ul)).max()
            print(f"{nx:>4} {N:>4} {1e3 * a:>17.2f} {1e3 * b:>12.2f} {a / b:>9.1f} {du:>9.1e}")


def _plain_nlp(prob, N, ss, scheme: str = "iii") -> dict:
    """The OCP of scheme (iii) or (i) written as a plain CasADi NLP (multiple shooting)."""
    import casadi as ca

    X = [ca.SX.sym(f"x{k}", prob.nx) for k in range(N + 1)]
    U = [ca.SX.sym(f"u{k}", prob.nu) for k in range(N)]
    J = sum(prob.ell(X[k], U[k]) for k in range(N))
    if scheme == "iii":
        J += ca.dot(ss.lam, X[N])
    g = [X[k + 1] - prob.f(X[k], U[k]) for k in range(N)]
    if scheme == "i":
        g.append(X[N] - ss.x)
    return {"x": ca.vertcat(*X, *U), "f": J, "g": ca.vertcat(*g)}


class _StagewisePeer:
    """Scheme (iii) as a user would write it for a structure-exploiting solver: SX, stage-wise order
    (x_0, u_0, x_1, …, x_N), gap-closing constraints x_{k+1} - f(x_k, u_k) after each stage, path
    constraints h after them, x_0 fixed by its bounds.  The same NLP for Ipopt and for FATROP.  Written here,
    not taken from ``lqempc.ocp.fatrop.stagewise_nlp``, so that the peers share no code with what they measure."""

    def __init__(self, prob, N, ss, solver: str):
        import casadi as ca

        nx, nu, nh = prob.nx, prob.nu, prob.nh
        X = [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)]
        U = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
        w, g, eq, J = [], [], [], 0
        for k in range(N):
            w += [X[k], U[k]]
            g.append(X[k + 1] - prob.f(X[k], U[k]))
            eq += [True] * nx
            if nh:
                g.append(prob.h(X[k], U[k]))
                eq += [False] * nh
            J += prob.ell(X[k], U[k])
        w.append(X[N])
        J += ca.dot(ss.lam, X[N])
        nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g)}
        if solver == "fatrop":
            opts = {"structure_detection": "auto", "equality": eq, "expand": True, "print_time": False,
                    "fatrop": {"print_level": 0}}
        else:
            opts = {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False}
        self.S = ca.nlpsol(f"peer_{solver}", solver, nlp, opts)
        self.lbg, self.ubg = np.where(np.array(eq), 0.0, -np.inf), np.zeros(len(eq))
        _stagewise_bounds(self, prob, N, ss)

    def step(self, x):
        """One warm-started solve from x (the guess: the last solution shifted one stage)."""
        return _shifted_solve(self, x, self.lbg, self.ubg)[:4]


def _peer_rows():
    return [("reactor (paper)", lq.models.cstr, None),
            ("reactor chain nx=8", lambda: lq.models.cstr_chain(4), None),
            ("reactor chain nx=32", lambda: lq.models.cstr_chain(16), None),
            ("reactor chain nx=64", lambda: lq.models.cstr_chain(32), None),
            ("van de Vusse (Q_K <= 0 active)", lq.models.van_de_vusse, None),
            ("evaporator (X2 >= 25 active)", lq.models.evaporator, None),
            ("jacketed CSTR (T <= 420, h active)", lq.models.jacketed_cstr, None)]


def _stagewise_bounds(peer, prob, N: int, ss) -> None:
    """A stage-wise peer's bounds on ``w = (x_0, u_0, ..., x_N)`` and its first guess, the steady state."""
    peer.lbx = np.concatenate([np.concatenate([prob.x_lb, prob.u_lb])] * N + [prob.x_lb])
    peer.ubx = np.concatenate([np.concatenate([prob.x_ub, prob.u_ub])] * N + [prob.x_ub])
    peer.prob, peer.N = prob, N
    peer.w = np.concatenate([np.concatenate([ss.x, ss.u])] * N + [ss.x])


def _shifted_solve(peer, x, lbg, ubg) -> tuple:
    """A stage-wise peer's solve from ``x``, warm-started from its last solution shifted one stage:
    ``(u_0, cost, seconds, success, iterations)``."""
    nx, nu, N = peer.prob.nx, peer.prob.nu, peer.N
    lbx, ubx = peer.lbx.copy(), peer.ubx.copy()
    lbx[:nx] = ubx[:nx] = x
    t0 = time.perf_counter()
    r = peer.S(x0=np.clip(peer.w, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    dt = time.perf_counter() - t0
    z = np.asarray(r["x"]).ravel()
    blk = nx + nu
    # shifted one stage: (x_1, u_1, …, x_{N-1}, u_{N-1}), then (x_N, u_{N-1}) and x_N again
    peer.w = np.concatenate([z[blk:N * blk], z[-nx:], z[(N - 1) * blk + nx:N * blk], z[-nx:]])
    st = peer.S.stats()
    return z[nx:nx + nu].copy(), float(r["f"]), dt, bool(st["success"]), int(st.get("iter_count", 0))


def _lqempc_solver(prob, N, ss, recall: bool):
    """lqempc's solver of scheme (iii), with or without its recall of revisited states (a release before
    ``OCPOptions.recall`` has none: both are then the same)."""
    try:
        options = lq.OCPOptions(recall=4 if recall else 0)
    except TypeError:
        options = lq.OCPOptions()
    return lq.OCPSolver(prob, N, "iii", steady_state=ss, options=options)


def bench_peers(repeats: int, N: int = 20, steps: int = 30, rows: str = "") -> None:
    """Closed-loop steps of scheme (iii) side by side: lqempc, plain Ipopt and FATROP on the same NLP."""
    print(f"\nPeers: scheme (iii), N = {N}, warm-started closed loops of {steps} steps, median step time")
    print(f"{'model':>36} {'lqempc [ms]':>12} {'Ipopt [ms]':>11} {'FATROP [ms]':>12} {'vs Ipopt':>9} "
          f"{'vs FATROP':>10} {'means l/I/F [ms]':>18} {'no recall [ms]':>15} {'max|Δu|/range':>14} "
          f"{'Δcost rel':>10} {'Δclosed loop':>14} {'lqempc paths':>24}")
    for label, make, _ in _peer_rows():
        if rows not in label:
            continue
        prob = make()
        ss = lq.solve_steady_state(prob, n_starts=2)
        sc = lq.linearize(prob, ss).scaling
        x0 = np.clip(ss.x + 0.05 * sc.x * np.where(np.arange(prob.nx) % 2, -1.0, 1.0), prob.x_lb, prob.x_ub)
        runs = {}
        for name in ("ipopt", "fatrop", "lqempc", "no recall"):
            best = None
            for _ in range(max(1, repeats // 5)):
                solver = _StagewisePeer(prob, N, ss, name) if name in ("ipopt", "fatrop") else \
                    _lqempc_solver(prob, N, ss, recall=name == "lqempc")
                x, guess, ts, us, cs, paths, realised = x0.copy(), None, [], [], [], {}, 0.0
                for _ in range(steps):
                    if name in ("lqempc", "no recall"):
                        sol = solver.solve(x, warm_start=guess)
                        u, c, dt, ok = sol.u[0], sol.cost, sol.solve_time, sol.success
                        guess = lq.shift_solution(sol)
                        paths[sol.solver] = paths.get(sol.solver, 0) + 1
                    else:
                        u, c, dt, ok = solver.step(x)
                    ts.append(dt); us.append(u); cs.append(c)
                    realised += float(prob.ell(x, u))
                    x = np.asarray(prob.f(x, u), float).ravel()
                med = statistics.median(ts)
                if best is None or med < best[0]:
                    best = (med, np.array(us), np.array(cs), paths, realised, statistics.mean(ts))
            runs[name] = best
        ti, tf, tl = runs["ipopt"][0], runs["fatrop"][0], runs["lqempc"][0]
        du = float(np.max(np.abs(runs["lqempc"][1] - runs["ipopt"][1]) / sc.u))
        dc = float(np.max(np.abs(runs["lqempc"][2] - runs["ipopt"][2]) / np.maximum(1.0, np.abs(runs["ipopt"][2]))))
        paths = ", ".join(f"{k} {v}" for k, v in runs["lqempc"][3].items())
        # the closed loops' own economic cost over the steps applied: where the OCPs end at different local
        # minima (the evaporator), which closed loop earns more
        dr = (runs["lqempc"][4] - runs["ipopt"][4]) / max(1.0, abs(runs["ipopt"][4]))
        means = "/".join(f"{1e3 * runs[n][5]:.2f}" for n in ("lqempc", "ipopt", "fatrop"))
        print(f"{label:>36} {1e3 * tl:>12.2f} {1e3 * ti:>11.2f} {1e3 * tf:>12.2f} {ti / tl:>9.1f} {tf / tl:>10.2f} "
              f"{means:>18} {1e3 * runs['no recall'][0]:>15.2f} {du:>14.1e} {dc:>10.1e} {dr:>+14.1e} {paths:>24}",
              flush=True)


class _PlantPeer:
    """A large ODE model as a user writes it for plain CasADi: an SX function of the right-hand side, RK4
    composed in MX (one call per stage of every substep), multiple shooting with ``F.map(N)``, stage-wise order
    (x_0, u_0, …, x_N) for FATROP, nothing expanded (expanded, the column's NLP ran out of 24 GB)."""

    def __init__(self, prob, N, ss, solver: str):
        import casadi as ca

        info = prob.continuous
        fc, steps, h = info["fc"], info["steps"], info["h"]
        nx, nu = prob.nx, prob.nu
        x, u = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
        dt, xk, c = h / steps, x, 0
        for _ in range(steps):
            k1, c1 = fc(xk, u)
            k2, c2 = fc(xk + dt / 2 * k1, u)
            k3, c3 = fc(xk + dt / 2 * k2, u)
            k4, c4 = fc(xk + dt * k3, u)
            c = c + dt / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
            xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        F = ca.Function("F", [x, u], [xk, c])
        self.F = F
        w = ca.MX.sym("w", N * (nx + nu) + nx)
        blk = nx + nu
        X = ca.horzcat(*[w[k * blk:k * blk + nx] for k in range(N + 1)])
        U = ca.horzcat(*[w[k * blk + nx:(k + 1) * blk] for k in range(N)])
        Fx, L = F.map(N)(X[:, :N], U)
        g = ca.vec(X[:, 1:] - Fx)
        J = ca.sum2(L) + ca.dot(ss.lam, X[:, N])
        if solver == "fatrop":
            opts = {"structure_detection": "auto", "equality": [True] * (N * nx), "print_time": False,
                    "fatrop": {"print_level": 0}}
        else:
            opts = {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False}
        t0 = time.perf_counter()
        self.S = ca.nlpsol(f"plant_{solver}", solver, {"x": w, "f": J, "g": g}, opts)
        self.build = time.perf_counter() - t0
        _stagewise_bounds(self, prob, N, ss)

    def step(self, x):
        return _shifted_solve(self, x, 0.0, 0.0)


def _plain_sop(prob, guess):
    """The steady-state problem of a large ODE model as a user writes it: MX, RK4 composed, Ipopt defaults."""
    import casadi as ca

    nx = prob.nx
    info = prob.continuous
    fc, steps, h = info["fc"], info["steps"], info["h"]
    z = ca.MX.sym("z", nx + prob.nu)
    xk, c, dt = z[:nx], 0, h / steps
    for _ in range(steps):
        k1, c1 = fc(xk, z[nx:])
        k2, c2 = fc(xk + dt / 2 * k1, z[nx:])
        k3, c3 = fc(xk + dt / 2 * k2, z[nx:])
        k4, c4 = fc(xk + dt * k3, z[nx:])
        c = c + dt / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
        xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    t0 = time.perf_counter()
    S = ca.nlpsol("plain_sop", "ipopt", {"x": z, "f": c, "g": xk - z[:nx]},
                  {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False})
    r = S(x0=guess, lbx=np.concatenate([prob.x_lb, prob.u_lb]), ubx=np.concatenate([prob.x_ub, prob.u_ub]),
          lbg=0, ubg=0)
    return time.perf_counter() - t0, np.asarray(r["x"]).ravel(), float(r["f"])


def _peak_memory_gb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 ** 2


def bench_plants(repeats: int, N: int = 20, steps: int = 8) -> None:
    """Skogestad's column A (82 states, composed evaluation) beside plain CasADi/Ipopt and FATROP, and a chain of
    100 reactors (200 states) beside FATROP: the steps of a real plant's analysis, in one run."""
    import casadi as ca

    from lqempc.models.distillation import nominal_guess

    prob = lq.models.distillation_column()
    guess = nominal_guess(prob)
    print("\nSkogestad's column A: 82 states, 2 inputs, RK4 with 15 substeps a minute, x_D >= 0.99 active;"
          f" N = {N}, scheme (iii)")
    from lqempc.model.evaluation import stages_of

    t0 = time.perf_counter()
    stages_of(prob)
    t_cc = time.perf_counter() - t0
    t_peer, z_peer, c_peer = _plain_sop(prob, guess)
    t0 = time.perf_counter()
    ss = lq.solve_steady_state(prob, initial_guesses=[guess])
    t_sop = time.perf_counter() - t0
    t0 = time.perf_counter()
    ss_auto = lq.solve_steady_state(prob)
    t_auto = time.perf_counter() - t0
    t0 = time.perf_counter()
    lqa = lq.linearize(prob, ss)
    t_lin = time.perf_counter() - t0
    print(f"  compiled right-hand side loaded or built in {t_cc:.2f} s (cached on disk: lqempc.core.compiled)")
    print(f"  steady-state problem: plain Ipopt {t_peer:.2f} s, lqempc {t_sop:.2f} s from the same start "
          f"({t_sop / t_peer:.2f}x), {t_auto:.2f} s with its own starts ({ss_auto.message.split('; ')[1]}); "
          f"|Δu| = {np.abs(ss.u - z_peer[prob.nx:]).max():.1e}, Δcost = {abs(ss.cost - c_peer):.1e}")
    print(f"  linearize: {t_lin:.3f} s ({t_lin / t_peer:.3f}x the plain SOP), W eigenvalues in "
          f"[{np.linalg.eigvalsh(lqa.W).min():.3g}, {np.linalg.eigvalsh(lqa.W).max():.3g}]")
    x0 = ss.x.copy()
    nt = prob.nx // 2
    k = np.arange(nt)
    x0[:nt] = ss.x[:nt] + 0.1 * ss.x[:nt] * (1 - ss.x[:nt]) * np.sin(np.pi * (k + 0.5) / nt)
    x0[nt - 1] = max(x0[nt - 1], prob.x_lb[nt - 1] + 1e-4)
    x0[nt:] = ss.x[nt:] * (1 + 0.04 * np.cos(np.pi * k / 5))
    x0 = np.clip(x0, prob.x_lb, prob.x_ub)
    plain = _PlantPeer(prob, N, ss, "ipopt")
    u_p, c_p, t_p, ok_p, it_p = plain.step(x0)
    t0 = time.perf_counter()
    solver = lq.OCPSolver(prob, N, "iii", steady_state=ss)
    sol = solver.solve(x0)
    t_l = time.perf_counter() - t0
    du = float(np.abs(sol.u[0] - u_p).max() / 10.0)
    print(f"  cold OCP: plain Ipopt {plain.build + t_p:.1f} s (build {plain.build:.1f} s, {it_p} iterations), lqempc "
          f"{t_l:.1f} s ({sol.solver}): {(plain.build + t_p) / t_l:.1f}x; first input |Δu| = {du:.1e} of the range, "
          f"Δcost = {abs(sol.cost - c_p) / max(1.0, abs(c_p)):.1e} (relative)")
    t0 = time.perf_counter()
    lq.check_assumptions(prob, steady_state=ss, N=N)
    t_chk = time.perf_counter() - t0
    print(f"  check_assumptions(N = {N}): {t_chk:.1f} s ({t_chk / (plain.build + t_p):.2f}x one plain cold OCP)")
    runs = {}
    peers = [("lqempc", None)] + [(n, _PlantPeer(prob, N, ss, n)) for n in ("ipopt", "fatrop")
                                  if n == "ipopt" or ca.has_nlpsol("fatrop")]
    for name, peer in peers:
        if peer is None:
            last, u = sol, sol.u[0]
        else:
            u = peer.step(x0)[0]  # its cold solve: the loop below is warm
        x, ts, us = x0.copy(), [], []
        for _ in range(steps):
            x = np.asarray(prob.f(x, u), float).ravel()
            if peer is None:
                last = solver.solve(x, warm_start=lq.shift_solution(last))
                u, dt = last.u[0], last.solve_time
            else:
                u, _, dt, _, _ = peer.step(x)
            ts.append(dt)
            us.append(np.array(u))
        runs[name] = (statistics.median(ts), np.array(us))
    tl = runs["lqempc"][0]
    line = f"  warm closed-loop step (median of {steps}): lqempc {tl:.3f} s"
    for name in ("ipopt", "fatrop"):
        if name in runs:
            d = float(np.abs(runs[name][1] - runs["lqempc"][1]).max() / 10.0)
            line += f", {name} {runs[name][0]:.3f} s ({runs[name][0] / tl:.1f}x, max |Δu| {d:.1e} of the range)"
    print(line)
    print(f"  peak memory of this process so far: {_peak_memory_gb():.2f} GB")
    bench_chain200(repeats, N)


def bench_chain200(repeats: int, N: int = 20, steps: int = 10) -> None:
    """A chain of 100 of the paper's reactors (200 states, expanded), warm closed-loop steps beside FATROP."""
    import casadi as ca

    prob = lq.models.cstr_chain(100)
    ss = lq.solve_steady_state(prob, n_starts=1)
    sc = lq.linearize(prob, ss).scaling
    x0 = np.clip(ss.x + 0.05 * sc.x * np.where(np.arange(prob.nx) % 2, -1.0, 1.0), prob.x_lb, prob.x_ub)
    print(f"\nReactor chain of 100 tanks: 200 states, 1 input; N = {N}, scheme (iii), {steps} warm steps")
    runs = {}
    for name in ("lqempc",) + (("fatrop",) if ca.has_nlpsol("fatrop") else ()) + ("ipopt",):
        solver = _StagewisePeer(prob, N, ss, name) if name != "lqempc" else lq.OCPSolver(prob, N, "iii",
                                                                                            steady_state=ss)
        x, guess, ts, us = x0.copy(), None, [], []
        for i in range(steps + 1):
            if name == "lqempc":
                s_ = solver.solve(x, warm_start=guess)
                guess = lq.shift_solution(s_)
                u, dt = s_.u[0], s_.solve_time
            else:
                u, _, dt, _ = solver.step(x)
            if i:
                ts.append(dt)
            us.append(u)
            x = np.asarray(prob.f(x, u), float).ravel()
        runs[name] = (statistics.median(ts), np.array(us))
    tl = runs["lqempc"][0]
    line = f"  median warm step: lqempc {1e3 * tl:.1f} ms"
    for name in ("fatrop", "ipopt"):
        if name in runs:
            d = float(np.abs(runs[name][1] - runs["lqempc"][1]).max() / sc.u.max())
            line += f", {name} {1e3 * runs[name][0]:.1f} ms ({runs[name][0] / tl:.1f}x, max |Δu| {d:.1e} of the range)"
    print(line)


def bench_warm(repeats: int, steps: int = 40) -> None:
    """Closed-loop warm starts: the shifted previous solution against the previous solution as it is."""
    print(f"\nWarm starts, {steps}-step closed loops (simulate_closed_loop), median step time [ms], best of "
          f"{max(1, repeats // 5)}")
    print(f"{'model':>24} {'scheme':>6} {'N':>3} {'shift':>8} {'previous':>9} {'ratio':>6} {'max|Δu|':>9}")
    rows = [("reactor", lq.models.cstr, 13, "ii"), ("reactor chain nx=8", lambda: lq.models.cstr_chain(4), 10, "ii"),
            ("van de Vusse", lq.models.van_de_vusse, 10, "ii"), ("evaporator", lq.models.evaporator, 10, "ii"),
            ("reactor", lq.models.cstr, 7, "i"), ("van de Vusse", lq.models.van_de_vusse, 15, "i"),
            ("reactor", lq.models.cstr, 20, "iii"),
            ("van de Vusse", lq.models.van_de_vusse, 20, "iii")]
    for label, make, N, scheme in rows:
        prob = make()
        ss = lq.solve_steady_state(prob, n_starts=2)
        x0 = np.array([1.0, 0.0]) if (scheme, label) == ("i", "reactor") else \
            np.clip((1.02 if scheme == "i" else 1.05) * ss.x, prob.x_lb, prob.x_ub)
        solver = lq.OCPSolver(prob, N, scheme, steady_state=ss)
        med, us = {}, {}
        for mode in ("shift", "previous"):
            for _ in range(max(1, repeats // 5)):
                cl = lq.simulate_closed_loop(prob, x0, N, scheme, steps, steady_state=ss, solver=solver,
                                             warm_start=mode, fixed_point_tol=None)
                m = statistics.median(cl.solve_times)
                med[mode] = min(med.get(mode, np.inf), m)
                us[mode] = cl.u
        du = float(np.max(np.abs(us["shift"] - us["previous"])))
        print(f"{label:>24} {scheme:>6} {N:>3} {1e3 * med['shift']:>8.2f} {1e3 * med['previous']:>9.2f} "
              f"{med['shift'] / med['previous']:>6.2f} {du:>9.1e}", flush=True)


class _Tee(io.TextIOBase):
    """stdout and a buffer at once: the section prints as it runs and its page gets the same text."""

    def __init__(self, out):
        self.out, self.buf = out, io.StringIO()

    def write(self, text):
        self.out.write(text)
        self.buf.write(text)
        return len(text)

    def flush(self):
        self.out.flush()


def _run_section(name: str, fn, docs: bool, argv: str, *args, **kwargs) -> None:
    """Run one section; with ``docs``, write its output to docs/performance/<name>.md (headed by the function's
    docstring, the command and the machine)."""
    if not docs:
        fn(*args, **kwargs)
        return
    tee = _Tee(sys.stdout)
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(tee):
        fn(*args, **kwargs)
    doc = " ".join((fn.__doc__ or "").split())
    PERFORMANCE.mkdir(parents=True, exist_ok=True)
    text = (f"## `{name}`\n\n{doc}\n\n{stamp(f'python analysis/bench.py --section {name}{argv}')} "
            f"The section took {time.perf_counter() - t0:.0f} s.\n\n```text\n{tee.buf.getvalue().rstrip()}\n```\n")
    (PERFORMANCE / f"{name}.md").write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--section", default="all", choices=["ocp", "lq", "closed-loop", "sweep", "models", "reproduce", "scale",
                                                      "plants", "chain200", "peers", "warm", "all"])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--rows", default="", help="peers: only the rows whose label contains this text")
    ap.add_argument("--docs", action="store_true", help="also write each section to docs/performance/SECTION.md")
    args = ap.parse_args()
    argv = f" --repeats {args.repeats}" + (f" --rows {args.rows!r}" if args.rows else "")
    sections = [("ocp", bench_ocp, {}), ("lq", bench_lq, {}), ("closed-loop", bench_closed_loop, {}),
                ("sweep", bench_sweep, {}), ("models", bench_models, {}), ("reproduce", bench_reproduce, {}),
                ("warm", bench_warm, {}), ("peers", bench_peers, {"rows": args.rows}), ("scale", bench_scale, {})]
    for name, fn, kw in sections:
        if args.section in (name, "all"):
            _run_section(name, fn, args.docs, argv, args.repeats, **kw)
    if args.section in ("plants", "scale", "all"):
        _run_section("plants", bench_plants, args.docs, argv, args.repeats)  # ends with the 200-state chain
    elif args.section == "chain200":
        _run_section("chain200", bench_chain200, args.docs, argv, args.repeats)


if __name__ == "__main__":
    main()
