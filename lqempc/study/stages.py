"""The stages of a study other than Table 1's, and their order (:data:`STAGES`)."""

from __future__ import annotations

import numpy as np

from ..exceptions import SolverError
from ..model.problem import Scheme
from ..status import Status
from .context import Stage, StudyContext
from .outlook import stage_feasible_sets, stage_performance
from .table1 import stage_closed_loops_i, stage_closed_loops_ii, stage_closed_loops_iii, stage_min_time

__all__ = ["STAGES", "restore"]


def stage_steady_state(ctx: StudyContext) -> None:
    from ..lq.approximation import linearize
    from ..steady.sop import solve_steady_state

    ss = solve_steady_state(ctx.prob, progress=lambda i, n, status, cost: ctx.log(
        f"steady state: start {i} of {n}: {status}, cost {cost:.6g}"))
    ctx.rep["steady_state"] = ss.to_dict()
    if not ss.success:
        raise SolverError(f"the steady-state problem has no solution ({ss.status}): {ss.message}", ss.status)
    ctx.ss, ctx.lqa = ss, linearize(ctx.prob, ss)
    lqa = ctx.lqa
    ctx.rep["lq"] = {"A": lqa.A, "B": lqa.B, "W": lqa.W, "w": lqa.w,
                     "W_eigenvalues": np.linalg.eigvalsh(lqa.W)}


def restore(ctx: StudyContext) -> None:
    """Rebuild the steady state and LQ data of a resumed study from ``report.json``."""
    from ..lq.approximation import linearize
    from ..steady.sop import SteadyState

    d = ctx.rep.get("steady_state")
    if d and d.get("success"):
        ctx.ss = SteadyState(x=np.array(d["x"], float), u=np.array(d["u"], float), lam=np.array(d["lam"], float),
                             mu=np.array([np.nan if v is None else v for v in d["mu"]], float), cost=d["cost"],
                             success=True, status=Status(d["status"]), message=d["message"])
        ctx.lqa = linearize(ctx.prob, ctx.ss)


def stage_assumptions(ctx: StudyContext) -> None:
    from ..analysis.assumptions import check_assumptions

    report = check_assumptions(ctx.prob, steady_state=ctx.ss, N=ctx.settings.N, compare=False,
                               sample_box=ctx.prob.sample_box)
    ctx.rep["assumptions"] = {k: c.to_dict() for k, c in report.items()}


def _comparison(ctx: StudyContext, s: Scheme):
    from ..analysis.compare import compare_lq_nl, default_radii

    try:
        return compare_lq_nl(ctx.prob, ctx.settings.N, s, steady_state=ctx.ss, lqa=ctx.lqa,
                             radii=default_radii(ctx.lqa, ctx.settings.radii))
    except SolverError as exc:  # the LQ-OCP of this scheme and N is not convex
        return exc


def _comparison_dict(c) -> dict:
    if isinstance(c, Exception):
        return {"not_computed": str(c)}
    return {"order": {k: c.order[k] for k in ("x", "u", "lam")}, "errors": c.scaled_errors, "radii": c.radii,
            "failures": len(c.failures), "excluded": c.excluded, "outcome": c.outcome, "described": c.describe(),
            "outcomes": {k: c.outcomes[k] for k in ("x", "u", "lam", "kkt")},
            "active_set_changed": c.active_set_changed,
            "mod_unobservable": bool(c.unobservable_basis is not None and c.unobservable_basis.shape[1]),
            "max_error": c.max_error if np.isfinite(c.max_error) else None, "N": c.N, "solves": c.solves}


def stage_lq_vs_nl(ctx: StudyContext) -> None:
    from ..analysis.assumptions import check_second_order

    cmps = {s: _comparison(ctx, s) for s in Scheme}
    ctx.rep["lq_vs_nl"] = {s.value: _comparison_dict(c) for s, c in cmps.items()}
    if "assumptions" in ctx.rep:
        chk = check_second_order(ctx.prob, ctx.ss, ctx.lqa, ctx.settings.N, comparisons=cmps)
        ctx.rep["assumptions"][chk.name] = chk.to_dict()


def stage_invariance(ctx: StudyContext) -> None:
    from ..analysis.invariance import adjoint_invariance
    from ..analysis.turnpike import estimate_multiplier

    prob, ss, st = ctx.prob, ctx.ss, ctx.settings
    inv = adjoint_invariance(prob, st.N, steady_state=ss)
    ctx.rep["invariance"] = {s.value: {**r.to_dict(), "u": r.u, "lam": r.lam, "lam_canonical": r.lam_canonical}
                             for s, r in inv.items()}
    lo, hi = prob.finite_box()
    x_est = np.where(np.isfinite(lo[:prob.nx]), ss.x + 0.2 * (lo[:prob.nx] - ss.x), ss.x + 0.5)
    est = estimate_multiplier(prob, np.clip(x_est, prob.x_lb, prob.x_ub), tuple(st.turnpike_N), steady_state=ss)
    ctx.rep["lambda_from_turnpike"] = est.to_dict()


def stage_periodic(ctx: StudyContext) -> None:
    """The search for a cheaper periodic operation and, when one wins, the time-varying schemes along it."""
    from ..periodic import periodic_study, plot_orbit

    st = periodic_study(ctx.prob, ctx.ss, ctx.settings.periods, quick=ctx.settings.quick, N=ctx.settings.N)
    ctx.rep["periodic"] = st.to_dict()
    if st.search is not None and st.search.beats and st.orbit is not None:
        plot_orbit(st.orbit, ctx.ss, ctx.out / "orbit.png")
        ctx.rep["periodic"]["figure"] = "orbit.png"


def stage_figures(ctx: StudyContext) -> None:
    from .figures import study_figures

    figs, failed = study_figures(ctx)
    ctx.rep["figures"] = figs
    ctx.rep["figures_not_drawn"] = failed
    if failed and not figs:
        raise RuntimeError("no figure could be drawn: " + "; ".join(f"{k}: {v}" for k, v in failed.items()))


STAGES = (  # weights: seconds each stage of the reactor's study took on 2 cores (for the ETA)
    Stage("steady state", stage_steady_state, (), 0.4),
    Stage("assumptions", stage_assumptions, ("steady state",), 0.1),
    Stage("LQ vs NL", stage_lq_vs_nl, ("steady state",), 0.3),
    Stage("invariance", stage_invariance, ("steady state",), 0.1),
    Stage("min-time (i)", stage_min_time, ("steady state",), 4.0),
    Stage("closed loops (i)", stage_closed_loops_i, ("steady state", "min-time (i)"), 1.0),
    Stage("closed loops (ii)", stage_closed_loops_ii, ("steady state",), 3.5),
    Stage("closed loops (iii)", stage_closed_loops_iii, ("steady state",), 0.7),
    Stage("periodic operation", stage_periodic, ("steady state",), 0.5),
    Stage("feasible sets", stage_feasible_sets, ("steady state",), 0.3),
    Stage("closed-loop performance", stage_performance, ("steady state",), 1.5),
    Stage("figures", stage_figures, ("steady state",), 2.0),
)
