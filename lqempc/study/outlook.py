"""The study's stages for the paper's outlook: feasible sets with the viability kernel, and closed-loop
economic performance per scheme (:mod:`lqempc.outlook`)."""

from __future__ import annotations

import numpy as np

from .context import StageSkipped, StudyContext

__all__ = ["stage_feasible_sets", "stage_performance", "PERFORMANCE_N"]

#: horizons of the performance table (those up to the study's largest scheme-(ii) horizon)
PERFORMANCE_N = (1, 2, 3, 5, 10, 20)
#: scheme (i)'s sets drawn in the figure
FIGURE_N = (1, 2, 3, 4, 6, 10)


def _n_max(ctx: StudyContext) -> int:
    """Horizons of the sets: up to 20 for two states; 10 beyond, or with --quick (the facets of scheme (i)'s
    sets grow with N, and each projection removes redundant rows by one LP per row: 4 s for a 3-state model's
    N = 1..20, 0.5 s for N = 1..10)."""
    return int(min(ctx.settings.N_max, 20 if ctx.prob.nx <= 2 and not ctx.settings.quick else 10))


def stage_feasible_sets(ctx: StudyContext) -> None:
    """The LQ approximation's feasible sets of (i) and of (ii)/(iii) for N = 1..N_max, the viability kernel,
    and the nonlinear scheme (i) set from the minimum-time map when the study has it."""
    from ..outlook.feasible import lq_feasible_sets, lq_viability_kernel

    if ctx.prob.nx > 6:
        raise StageSkipped(f"the polyhedral projections grow fast with the state dimension; {ctx.prob.nx} states "
                           "are beyond the exact computation (feasible_set(..., method='sampled') samples them)")
    Nm = _n_max(ctx)
    sets_i = lq_feasible_sets(ctx.lqa, Nm, "i", prob=ctx.prob)
    sets_ii = lq_feasible_sets(ctx.lqa, Nm, "ii", prob=ctx.prob)
    K = lq_viability_kernel(ctx.lqa, prob=ctx.prob)
    out = {"N": list(range(1, Nm + 1)), "box": [list(map(float, v)) for v in sets_i[0].box],
           "i": {"volume_fraction": [s.volume_fraction() for s in sets_i], "dimension": [s.dimension for s in sets_i]},
           "ii_iii": {"volume_fraction": [s.volume_fraction() for s in sets_ii],
                      "dimension": [s.dimension for s in sets_ii]},
           "kernel": {"converged": K.converged, "iterations": K.iterations, "volume_fraction": K.volume_fraction(),
                      "dimension": K.set.dimension, "detail": K.detail}}
    mt = ctx.rep.get("min_time")
    if mt:
        Ns = [r["N"] for r in mt]
        out["i_sampled"] = {"feasible": [sum(1 for n in Ns if n is not None and n <= N) for N in range(1, Nm + 1)],
                            "of": len(Ns), "tolerance": ctx.settings.tol}
    X0 = np.array([r["x0"] for r in mt]) if mt else None
    if X0 is not None and X0.size:
        inside = [sets_ii[-1].contains(x, 1e-7) for x in X0]
        in_K = [K.contains(x, 1e-7) for x in X0]
        out["outside_kernel"] = {"count": int(sum(a and not b for a, b in zip(inside, in_K))), "of": len(X0),
                                 "N": Nm}
    if ctx.prob.nx >= 2:  # two states: the sets; more: their slices through x̄ in the first two states
        dims, at = (0, 1), ctx.ss.x
        out["outline"] = {"i": {str(N): sets_i[N - 1].boundary(dims, at).tolist() for N in FIGURE_N if N <= Nm},
                          "ii_iii": sets_ii[-1].boundary(dims, at).tolist(),
                          "kernel": K.set.boundary(dims, at).tolist(), "x_bar": ctx.ss.x[:2].tolist(),
                          "names": list(ctx.prob.x_names[:2]),
                          "slice": None if ctx.prob.nx == 2 else "through x̄ in the other states"}
        from ..plotting import plot_feasible_sets

        plot_feasible_sets(out["outline"], ctx.out / "feasible_sets.png", N_max=Nm)
        out["figure"] = "feasible_sets.png"
    ctx.rep["feasible_sets"] = out


def stage_performance(ctx: StudyContext) -> None:
    """Closed-loop economic performance of the three schemes from the study's closed-loop states."""
    from ..outlook.performance import closed_loop_performance
    from .table1 import _steps, _x0_cl

    if ctx.prob.evaluation == "compose":
        raise StageSkipped("a composed model's closed loops take minutes each: run "
                           "lqempc.outlook.performance.closed_loop_performance on chosen states")
    st = ctx.settings
    Ns = [N for N in (PERFORMANCE_N[:3] if st.quick else PERFORMANCE_N) if N <= max(st.N_ii)]
    n_states = 2 if st.quick else 4
    reach = sorted((d for d in ctx.rep.get("min_time") or [] if d["N"]), key=lambda d: -d["N"])
    if reach:  # states every scheme can start from: scheme (i) reaches x̄ from them
        pick = np.unique(np.linspace(0, len(reach) - 1, min(n_states, len(reach))).round().astype(int))
        X0, where = np.array([reach[i]["x0"] for i in pick]), (
            f"{len(pick)} of the {len(reach)} sampled states from which scheme (i) reaches x̄ (the hardest first)")
    else:
        X0 = _x0_cl(ctx)[:n_states]
        where = "Sobol states of the box (scheme (i) reaches x̄ from none of the sampled states)"
    perf = closed_loop_performance(ctx.prob, X0, Ns, steady_state=ctx.ss, T=_steps(ctx), executor=ctx.executor,
                                   quiet=True, store=ctx.out / "performance.sqlite")
    d = perf.to_dict()
    d["initial_states"] = where
    ctx.rep["performance"] = d
    from ..plotting import plot_regret

    plot_regret(d["summary"], ctx.out / "performance.png")
    ctx.rep["performance"]["figure"] = "performance.png"
