"""The paper's study end to end: ``lqempc reproduce`` and ``lqempc analyze``.

:func:`run_study` computes everything for one model and writes
``report.json``, ``report.md`` and the figures; with ``paper=True`` (the
reactor) the paper's numbers are put beside the computed ones.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from .jsonable import jsonable
from .exceptions import SolverError
from .problem import EconomicOCP, Scheme

__all__ = ["StudySettings", "run_study", "reproduce", "PAPER", "versions"]

#: the paper's reported values (Section 4, Table 1)
PAPER = {
    "x_bar": [0.5, 0.5], "u_bar": [12.0], "lam_bar": [-100.0, -200.0],
    "table1": {"i": {"N_min": 7, "deviation": 0.0},
               "ii": {"N_min": 1, "fit": {"c": 7.6e-2, "a": 0.29}},
               "iii": {"N_min": 1, "deviation": 0.0}},
}


@dataclass
class StudySettings:
    """Everything needed to rerun a study (stored in ``report.json``)."""

    N: int = 10
    grid: int = 21
    N_max: int = 30
    tol: float = 1e-6
    tol_sweep: tuple = (1e-4, 1e-2)
    N_ii: tuple = tuple(range(1, 21))
    N_iii: tuple = (1, 2, 3, 4, 5)
    n_states: int = 4
    seed: int = 0
    steps: int = 400
    fixed_point_tol: float = 1e-10
    rho: float = 1e-8
    radii: int = 8
    workers: int = 0
    quick: bool = False

    @classmethod
    def make(cls, quick: bool = False, workers: int = 0, N: Optional[int] = None) -> "StudySettings":
        s = cls(quick=quick, workers=workers)
        if quick:
            s.grid, s.N_max, s.tol_sweep = 11, 20, (1e-2,)
            s.N_ii, s.N_iii, s.n_states, s.steps, s.radii = tuple(range(1, 9)), (1, 2), 2, 300, 5
        if N is not None:
            s.N = int(N)
        return s

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["N_ii"], d["N_iii"], d["tol_sweep"] = list(self.N_ii), list(self.N_iii), list(self.tol_sweep)
        return d


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("lqempc", "casadi", "osqp", "clarabel", "cvxpy", "control", "numpy", "scipy",
                "matplotlib", "tqdm", "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def _f(v, fmt=".3g"):
    if v is None:
        return "—"
    if isinstance(v, float) and not np.isfinite(v):
        return "∞"
    return format(v, fmt) if isinstance(v, (float, np.floating)) else str(v)


class _Stages:
    """A progress bar over the study's stages (on a terminal only)."""

    def __init__(self, names, quiet):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=len(names), desc="study", unit="stage",
                        disable=quiet or not sys.stderr.isatty())
        self.t0 = time.perf_counter()
        self.times: dict = {}

    def done(self, name):
        self.times[name] = round(time.perf_counter() - self.t0, 2)
        self.bar.set_postfix_str(name)
        self.bar.update(1)

    def close(self):
        self.bar.close()


def run_study(prob: EconomicOCP, out: "str | Path", settings: Optional[StudySettings] = None, *,
              paper: bool = False, quiet: bool = False) -> dict:
    """Run the full study for ``prob`` and write the report into ``out``.

    Returns
    -------
    dict
        The content of ``report.json``.
    """
    from . import plotting
    from .assumptions import check_assumptions
    from .compare import compare_lq_nl
    from .dissipativity import storage_for
    from .horizon import min_time_map
    from .invariance import adjoint_invariance
    from .lq import linearize
    from .ocp import OCPSolver
    from .qp import LQOCPSolver
    from .steady_state import solve_steady_state
    from .sweep import grid_states, sobol_states, stabilizing_horizon
    from .turnpike import estimate_multiplier

    st = settings or StudySettings()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    stages = _Stages(["steady state", "assumptions", "LQ vs NL", "invariance", "min-time (i)",
                      "closed loops (i)", "closed loops (ii)", "closed loops (iii)", "figures"], quiet)
    workers = st.workers or os.cpu_count() or 1
    ex = ProcessPoolExecutor(workers)
    rep: dict = {"model": prob.name}
    try:
        ss = solve_steady_state(prob, raise_on_failure=True)
        lqa = linearize(prob, ss)
        rep["steady_state"] = {"x": ss.x.tolist(), "u": ss.u.tolist(), "lam": ss.lam.tolist(),
                               "mu": ss.mu.tolist(), "cost": ss.cost, "message": ss.message}
        rep["lq"] = {"A": lqa.A.tolist(), "B": lqa.B.tolist(), "W": lqa.W.tolist(), "w": lqa.w.tolist(),
                     "W_eigenvalues": np.linalg.eigvalsh(lqa.W).tolist()}
        stages.done("steady state")

        report = check_assumptions(prob, steady_state=ss, N=st.N)
        rep["assumptions"] = {k: {"holds": c.holds, "detail": c.detail, "assumption": c.assumption}
                              for k, c in report.items()}
        rep["assumptions_text"] = str(report)
        stages.done("assumptions")

        span = prob.x_ub - prob.x_lb
        finite_box = bool(np.all(np.isfinite(span)))
        r0 = 0.1 * (float(span.min()) if finite_box else 1.0)
        radii = np.geomspace(r0, r0 / 100, st.radii)
        cmps, left_out = {}, {}
        for s in Scheme:
            try:
                cmps[s] = compare_lq_nl(prob, st.N, s, steady_state=ss, radii=radii, lqa=lqa)
            except SolverError as exc:  # the LQ-OCP of this scheme and N is not convex
                left_out[s.value] = str(exc)
        rep["lq_vs_nl"] = {s.value: {"order": {k: (None if not np.isfinite(c.order[k]) else c.order[k])
                                               for k in ("x", "u", "lam")},
                                     "errors": c.to_dict()["errors"], "radii": c.radii.tolist(),
                                     "failures": len(c.failures), "excluded": c.excluded,
                                     "max_error": max((float(np.nanmax(c.errors[k])) for k in ("x", "u", "lam")
                                                       if np.isfinite(c.errors[k]).any()), default=None)}
                           for s, c in cmps.items()}
        rep["lq_vs_nl"].update({k: {"not_computed": v} for k, v in left_out.items()})
        stages.done("LQ vs NL")

        inv = adjoint_invariance(prob, st.N, steady_state=ss)
        rep["invariance"] = {s.value: {"u0": r.u0.tolist(), "lam0": r.lam0.tolist(),
                                       "invariant": r.invariant, "u0_error": r.u0_error,
                                       "lam0_error": r.lam0_error,
                                       "lam0_error_observable": r.lam0_error_observable,
                                       "predicted_invariant": r.predicted_invariant, "agrees": r.agrees}
                             for s, r in inv.items()}
        x_est = ss.x + 0.2 * (prob.x_lb - ss.x) if finite_box else ss.x + 0.5
        est = estimate_multiplier(prob, np.clip(x_est, prob.x_lb, prob.x_ub), (10, 20, 40, 80),
                                  steady_state=ss)
        rep["lambda_from_turnpike"] = est.to_dict()
        stages.done("invariance")

        # --- scheme (i): minimum-time horizons over a grid (Figure 1 left) --------------
        if finite_box:
            G = grid_states(prob, st.grid)
        else:
            G = ss.x + sobol_states(prob, st.grid ** 2, seed=st.seed, lb=-np.ones(prob.nx),
                                    ub=np.ones(prob.nx))
        mt = min_time_map(prob, G, st.N_max, ss, tol=st.tol, executor=ex, quiet=quiet)
        rep["min_time"] = [{"x0": G[j].tolist(), "N": r.N} for j, r in enumerate(mt)]
        feas = [r.N for r in mt if r.N is not None]
        tol_dep = [{"tol": st.tol, "feasible": len(feas), "of": len(G), "N_max_feasible": max(feas) if feas else None}]
        for tol in st.tol_sweep:
            mt2 = min_time_map(prob, G, st.N_max, ss, tol=tol, executor=ex, quiet=quiet)
            f2 = [r.N for r in mt2 if r.N is not None]
            tol_dep.append({"tol": tol, "feasible": len(f2), "of": len(G), "N_max_feasible": max(f2) if f2 else None})
        rep["min_time_tolerance"] = tol_dep
        stages.done("min-time (i)")

        # --- scheme (i): closed loops from the feasible grid states at N_min - 1 and N_min
        N_i = max(feas) if feas else None
        table1 = {}
        if N_i:
            idx = [j for j, r in enumerate(mt) if r.N is not None and r.N > 0]
            Ns_i = tuple(sorted({max(1, N_i - 1), N_i}))
            hs_i = stabilizing_horizon(prob, "i", G[idx], Ns_i, steady_state=ss, executor=ex,
                                       steps=st.steps, fixed_point_tol=st.fixed_point_tol, quiet=quiet)
            dev_i = hs_i.deviation(N_i)
            ok_i = all(hs_i.sample(N_i, k)["success"] for k in range(len(idx)))
            table1["i"] = {"N_min": N_i, "deviation": dev_i, "closed_loops_feasible": ok_i,
                           "states": len(idx), "tol": st.tol,
                           "deviation_by_N": {str(k): v for k, v in hs_i.deviations(feasible_only=False).items()}}
        else:
            table1["i"] = {"N_min": None, "deviation": None, "tol": st.tol}
        stages.done("closed loops (i)")

        # --- schemes (ii), (iii): eventual deviation over sampled initial states ----------
        X0 = sobol_states(prob, st.n_states, seed=st.seed) if finite_box else \
            ss.x + sobol_states(prob, st.n_states, seed=st.seed, lb=-np.ones(prob.nx), ub=np.ones(prob.nx))
        hs_ii = stabilizing_horizon(prob, "ii", X0, st.N_ii, steady_state=ss, executor=ex, steps=st.steps,
                                    fixed_point_tol=st.fixed_point_tol, quiet=quiet)
        d_ii = hs_ii.deviations(feasible_only=False)
        table1["ii"] = {"deviations": [{"N": N, "rho": d_ii[N]} for N in sorted(d_ii)], "fit": hs_ii.fit(),
                        "N_min": min((N for N in sorted(d_ii) if np.isfinite(d_ii[N])), default=None)}
        stages.done("closed loops (ii)")
        hs_iii = stabilizing_horizon(prob, "iii", X0, st.N_iii, steady_state=ss, executor=ex, steps=st.steps,
                                     fixed_point_tol=st.fixed_point_tol, quiet=quiet)
        table1["iii"] = {"N_min": hs_iii.minimal_horizon(st.rho, feasible_only=False),
                         "deviation": hs_iii.deviation(min(st.N_iii), feasible_only=False), "rho": st.rho,
                         "deviation_by_N": {str(k): v for k, v in hs_iii.deviations(feasible_only=False).items()}}
        rep["table1"] = table1
        stages.done("closed loops (iii)")

        # --- figures ----------------------------------------------------------------------
        figs = {}
        import matplotlib.pyplot as plt

        fig = plotting.plot_min_time(G, [r.N for r in mt], st.tol, st.N_max, ss.x)
        fig.savefig(out / "fig1_left.png", dpi=110); plt.close(fig); figs["fig1_left"] = "fig1_left.png"
        fig = plotting.plot_deviation_fit(sorted(d_ii), [d_ii[N] for N in sorted(d_ii)], hs_ii.fit(),
                                          paper=(7.6e-2, 0.29) if paper else None)
        fig.savefig(out / "fig1_right.png", dpi=110); plt.close(fig); figs["fig1_right"] = "fig1_right.png"
        V = report["adjoint_observable"].data.get("unobservable_basis", [])
        note = ("scheme (i): λ is unique only modulo the unobservable subspace of (Aᵀ, Bᵀ), spanned by "
                f"{', '.join(str(np.round(v, 3).tolist()) for v in np.asarray(V))}; shown is the representative "
                "whose component there equals λ̄'s") if len(V) else ""
        fig = plotting.plot_adjoints({s.value: r for s, r in inv.items()}, ss.lam, ss.u, note=note,
                                     x_names=getattr(prob, "x_names", None), u_names=getattr(prob, "u_names", None))
        fig.savefig(out / "adjoints.png", dpi=100); plt.close(fig); figs["adjoints"] = "adjoints.png"
        fig = plotting.plot_lq_errors([cmps[s] for s in Scheme if s in cmps],
                                      left_out={k: v.split(":")[0] for k, v in left_out.items()})
        fig.savefig(out / "lq_errors.png", dpi=110); plt.close(fig); figs["lq_errors"] = "lq_errors.png"
        x_tr = np.clip(ss.x + 0.15 * (span if finite_box else 1.0) * np.array([1.0] + [-1.0] * (prob.nx - 1)),
                       prob.x_lb, prob.x_ub)
        if "iii" not in left_out:
            nl = OCPSolver(prob, st.N, "iii", ss, storage=storage_for(lqa)).solve(x_tr)
            lqs = LQOCPSolver(lqa, st.N, "iii", "clarabel").solve(x_tr)
            fig = plotting.plot_lq_trajectories(nl, lqs, ss.x, ss.u, ss.lam,
                                                title=rf"scheme (iii), N = {st.N}, $\hat x$ = {np.round(x_tr, 3).tolist()}")
            fig.savefig(out / "lq_trajectories.png", dpi=100); plt.close(fig)
            figs["lq_trajectories"] = "lq_trajectories.png"
        rep["figures"] = figs
        stages.done("figures")
    finally:
        ex.shutdown()
        stages.close()
    rep["versions"] = versions()
    rep["settings"] = {**st.to_dict(), "model": prob.name, "paper": paper}
    rep["timing"] = {"total_s": round(time.perf_counter() - t_start, 2), "stages_s": stages.times}
    if paper:
        rep["paper"] = PAPER
    (out / "report.json").write_text(json.dumps(jsonable(rep), indent=2))
    (out / "report.md").write_text(render_markdown(rep, paper))
    return rep


def table1_markdown(rep: dict, paper: bool) -> str:
    """The Table 1 part of ``report.md``."""
    t = rep["table1"]
    i, ii, iii = t["i"], t["ii"], t["iii"]
    fit = ii["fit"]
    rows = ["| EMPC scheme | minimal stabilizing N (lqempc) | eventual deviation (lqempc) |"
            + (" paper: N | paper: deviation |" if paper else ""),
            "|---|---|---|" + ("---|---|" if paper else "")]
    p = PAPER["table1"]
    rows.append(f"| (i) V_f = 0, X_f = {{x̄}} | {_f(i.get('N_min'))} (tol {i.get('tol'):.0e}, {i.get('states', 0)} "
                f"feasible grid states) | {_f(i.get('deviation'))} |"
                + (f" {p['i']['N_min']} | 0 |" if paper else ""))
    rows.append(f"| (ii) V_f = 0, X_f = R^nx | N ≥ {_f(ii.get('N_min'))} | ρ(N) ≈ {fit['c']:.3g}·e^(−{fit['a']:.3g}N) |"
                + (" N ≥ 1 | < 7.6e-2·e^(−0.29N) |" if paper else ""))
    rows.append(f"| (iii) V_f = λ̄ᵀx, X_f = R^nx | {_f(iii.get('N_min'))} (ρ = {iii['rho']:.0e}) | "
                f"{_f(iii.get('deviation'))} |" + (" 1 | 0 |" if paper else ""))
    return "\n".join(rows)


def render_markdown(rep: dict, paper: bool) -> str:
    ss = rep["steady_state"]
    L = [f"# lqempc report: {rep['model']}", ""]
    L += ["## Steady state", "", "| quantity | lqempc |" + (" paper |" if paper else ""),
          "|---|---|" + ("---|" if paper else ""),
          f"| x̄ | {np.round(ss['x'], 8).tolist()} |" + (f" {PAPER['x_bar']} |" if paper else ""),
          f"| ū | {np.round(ss['u'], 8).tolist()} |" + (f" {PAPER['u_bar']} |" if paper else ""),
          f"| λ̄ | {np.round(ss['lam'], 6).tolist()} |" + (f" {PAPER['lam_bar']} |" if paper else ""),
          "", f"Steady-state solve: {ss.get('message', '')}.", "",
          f"Eigenvalues of the Lagrangian Hessian W: {np.round(rep['lq']['W_eigenvalues'], 4).tolist()}.", ""]
    L += ["## Table 1: minimal stabilizing horizon", "", table1_markdown(rep, paper), ""]
    ii = rep["table1"]["ii"]
    L += ["Scheme (ii), eventual deviation ρ(N) = max over sampled x̂₀ of |x̂_T − x̄|:", "",
          "| N | " + " | ".join(str(d["N"]) for d in ii["deviations"]) + " |",
          "|---|" + "---|" * len(ii["deviations"]),
          "| ρ(N) | " + " | ".join(_f(d["rho"]) for d in ii["deviations"]) + " |"]
    if paper:
        L += ["| paper 7.6e-2·e^(−0.29N) | " + " | ".join(_f(7.6e-2 * np.exp(-0.29 * d["N"])) for d in ii["deviations"]) + " |"]
    L += ["", "Scheme (i), how the reachability tolerance decides the answer (grid of initial states):", "",
          "| tol on \\|x_N − x̄\\|∞ | feasible states | largest N over feasible states |", "|---|---|---|"]
    for d in rep["min_time_tolerance"]:
        L.append(f"| {d['tol']:.0e} | {d['feasible']} of {d['of']} | {_f(d['N_max_feasible'])} |")
    L += ["", "![Figure 1 left](fig1_left.png)", "", "![Figure 1 right](fig1_right.png)", ""]
    L += ["## Assumptions", "", "| check | paper | holds | detail |", "|---|---|---|---|"]
    sym = {True: "yes", False: "**no**", None: "?"}
    for k, c in rep["assumptions"].items():
        L.append(f"| {k} | {c['assumption']} | {sym[c['holds']]} | {c['detail']} |")
    L += ["", "What the checks mean: `multiplier_unique` — LICQ at the SOP optimum, so λ̄ is unique; "
          "`steady_state_interior` — no constraint active at (x̄, ū); `controllable`/`stabilizable` — PBH test "
          "of (A, B); `strict_complementarity` — every constraint active at (x̄, ū) has μ̄ > 0, so its critical "
          "cone is a subspace; `adjoint_observable` — (Aᵀ, Bᵀ) observable, so λ is unique and a terminal "
          "mismatch of λ moves u₀; `local_strict_dissipativity` — a symmetric quadratic storage makes the "
          "rotated Hessian W̃(P) positive definite (on the critical cone of the active rows when there are any); "
          "`sampled_strict_dissipativity` — the dissipation inequality on sampled points of Z; `lq_ocp_convex` — "
          "the exact test: the LQ-OCP's Hessian is positive definite on its equality set (Riccati pivots), per "
          "scheme and horizon; `lq_receding_horizon_stabilizing` — per scheme: feasible, strictly convex and "
          "closed-loop spectral radius < 1; `lq_nl_second_order` — per scheme where the LQ-OCP is convex: LQ and "
          "nonlinear solutions differ by O(|x̂ − x̄|²) (scheme (i) on its reachable set, λ modulo the "
          "unobservable subspace).", ""]
    L += ["", "## LQ versus nonlinear OCP (Assumption 3(iii))", "",
          "| scheme | order x | order u | order λ | failed solves |", "|---|---|---|---|---|"]
    for s, d in rep["lq_vs_nl"].items():
        if "not_computed" in d:
            L.append(f"| ({s}) | not computed: {d['not_computed']} | | | |")
            continue
        o = d["order"]
        if all(v is None for v in o.values()) and d.get("max_error") is not None and d["max_error"] < 1e-8:
            L.append(f"| ({s}) | exact (largest error {d['max_error']:.1e}: the LQ-OCP is the model) | | | "
                     f"{d['failures']} |")
            continue
        L.append(f"| ({s}) | {_f(o['x'], '.2f')} | {_f(o['u'], '.2f')} | {_f(o['lam'], '.2f')} | {d['failures']} |")
    ex_i = rep["lq_vs_nl"].get("i", {}).get("excluded") or {}
    if ex_i.get("count"):
        L += ["", f"Scheme (i): {ex_i['reason']}; λ is compared modulo the unobservable subspace of (Aᵀ, Bᵀ)."]
    L += ["", "![LQ vs nonlinear errors](lq_errors.png)", ""]
    if "lq_trajectories" in rep.get("figures", {}):
        L += ["![LQ and nonlinear trajectories](lq_trajectories.png)", ""]
    L += ["## Invariance of x̄ and the adjoint", "",
          "| scheme | u₀ | λ₀ | invariant | \\|λ₀ − λ̄\\| | observable part | LQ prediction | agree |",
          "|---|---|---|---|---|---|---|---|"]
    for s, d in rep["invariance"].items():
        L.append(f"| ({s}) | {np.round(d['u0'], 6).tolist()} | {np.round(d['lam0'], 4).tolist()} | "
                 f"{d['invariant']} | {_f(d['lam0_error'])} | {_f(d['lam0_error_observable'])} | "
                 f"{d['predicted_invariant']} | {d['agrees']} |")
    est = rep["lambda_from_turnpike"]
    L += ["", "λ̄ estimated without the SOP, as λ_{N/2} of scheme (ii):", "",
          "| N | " + " | ".join(map(str, est["N"])) + " |", "|---|" + "---|" * len(est["N"]),
          "| \\|λ_{N/2} − λ̄\\| | " + " | ".join(_f(v) for v in est["lam_error"]) + " |", "",
          "![Adjoints from x̄](adjoints.png)", ""]
    L += ["## Run", "", f"Total {rep['timing']['total_s']} s; settings and versions are in report.json.", ""]
    return "\n".join(L)


def reproduce(out: "str | Path" = "lqempc-report", *, quick: bool = False, workers: int = 0,
              quiet: bool = False) -> dict:
    """Reproduce the paper's study for its reactor (:func:`lqempc.models.cstr`)."""
    from .models import cstr

    return run_study(cstr(), out, StudySettings.make(quick=quick, workers=workers), paper=True, quiet=quiet)
