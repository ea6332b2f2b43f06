"""The sections of ``report.md`` other than Table 1: steady state, assumptions, LQ vs NL, invariance, run."""

from __future__ import annotations

import numpy as np

from .format import num, plural, table, vec, yes_no

__all__ = ["CHECKS_EXPLAINED", "not_computed", "steady_state", "assumptions", "lq_vs_nl", "invariance", "run"]

CHECKS_EXPLAINED = (
    "What the checks mean: `multiplier_unique` — LICQ at the SOP optimum, so λ̄ is unique; "
    "`steady_state_interior` — no constraint active at (x̄, ū); `controllable`/`stabilizable` — PBH test "
    "of (A, B); `strict_complementarity` — every constraint active at (x̄, ū) has μ̄ > 0, so its critical "
    "cone is a subspace; `adjoint_observable` — (Aᵀ, Bᵀ) observable, so λ is unique and a terminal "
    "mismatch of λ moves u₀; `local_strict_dissipativity` — a symmetric quadratic storage makes the "
    "rotated Hessian W̃(P) positive definite (on the critical cone of the active rows when there are any); "
    "`sampled_strict_dissipativity` — the dissipation inequality on sampled points of Z (only sufficient: a "
    "failure there is inconclusive); `lq_ocp_convex` — the exact test: the LQ-OCP's Hessian is positive "
    "definite on its equality set (Riccati pivots), per scheme and horizon, and holds when every scheme is "
    "convex; `lq_receding_horizon_stabilizing` — per scheme: feasible, strictly convex and closed-loop spectral "
    "radius < 1, and holds when some scheme stabilizes; `lq_nl_second_order` — per scheme where the LQ-OCP is "
    "convex: LQ and nonlinear solutions differ by O(|x̂ − x̄|²) (scheme (i) on its reachable set, λ modulo the "
    "unobservable subspace), and its verdict is scheme (iii)'s.")

_SCHEMES = ("i", "ii", "iii")


def not_computed(rep: dict, *stages: str) -> str:
    rec = rep.get("stages", {})
    for s in stages:
        r = rec.get(s, {})
        if r.get("status") != "done":
            why = r.get("reason", {})
            return f"*Not computed* ({s}): {why.get('type', 'not run')}: {why.get('message', 'the run stopped before it')}."
    return "*Not computed.*"


def steady_state(rep, paper):
    ss = rep.get("steady_state")
    L = ["## Steady state", ""]
    if not ss or not ss.get("success"):
        return L + [not_computed(rep, "steady state"), ""]
    xn, un = rep.get("names", {}).get("x"), rep.get("names", {}).get("u")
    rows = [[f"x̄ = ({', '.join(xn)})" if xn else "x̄", vec(ss["x"], 6)],
            [f"ū = ({', '.join(un)})" if un else "ū", vec(ss["u"], 6)],
            ["λ̄", vec(ss["lam"], 6)]]
    if paper:
        from .table1 import PAPER

        for r, k in zip(rows, ("x_bar", "u_bar", "lam_bar")):
            r.append(vec(PAPER[k], 6))
    L += table(["quantity", "lqempc"] + (["paper"] if paper else []), rows)
    L += ["", f"Steady-state solve: {ss.get('message', '')}.", ""]
    if "lq" in rep:
        L += [f"Eigenvalues of the Lagrangian Hessian W: {vec(rep['lq']['W_eigenvalues'], 4)}.", ""]
    return L


def _scheme_verdict(name: str, d: dict, N):
    """The per-scheme verdict of a per-scheme check (True, False or None)."""
    if name == "lq_ocp_convex":
        return N in d.get("strictly_convex", []) if "strictly_convex" in d else None
    if name == "lq_receding_horizon_stabilizing":
        return d.get("stabilizing")
    if name == "lq_nl_second_order":
        return d.get("holds") if d.get("defined") else None
    return d.get("holds")


def assumptions(rep, paper):
    L = ["## Assumptions", ""]
    if "assumptions" not in rep:
        return L + [not_computed(rep, "assumptions"), ""]
    checks = dict(rep["assumptions"])
    if "lq_nl_second_order" not in checks:
        checks["lq_nl_second_order"] = {"assumption": "3(iii)", "holds": None,
                                        "detail": "not computed (the LQ vs NL stage did not run)"}
    single = [[k, c["assumption"], yes_no(c["holds"]), c["detail"]] for k, c in checks.items()
              if "per_scheme" not in c.get("data", {})]
    per = [[k, c["assumption"]] + [yes_no(_scheme_verdict(k, c["data"]["per_scheme"].get(s, {}), c["data"].get("N")))
                                   for s in _SCHEMES] + [yes_no(c["holds"]), c["detail"]]
           for k, c in checks.items() if "per_scheme" in c.get("data", {})]
    L += table(["check", "paper", "holds", "detail"], single) + [""]
    if per:
        L += ["Checks decided per scheme (N = the horizon of the checks):", ""]
        L += table(["check", "paper", "(i)", "(ii)", "(iii)", "verdict", "detail"], per) + [""]
    return L + [CHECKS_EXPLAINED, ""]


def lq_vs_nl(rep, paper):
    L = ["## LQ versus nonlinear OCP (Assumption 3(iii))", ""]
    if "lq_vs_nl" not in rep:
        return L + [not_computed(rep, "LQ vs NL"), ""]
    rows = []
    for s, d in rep["lq_vs_nl"].items():
        if "not_computed" in d:
            rows.append([f"({s})", f"not computed: {d['not_computed']}", "", "", "", "", ""])
            continue
        o, oc = d["order"], d.get("outcomes", {})
        slope = lambda k: num(o[k], 3) if o.get(k) is not None and np.isfinite(o[k]) else oc.get(k, "—")
        out = d.get("described", d.get("outcome", ""))
        if d.get("outcome") == "exact" and d.get("max_error") is not None:
            out += f" (largest scaled error {num(d['max_error'], 2)})"
        lam = " (mod unobservable)" if d.get("mod_unobservable") else ""
        rows.append([f"({s})", out, slope("x"), slope("u"), slope("lam") + lam, d.get("solves", "—"), d["failures"]])
    L += table(["scheme", "outcome", "order x", "order u", "order λ", "nonlinear solves", "failed solves"], rows)
    ex_i = rep["lq_vs_nl"].get("i", {}).get("excluded") or {}
    if ex_i.get("count"):
        L += ["", f"Scheme (i): {ex_i['reason']}; λ is compared modulo the unobservable subspace of (Aᵀ, Bᵀ)."]
    L += [""]
    for name, cap in (("lq_errors", "LQ vs nonlinear errors"), ("lq_trajectories", "LQ and nonlinear trajectories")):
        if name in rep.get("figures", {}):
            L += [f"![{cap}]({name}.png)", ""]
    return L


def invariance(rep, paper):
    L = ["## Invariance of x̄ and the adjoint", ""]
    if "invariance" not in rep:
        return L + [not_computed(rep, "invariance"), ""]
    rows = [[f"({s})", vec(d["u0"], 6), vec(d["lam0_canonical"], 4), yes_no(d["invariant"]), num(d["lam0_error"]),
             num(d["lam0_error_observable"]), yes_no(d["predicted_invariant"]), d.get("prediction", "—"),
             yes_no(d["agrees"])] for s, d in rep["invariance"].items()]
    L += table(["scheme", "u₀", "λ₀ (canonical)", "invariant", "|λ₀ − λ̄|", "observable part", "LQ prediction",
                "predicted by", "agree"], rows)
    L += ["", "The LQ prediction solves the LQ-OCP (its linearized constraints included) from x̂ = x̄ and asks "
              "whether Δu₀ = 0; where that LQ-OCP has no solution, the unconstrained condition on the terminal "
              "mismatch δ = λ_N − λ̄ decides (\"observable mismatch\")."]
    est = rep.get("lambda_from_turnpike")
    if est:
        L += ["", "λ̄ estimated without the SOP, as λ_{N/2} of scheme (ii):", ""]
        L += table(["N"] + [str(n) for n in est["N"]], [["|λ_{N/2} − λ̄|"] + [num(v) for v in est["lam_error"]]])
    L += [""]
    if "adjoints" in rep.get("figures", {}):
        L += ["![Adjoints from x̄](adjoints.png)", ""]
    return L


def periodic(rep, paper):
    """The "Periodic operation" section (:func:`lqempc.periodic_markdown`)."""
    from ..periodic import periodic_markdown

    if "periodic" not in rep:
        return ["## Periodic operation", "", not_computed(rep, "periodic operation"), ""]
    return periodic_markdown(rep["periodic"], figure=rep["periodic"].get("figure"))


def run(rep, paper):
    rows = []
    for name, r in rep.get("stages", {}).items():
        why = r.get("reason", {})
        rows.append([name, r.get("status"), num(r.get("time_s")),
                     (why.get("type", "") + ": " + why.get("message", "")) if why else ""])
    L = ["## Run", ""] + table(["stage", "status", "time [s]", "reason"], rows)
    nd = rep.get("figures_not_drawn") or {}
    if nd:
        L += ["", "Figures not drawn: " + "; ".join(f"{k} ({v})" for k, v in nd.items()) + "."]
    w = rep.get("solver_warnings", {})
    if w.get("warnings"):
        L += ["", f"{plural(w['warnings'], 'CasADi warning')} silenced in this process (rerun with `--verbose` "
                  "to see them)."]
    sized = rep.get("settings", {}).get("sized")
    if sized:
        L += ["", f"Settings sized to the model: {sized}."]
    L += ["", f"Total {num(rep.get('timing', {}).get('total_s'))} s; settings and versions are in report.json.", ""]
    return L
