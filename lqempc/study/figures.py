"""The study's figures, drawn from the report's data (so a resumed study can draw them too)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from .. import plotting

__all__ = ["study_figures"]


def _arr(v) -> np.ndarray:
    return np.array([[np.nan if e is None else e for e in row] if isinstance(row, list) else
                     (np.nan if row is None else row) for row in v], float)


def reach_count(rep: dict, tol: float) -> int:
    """How many sampled states reach ``x̄`` at the study tolerance, as Table 1 counts them.

    Table 1's ``feasible_states`` of scheme (i) where that row exists, else
    the tolerance table's entry at ``tol``, else the min-time results with a
    finite ``N``: one number, from the min-time stage, for the report and
    the title of Figure 1 left.

    Examples
    --------
    >>> reach_count({"min_time": [{"x0": [0.0], "N": 2}, {"x0": [1.0], "N": None}]}, 1e-6)
    1
    """
    i = rep.get("table1", {}).get("i", {})
    if i.get("feasible_states") is not None:
        return int(i["feasible_states"])
    for d in rep.get("min_time_tolerance", []):
        if d.get("tol") == tol:
            return int(d["feasible"])
    return sum(d["N"] is not None for d in rep["min_time"])


def _fig1_left(ctx, out):
    rep, prob = ctx.rep, ctx.prob
    mt = rep["min_time"]
    samp = rep.get("sampling", {})
    desc = f"{samp.get('kind', '')}, {samp.get('count', len(mt))} states"
    return plotting.plot_min_time([d["x0"] for d in mt], [d["N"] for d in mt], ctx.settings.tol,
                                  ctx.settings.N_max, ctx.ss.x, labels=prob.x_names, sampling=desc,
                                  n_reach=reach_count(rep, ctx.settings.tol))


def _fig1_right(ctx, out):
    ii = ctx.rep["table1"]["ii"]
    return plotting.plot_deviation_fit([d["N"] for d in ii["deviations"]],
                                       [np.nan if d["rho"] is None else d["rho"] for d in ii["deviations"]],
                                       ii["fit"], paper=(7.6e-2, 0.29) if ctx.paper else None)


def _adjoints(ctx, out):
    inv = ctx.rep["invariance"]
    res = {s: SimpleNamespace(lam=_arr(d["lam"]), u=_arr(d["u"]), lam_canonical=_arr(d["lam_canonical"]))
           for s, d in inv.items()}
    for r in res.values():  # the canonical λ differs from the raw one only in scheme (i)
        if np.allclose(r.lam, r.lam_canonical, equal_nan=True):
            r.lam_canonical = r.lam
    basis = ctx.rep.get("assumptions", {}).get("adjoint_observable", {}).get("data", {}).get(
        "unobservable_basis", [])
    note = ("scheme (i): λ is unique only modulo the unobservable subspace of (Aᵀ, Bᵀ), spanned by "
            f"{', '.join(str(np.round(v, 3).tolist()) for v in np.asarray(basis))}; shown is the representative "
            "whose component there equals λ̄'s") if len(basis) else ""
    return plotting.plot_adjoints(res, ctx.ss.lam, ctx.ss.u, note=note, x_names=ctx.prob.x_names,
                                  u_names=ctx.prob.u_names)


def _lq_errors(ctx, out):
    comps, left = [], {}
    for s, d in ctx.rep["lq_vs_nl"].items():
        if "not_computed" in d:
            left[s] = d["not_computed"].split(":")[0]
            continue
        errors = {k: np.array([np.nan if e is None else e for e in v], float) for k, v in d["errors"].items()}
        outcome = d.get("outcome")
        if outcome == "exact":
            left[s] = f"exact: errors at solver accuracy (largest {d['max_error']:.1e})"
            continue
        if outcome == "not computed" or not any(np.isfinite(e).any() for e in errors.values()):
            left[s] = f"not computed: {d['failures']} failed solves"
            continue
        comps.append(SimpleNamespace(scheme=s, errors=errors, N=d["N"], radii=np.asarray(d["radii"], float),
                                     order={k: np.nan if v is None else v for k, v in d["order"].items()},
                                     unobservable_basis=np.ones((1, 1)) if d["mod_unobservable"] else None))
    return plotting.plot_lq_errors(comps, left_out=left)


def _lq_trajectory_data(ctx) -> tuple:
    """``(x̂, nonlinear solution, LQ solution)`` of scheme (iii) at the study's N, solved where the solvers are
    cached (the study's process), so that the figure's worker only draws."""
    from ..lq.approximation import linearize
    from ..ocp.solver import ocp_solver
    from ..lq.qp.solver import lq_solver

    prob, ss, st = ctx.prob, ctx.ss, ctx.settings
    lo, hi = prob.finite_box()
    span = np.where(np.isfinite(hi[:prob.nx] - lo[:prob.nx]), hi[:prob.nx] - lo[:prob.nx], 1.0)
    x_tr = np.clip(ss.x + 0.15 * span * np.array([1.0] + [-1.0] * (prob.nx - 1)), prob.x_lb, prob.x_ub)
    lqs = lq_solver(linearize(prob, ss), st.N, "iii", method="clarabel").solve(x_tr)
    nl = ocp_solver(prob, st.N, "iii", steady_state=ss).solve(x_tr)
    return x_tr, nl, lqs


def _lq_trajectories(ctx, out):
    prob, ss, st = ctx.prob, ctx.ss, ctx.settings
    x_tr, nl, lqs = ctx.data if getattr(ctx, "data", None) is not None else _lq_trajectory_data(ctx)
    if not (lqs.success and nl.success):
        raise RuntimeError(f"a solve failed (LQ: {lqs.status}, nonlinear: {nl.status})")
    return plotting.plot_lq_trajectories(nl, lqs, ss.x, ss.u, ss.lam,
                                         title=rf"scheme (iii), N = {st.N}, $\hat x$ = {np.round(x_tr, 3).tolist()}",
                                         x_names=prob.x_names, u_names=prob.u_names)


FIGURES = (("fig1_left", _fig1_left, ("min_time",)), ("fig1_right", _fig1_right, ("table1",)),
           ("adjoints", _adjoints, ("invariance",)), ("lq_errors", _lq_errors, ("lq_vs_nl",)),
           ("lq_trajectories", _lq_trajectories, ()))


def _draw(payload: dict) -> tuple:
    """One figure as PNG bytes, ``(name, png, None)`` or ``(name, None, reason)``; runs in a worker process
    (or inline) from the report's data, so a cluster's workers need no access to the study folder."""
    import io

    from ..loops.parallel import worker_model

    plt = plotting._plt()
    name = payload["name"]
    ctx = SimpleNamespace(rep=payload["rep"], ss=payload["ss"], settings=payload["settings"],
                          paper=payload["paper"], prob=worker_model(payload["model"], payload["model_key"]),
                          data=payload.get("data"))
    try:
        fig = dict((n, fn) for n, fn, _ in FIGURES)[name](ctx, None)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        return name, buf.getvalue(), None
    except Exception as exc:  # one failed figure does not stop the others
        return name, None, f"{type(exc).__name__}: {exc}"


def study_figures(ctx) -> tuple[dict, dict]:
    """Draw every figure whose data is in the report; returns ``(drawn, not_drawn)``.

    ``drawn`` maps a name to its PNG file in ``ctx.out``; ``not_drawn`` maps
    a name to the reason (missing data or the error).  The figures are drawn
    on the study's executor, side by side (1.9 s one after the other for the
    paper's reactor, matplotlib's import included), and written here.
    """
    from ..loops.parallel import model_payload, run_tasks

    drawn, failed, todo = {}, {}, []
    for name, fn, needs in FIGURES:
        missing = [k for k in needs if k not in ctx.rep]
        if name == "fig1_right" and "ii" not in ctx.rep.get("table1", {}):
            missing.append("table1.ii")
        if missing:
            failed[name] = f"no data ({', '.join(missing)} not computed)"
        else:
            todo.append(name)
    model, key = model_payload(ctx.prob)
    payloads = [{"name": n, "rep": ctx.rep, "ss": ctx.ss, "settings": ctx.settings, "paper": ctx.paper,
                 "model": model, "model_key": key} for n in sorted(todo, key=_COST.get, reverse=True)]
    for p in payloads:
        if p["name"] == "lq_trajectories":
            try:
                p["data"] = _lq_trajectory_data(ctx)
            except Exception as exc:  # recorded as that figure's failure; the others are drawn
                failed["lq_trajectories"] = f"{type(exc).__name__}: {exc}"
    payloads = [p for p in payloads if p["name"] not in failed]

    def record(r: tuple) -> None:
        name, png, why = r
        if png is None:
            failed[name] = why
        else:
            (ctx.out / f"{name}.png").write_bytes(png)
            drawn[name] = f"{name}.png"

    try:
        run_tasks(_draw, payloads, record, executor=getattr(ctx, "executor", None), quiet=True,
                  serial=getattr(ctx, "executor", None) is None)
    except Exception:  # the executor failed (a worker died, a cluster went away): the rest drawn here
        for p in payloads:
            if p["name"] not in drawn and p["name"] not in failed:
                record(_draw(p))
    return {n: drawn[n] for n, _, _ in FIGURES if n in drawn}, failed


#: seconds each figure took for the paper's reactor (the longest are sent first)
_COST = {"lq_errors": 0.45, "fig1_left": 0.4, "adjoints": 0.3, "lq_trajectories": 0.3, "fig1_right": 0.2}
