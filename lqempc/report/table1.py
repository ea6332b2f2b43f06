"""Table 1 of a report: the minimal stabilizing horizons of the three schemes, and what they mean.

The definitions are those of :mod:`lqempc.study.table1`; every count and
number comes from the same report entries as the tolerance table and the
figures.
"""

from __future__ import annotations

import numpy as np

from .format import num, plural, table

__all__ = ["PAPER", "table1_markdown", "table1_section"]

#: the paper's reported values (Section 4, Table 1)
PAPER = {
    "x_bar": [0.5, 0.5], "u_bar": [12.0], "lam_bar": [-100.0, -200.0],
    "table1": {"i": {"N_min": 7, "deviation": 0.0},
               "ii": {"N_min": 1, "fit": {"c": 7.6e-2, "a": 0.29}},
               "iii": {"N_min": 1, "deviation": 0.0}},
}

NC = "not computed"
_KIND = {"grid": "grid", "sobol": "Sobol", "reachable": "reachable-set"}


def _row_i(i: dict) -> tuple:
    if not i:
        return NC, NC
    kind = _KIND.get(i.get("sampling", "grid"), i.get("sampling", ""))
    feas = f"{i.get('feasible_states', 0)} of {plural(i.get('sampled_states', 0), kind + ' state')}"
    if i.get("N_min") is None:
        return f"— (x̄ reached from none of the {feas}, tol {i['tol']:.0e} of each state's range)", "—"
    loops = i.get("closed_loops", 0)
    return (f"{i['N_min']} (tol {i['tol']:.0e} of each state's range: the largest minimal time over the {feas} "
            "that reach x̄; "
            f"closed loops from the {plural(loops, 'hardest state')})", num(i.get("deviation")))


def fit_text(fit: dict) -> str:
    c, a = fit.get("c"), fit.get("a")
    if c is None or not np.isfinite(c):
        return "no fit (fewer than two positive finite ρ)"
    s = f"ρ(N) ≈ {num(c)}·e^({'−' if a >= 0 else '+'}{num(abs(a))}N)" + (" (grows with N)" if a < 0 else "")
    if fit.get("misses"):
        s += f"; the fit misses its points by up to {num(fit['max_ratio'], 2)}×"
    return s


def _infeasible(row: dict) -> str:
    """``"; infeasible from 1 of 2 states"`` where some closed loops' first OCPs failed at every N."""
    n, f = row.get("states"), row.get("feasible_states")
    if n is None or f is None or f >= n:
        return ""
    return f"; the OCP is infeasible from {n - f} of {plural(n, 'initial state')} at every N tried"


def _row_ii(ii: dict) -> tuple:
    if not ii:
        return NC, NC
    th, Ns = ii.get("threshold", 0.1), [d["N"] for d in ii.get("deviations", [])]
    if ii.get("N_min") is None:
        first = (f"none for N ≤ {max(Ns)} (ρ(N) > {num(th)} of the state box at N = {max(Ns)}{_infeasible(ii)})"
                 if Ns else "none: no horizon tried")
    else:
        first = f"N ≥ {ii['N_min']} (ρ(N) ≤ {num(th)} of the state box from N = {ii['N_min']} on{_infeasible(ii)})"
    return first, fit_text(ii.get("fit", {}))


def _row_iii(iii: dict) -> tuple:
    if not iii:
        return NC, NC
    if iii.get("N_min") is None:
        Ns = sorted(int(k) for k in iii.get("deviation_by_N", {}))
        tried = f"none for N ≤ {Ns[-1]}" if Ns else "none"
        return f"{tried} ({iii.get('reason', 'no N of the sweep reaches ρ')}{_infeasible(iii)})", "—"
    return f"{iii['N_min']} (ρ = {iii['rho']:.0e}{_infeasible(iii)})", num(iii.get("deviation"))


def table1_markdown(rep: dict, paper: bool) -> str:
    """The Table 1 part of ``report.md`` (a cell says "not computed" where a stage failed)."""
    t = rep.get("table1", {})
    head = ["EMPC scheme", "minimal stabilizing N (lqempc)", "eventual deviation (lqempc)"]
    paper_cells = {"i": ["7", "0"], "ii": ["N ≥ 1", "< 7.6e-2·e^(−0.29N)"], "iii": ["1", "0"]}
    names = {"i": "(i) V_f = 0, X_f = {x̄}", "ii": "(ii) V_f = 0, X_f = R^nx", "iii": "(iii) V_f = λ̄ᵀx, X_f = R^nx"}
    rows = []
    for s, fn in (("i", _row_i), ("ii", _row_ii), ("iii", _row_iii)):
        rows.append([names[s], *fn(t.get(s))] + (paper_cells[s] if paper else []))
    return "\n".join(table(head + (["paper: N", "paper: deviation"] if paper else []), rows))


def _meaning(rep: dict) -> list[str]:
    t = rep.get("table1", {})
    th = t.get("ii", {}).get("threshold", rep.get("settings", {}).get("rho_ii", 0.1))
    cl = rep.get("closed_loop_length", {})
    L = ["What the rows mean: a deviation is |S⁻¹(x̂_T − x̄)|₂ at the end of a closed loop, S = diag(hi − lo) with "
         "[lo, hi] the state box (a number without units), the worst over the feasible closed loops. (i): the largest number of "
         "steps needed to reach x̄ over the sampled states that can reach it. (ii): the smallest N from which the "
         f"deviation stays within {num(th)} of the state box for every larger N of the sweep (practical stability). "
         "(iii): the smallest N from which the deviation is below ρ for every larger N of the sweep."]
    if cl:
        r = cl.get("slowest_mode")
        L[0] += f" Closed loops ran up to {cl['steps']} steps, stopping early at a fixed point"
        if cl.get("accelerated"):
            L[0] += (f" (a step moving each state by at most {cl.get('fixed_point_tol', 1e-10):.0e} of its range), "
                     "reached by "
                     "Steffensen's acceleration where a loop converges along real modes (its limit extrapolated, "
                     "then verified by that step: lqempc.core.fixed_point)")
        if r is not None and np.isfinite(r) and 0 < r < 1:
            need = int(np.ceil(np.log(cl["rho"]) / np.log(r)))
            L[0] += (f"; the slowest mode of the LQ closed loop (|λ| = {num(r)}) takes about {need} steps to bring a "
                     f"box-sized deviation below ρ = {cl['rho']:.0e}")
        L[0] += "."
    return L + [""]


def _dissipativity_note(rep: dict) -> list[str]:
    chk = rep.get("assumptions", {})
    loc = chk.get("local_strict_dissipativity", {}).get("holds")
    if loc is True or not chk:
        return []
    word = "not strictly dissipative" if loc is False else "not shown strictly dissipative"
    return [f"**Note.** The model is {word} at (x̄, ū) (local_strict_dissipativity: "
            f"{'no' if loc is False else 'undecided'}): no theorem of the paper backs these horizons; they are what "
            "the sampled closed loops did.", ""]


def _rho_table(rep: dict, paper: bool) -> list[str]:
    ii = rep.get("table1", {}).get("ii")
    if not ii:
        return []
    d = ii["deviations"]
    L = [f"Scheme (ii), eventual deviation ρ(N) over the {ii.get('feasible_states', '?')} feasible of "
         f"{plural(ii.get('states', 0), 'sampled state')}:", ""]
    rows = [["ρ(N)"] + [num(x["rho"]) for x in d]]
    fit = ii.get("fit", {})
    if fit.get("c") is not None and np.isfinite(fit["c"]):
        rows.append(["fit"] + [num(fit["c"] * np.exp(-fit["a"] * x["N"])) for x in d])
    if paper:
        rows.append(["paper 7.6e-2·e^(−0.29N)"] + [num(7.6e-2 * np.exp(-0.29 * x["N"])) for x in d])
    L += table(["N"] + [str(x["N"]) for x in d], rows) + [""]
    if fit.get("misses"):
        L += [f"**Warning.** The fit misses its points by up to {num(fit['max_ratio'], 2)}× (more than 2×): "
              "ρ(N) does not decay exponentially in N over this sweep.", ""]
    loose = [f"N = {x['N']} ({x['unsettled']})" for x in d if x.get("unsettled")]
    if loose:
        L += [f"Closed loops that never settled at a fixed point (they cycle, or had not converged), counted per N: "
              f"{', '.join(loose)}; their ρ is the envelope of their last 12 states, not the state they ended in.",
              ""]
    return L


def _tolerance_table(rep: dict, not_computed: str) -> list[str]:
    if "min_time_tolerance" not in rep:
        return [not_computed, ""]
    samp = rep.get("sampling", {})
    kind = _KIND.get(samp.get("kind", "grid"), samp.get("kind"))
    L = [f"Scheme (i), how the reachability tolerance decides the answer ({kind} sample of "
         f"{samp.get('count', '?')} initial states; {samp.get('note', 'state box')}):", ""]
    rows = [[f"{d['tol']:.0e}", f"{d['feasible']} of {d['of']}", num(d["N_max_feasible"]),
             num(d.get("proved_unreachable"))] for d in rep["min_time_tolerance"]]
    L += table(["tol on max_i |x_N,i − x̄_i| / range_i", "feasible states", "largest N over feasible states",
                "proved out of reach without an NLP"], rows) + [""]
    return L + _planes_note(rep.get("invariant_planes"))


def _planes_note(cert) -> list[str]:
    """What the invariant-plane certificate (:func:`lqempc.analysis.invariant_planes`) proved, or why it declined."""
    if not cert:
        return []
    if cert["planes"]:
        names = ", ".join(f"`{p}`" for p in cert["planes"])
        return [f"The hyperplane {names} of an uncontrollable mode is invariant under f, and so is its "
                "complement (proved exactly; `lqempc.analysis.invariant_planes`): from a state off it, the distance to x̄ "
                "after N steps is bounded below in closed form. The last column counts the states that bound "
                "settles for every N ≤ N_max; the rest were decided by phase-1 problems.", ""]
    if cert["declined"]:
        return ["No invariant hyperplane was proved (" + "; ".join(cert["declined"]) + "): every state was "
                "decided by phase-1 problems.", ""]
    return []


def table1_section(rep: dict, paper: bool, not_computed) -> list[str]:
    L = ["## Table 1: minimal stabilizing horizon", "", table1_markdown(rep, paper), ""]
    L += _meaning(rep) + _dissipativity_note(rep) + _rho_table(rep, paper)
    L += _tolerance_table(rep, not_computed(rep, "min-time (i)"))
    for name, cap in (("fig1_left", "Figure 1 left"), ("fig1_right", "Figure 1 right")):
        if name in rep.get("figures", {}):
            L += [f"![{cap}]({name}.png)", ""]
    return L
