"""The report's sections for the paper's outlook: "Feasible sets" and "Closed-loop performance"."""

from __future__ import annotations

from ..core.markdown import num, table
from .sections import not_computed

__all__ = ["feasible_sets", "performance"]

#: what the regret of each scheme holds, whatever the model
WHAT = {"i": "reaches x̄ exactly at the end of every horizon",
        "ii": "has no terminal ingredient and may settle at an offset from x̄",
        "iii": "prices the end state by λ̄"}


def _sentences(summ: list) -> list:
    """One sentence per scheme, read from the numbers: how its worst regret changes with N, and at how many
    horizons it is the smallest of the three."""
    Ns = sorted({r["N"] for r in summ})
    worst = {(r["scheme"], r["N"]): r["worst"] for r in summ if r["count"]}
    out = []
    for s in ("i", "ii", "iii"):
        mine = [(N, worst[(s, N)]) for N in Ns if (s, N) in worst]
        if not mine:
            out.append(f"({s}) {WHAT[s]}: no closed loop of it was feasible over the horizons tried.")
            continue
        best = sum(1 for N, v in mine if all(v <= worst[(o, N)] + 1e-12 for o in ("i", "ii", "iii")
                                             if (o, N) in worst))
        (N0, v0), (N1, v1) = mine[0], mine[-1]
        trend = "falls" if v1 < v0 else "does not fall"
        out.append(f"({s}) {WHAT[s]}: its worst regret {trend} from {num(v0)} at N = {N0} to {num(v1)} at "
                   f"N = {N1}, the smallest of the three schemes at {best} of {len(mine)} horizons.")
    return out


def feasible_sets(rep: dict, paper: bool) -> list:
    if "feasible_sets" not in rep:
        return ["## Feasible sets", "", not_computed(rep, "feasible sets"), ""]
    d = rep["feasible_sets"]
    L = ["## Feasible sets", "",
         "The LQ approximation's feasible sets, exact (polyhedra by projection, lqempc.outlook.feasible), as the "
         "share of the state box they cover; a set of lower dimension covers 0 of it.", ""]
    Ns = d["N"]
    rows = [["(i), LQ"] + [f"{num(v)} (dim {k})" if k < len(d["box"][0]) else num(v)
                           for v, k in zip(d["i"]["volume_fraction"], d["i"]["dimension"])],
            ["(ii)/(iii), LQ"] + [num(v) for v in d["ii_iii"]["volume_fraction"]]]
    if "i_sampled" in d:
        s = d["i_sampled"]
        rows.append([f"(i), nonlinear (min-time map, {s['of']} states)"] + [f"{k}/{s['of']}" for k in s["feasible"]])
    L += table(["N"] + [str(n) for n in Ns], rows)
    k = d["kernel"]
    L += ["", f"Viability kernel (the largest set from which the constraints can be kept for ever): {k['detail']}; "
              f"it covers {num(k['volume_fraction'])} of the state box."]
    if "outside_kernel" in d:
        o = d["outside_kernel"]
        L += [f"Of the {o['of']} sampled states, {o['count']} lie in the (ii)/(iii) set at N = {o['N']} but outside "
              "the kernel (states whose OCP is feasible now and infeasible at a later step)."]
    nx, dims = len(d["box"][0]), d["i"]["dimension"]
    if max(dims) < nx:
        L += ["", "Scheme (i)'s sets are lower-dimensional at every N: x_N = x̄ is reachable only from an affine "
                  "subspace of states through x̄ (an uncontrollable mode of (A, B) that does not vanish in N steps)."]
    elif min(dims) < nx:
        k = max(N for N, m in zip(d["N"], dims) if m < nx)
        L += ["", f"Scheme (i)'s sets are lower-dimensional up to N = {k}: so few steps of the inputs reach x̄ "
                  "only from a subspace of states of that dimension."]
    if d.get("figure"):
        L += ["", f"![Feasible sets]({d['figure']})"]
    return L + [""]


def performance(rep: dict, paper: bool) -> list:
    if "performance" not in rep:
        return ["## Closed-loop performance", "", not_computed(rep, "closed-loop performance"), ""]
    d = rep["performance"]
    L = ["## Closed-loop performance", "",
         f"Regret of each closed loop over T = {d['T']} steps: its transient cost Σ(ℓ(x_k, u_k) − ℓ(x̄, ū)) plus "
         f"λ̄ᵀ(x_T − x̄), minus the benchmark, {d['benchmark']}. It is ≥ 0 up to the solvers' tolerance; mean and "
         f"worst over the initial states ({d.get('initial_states', 'the study’s closed-loop states')}; cost units).",
         ""]
    summ = d["summary"]
    Ns = sorted({r["N"] for r in summ})
    cell = {(r["scheme"], r["N"]): r for r in summ}
    rows = []
    for s in ("i", "ii", "iii"):
        row = [f"({s})"]
        for N in Ns:
            r = cell.get((s, N))
            row.append("—" if r is None or not r["count"] else
                       f"{num(r['mean'])} / {num(r['worst'])}" + (f" ({r['count']} of {r['of']})"
                                                                  if r["count"] < r["of"] else ""))
        rows.append(row)
    L += table(["scheme: mean / worst regret, N ="] + [str(n) for n in Ns], rows)
    bad = [r for r in d["rows"] if r["status"] == "benchmark not global"]
    if bad:
        L += ["", f"{len(bad)} closed loop(s) beat the benchmark beyond the tolerance: {bad[0]['note']}."]
    L += [""] + _sentences(summ)
    if d.get("figure"):
        L += ["", f"![Closed-loop regret]({d['figure']})"]
    return L + [""]
