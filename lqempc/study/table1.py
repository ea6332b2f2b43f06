"""The stages behind Table 1: scheme (i)'s minimal time, and the closed loops of the three schemes.

What each row of Table 1 means (the report states it beside the table):

- (i): the largest minimal time ``N`` to reach ``x̄`` (to ``tol``) over the
  *feasible* sampled states (those from which ``x̄`` is reachable within
  ``N_max``); closed loops at that ``N`` from the hardest of them confirm it.
- (ii): the smallest ``N`` from which, for it and every larger ``N`` of the
  sweep, the eventual deviation stays within ``rho_ii`` of the state box
  (practical stability: ``ρ(N) ≤ rho_ii · range``), and the fit
  ``ρ(N) ≈ c e^{-aN}`` with its residuals.
- (iii): the smallest ``N`` from which the eventual deviation is below
  ``rho`` (relative to the state box) for it and every larger ``N``, and the
  deviation at that ``N``.

Deviations are ``|S⁻¹(x̂_T − x̄)|₂``, ``S = diag(hi − lo)``, the worst over the
feasible closed loops, with ``[lo, hi]`` the study's state box: a number
without units (for the paper's reactor, whose box is the unit square, the
paper's ``|x̂_T − x̄|``).
Closed loops run long enough for the slowest mode of the LQ closed loop to
bring a box-sized deviation below ``rho`` (:func:`closed_loop_steps`).
"""

from __future__ import annotations

import numpy as np

from ..loops.closed_loop import closed_loop_steps  # noqa: F401 (named here too, as before)

from .context import StageSkipped, StudyContext
from .sampling import min_time_states, state_box

__all__ = ["stage_min_time", "stage_closed_loops_i", "stage_closed_loops_ii", "stage_closed_loops_iii",
           "closed_loop_steps", "relative_deviations", "fit_quality", "minimal_horizon_of"]


def _steps(ctx: StudyContext) -> int:
    if "steps" not in ctx.cache:
        st = ctx.settings
        steps, r = closed_loop_steps(ctx.lqa, st.rho, st.steps)
        ctx.cache["steps"] = steps
        ctx.rep["closed_loop_length"] = {"steps": steps, "base": st.steps, "slowest_mode": r, "rho": st.rho,
                                         "fixed_point_tol": st.fixed_point_tol, "accelerated": True}
    return ctx.cache["steps"]


def relative_deviations(hs, lo: np.ndarray, hi: np.ndarray) -> dict:
    """``N → max |S⁻¹ e|₂`` over the feasible states, ``S = diag(hi − lo)``, ``e`` the loop's eventual deviation
    from ``x̄``: at its fixed point, or the envelope of its last states where it did not settle
    (:func:`lqempc.loops.sweep.tail_envelope`); failed loops: ``inf``."""
    idx = hs.feasible_states()
    span = np.where(hi > lo, hi - lo, 1.0)
    out = {}
    for N in sorted(hs.N_values):
        vals = [hs.sample(N, i) for i in idx]
        out[int(N)] = float(max((np.linalg.norm(_eventual(r, hs.x_bar) / span) if r["success"]
                                 else np.inf for r in vals), default=np.inf))
    return out


def unsettled(hs, N: int) -> int:
    """Feasible closed loops of horizon ``N`` that ran all their steps without settling at a fixed point (their
    deviation is the envelope of their last states: :func:`lqempc.loops.sweep.tail_envelope`)."""
    return int(sum(1 for i in hs.feasible_states() if hs.sample(N, i)["success"]
                   and not hs.sample(N, i)["stopped_early"]))


def _eventual(r: dict, x_bar: np.ndarray) -> np.ndarray:
    """A sample's eventual deviation per state (a store written before the envelope: its last state)."""
    if "x_tail" in r:
        return np.asarray(r["x_tail"], float)
    return np.abs(np.asarray(r["x_final"], float) - x_bar)


def minimal_horizon_of(dev: dict, threshold: float):
    """Smallest N with ``dev ≤ threshold`` for it and every larger N of the sweep (None if none)."""
    best = None
    for N in sorted(dev, reverse=True):
        if not dev[N] <= threshold:
            break
        best = N
    return best


def fit_quality(fit: dict, dev: dict) -> dict:
    """The fit's worst ratio to its points: ``max(ρ/fit, fit/ρ)`` over finite positive ``ρ``."""
    c, a = fit.get("c"), fit.get("a")
    pts = [(N, r) for N, r in dev.items() if np.isfinite(r) and r > 0]
    if c is None or not np.isfinite(c) or not pts:
        return {**fit, "max_ratio": None, "misses": False}
    ratios = [max(r / (c * np.exp(-a * N)), c * np.exp(-a * N) / r) for N, r in pts]
    worst = float(max(ratios))
    return {**fit, "max_ratio": worst, "misses": bool(worst > 2.0)}


def stage_min_time(ctx: StudyContext) -> None:
    from ..loops.horizon import min_time_maps, min_time_solver

    st = ctx.settings
    G, desc = min_time_states(ctx)
    ctx.rep["sampling"] = desc
    if len(G) == 0:
        raise StageSkipped(f"no sampled state could be projected onto the {st.N_max}-step reachable set of x̄")
    ctx.log(f"min-time (i): {len(G)} initial states ({desc['kind']})")
    dep = []
    tols = (st.tol,) + tuple(t for t in st.tol_sweep if t != st.tol)
    maps = min_time_maps(ctx.prob, G, st.N_max, tols, steady_state=ctx.ss, executor=ctx.executor, quiet=ctx.quiet)
    cert = min_time_solver(ctx.prob, steady_state=ctx.ss).certificate  # the one the searches used
    ctx.rep["invariant_planes"] = {"planes": [p.label for p in cert.planes], "declined": list(cert.declined)}
    for tol in tols:
        mt = maps[float(tol)]
        if tol == st.tol:
            ctx.rep["min_time"] = [{"x0": G[j].tolist(), "N": r.N} for j, r in enumerate(mt)]
        feas = [r.N for r in mt if r.N is not None]
        proved = sum(r.N is None and r.excluded_below > st.N_max for r in mt)
        dep.append({"tol": tol, "feasible": len(feas), "of": len(G), "N_max_feasible": max(feas) if feas else None,
                    "proved_unreachable": proved})
    ctx.rep["min_time_tolerance"] = dep


def _store(ctx, scheme: str):
    return ctx.out / f"sweep_{scheme}.sqlite"


def _sweep(ctx: StudyContext, scheme: str, X0, Ns):
    from ..loops.sweep import stabilizing_horizon

    st = ctx.settings
    return stabilizing_horizon(ctx.prob, scheme, X0, Ns, steady_state=ctx.ss, executor=ctx.executor,
                               steps=_steps(ctx), fixed_point_tol=st.fixed_point_tol, quiet=ctx.quiet,
                               store=_store(ctx, scheme), accelerate=True)


def _box(ctx):
    lo, hi, _ = state_box(ctx.prob, ctx.ss.x)
    return lo, hi


def stage_closed_loops_i(ctx: StudyContext) -> None:
    st = ctx.settings
    mt = ctx.rep["min_time"]
    feas = [d for d in mt if d["N"] is not None]
    t1 = ctx.rep.setdefault("table1", {})
    base = {"tol": st.tol, "feasible_states": len(feas), "sampled_states": len(mt),
            "sampling": ctx.rep.get("sampling", {}).get("kind", "grid")}
    moving = [d for d in feas if d["N"] > 0]
    if not moving:
        t1["i"] = {**base, "N_min": None, "deviation": None, "closed_loops": 0}
        raise StageSkipped(f"x̄ is not reachable within N_max = {st.N_max} (tol {st.tol:g}) from any sampled state")
    N_i = max(d["N"] for d in moving)
    hard = sorted(moving, key=lambda d: -d["N"])[:st.cl_states_i]  # the hardest states first
    X = np.array([d["x0"] for d in hard])
    Ns = (N_i,) if st.quick else tuple(sorted({max(1, N_i - 1), N_i}))  # quick: the minimal horizon only
    hs = _sweep(ctx, "i", X, Ns)
    dev = relative_deviations(hs, *_box(ctx))
    t1["i"] = {**base, "N_min": N_i, "deviation": dev[N_i], "closed_loops": len(X), "steps": _steps(ctx),
               "closed_loops_feasible": all(hs.sample(N_i, k)["success"] for k in range(len(X))),
               "deviation_by_N": {str(k): v for k, v in dev.items()}}


def _x0_cl(ctx) -> np.ndarray:
    from ..loops.sweep import sobol_states

    lo, hi = _box(ctx)
    return sobol_states(ctx.prob, ctx.settings.n_states, seed=ctx.settings.seed, lb=lo, ub=hi)


def stage_closed_loops_ii(ctx: StudyContext) -> None:
    from ..loops.sweep import fit_exponential

    st = ctx.settings
    X0 = _x0_cl(ctx)
    hs = _sweep(ctx, "ii", X0, st.N_ii)
    dev = relative_deviations(hs, *_box(ctx))
    fit = fit_quality(fit_exponential(list(dev), list(dev.values())), dev)
    ctx.rep.setdefault("table1", {})["ii"] = {
        "deviations": [{"N": N, "rho": dev[N], "unsettled": unsettled(hs, N)} for N in sorted(dev)], "fit": fit,
        "threshold": st.rho_ii,
        "N_min": minimal_horizon_of(dev, st.rho_ii), "states": len(X0),
        "feasible_states": int(hs.feasible_states().size),
        "steps": _steps(ctx)}


def stage_closed_loops_iii(ctx: StudyContext) -> None:
    st = ctx.settings
    X0 = _x0_cl(ctx)
    hs = _sweep(ctx, "iii", X0, st.N_iii)
    dev = relative_deviations(hs, *_box(ctx))
    N_min = minimal_horizon_of(dev, st.rho)
    row = {"N_min": N_min, "deviation": None if N_min is None else dev[N_min], "rho": st.rho,
           "states": len(X0), "feasible_states": int(hs.feasible_states().size), "steps": _steps(ctx),
           "deviation_by_N": {str(k): v for k, v in dev.items()}}
    if N_min is None:
        Nl = max(dev)
        r = ctx.rep.get("closed_loop_length", {}).get("slowest_mode")
        row["reason"] = (f"no N in {min(dev)}..{Nl} reaches ρ = {st.rho:.0e}: at N = {Nl} the deviation after "
                         f"{_steps(ctx)} steps is {dev[Nl]:.2g}"
                         + (f" (slowest LQ closed-loop mode |λ| = {r:.3g})" if r is not None and np.isfinite(r)
                            else ""))
    ctx.rep.setdefault("table1", {})["iii"] = row
