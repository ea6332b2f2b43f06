"""Initial states of a study: the state box, a grid or Sobol points in it, and scheme (i)'s reachable set."""

from __future__ import annotations

import numpy as np

from ..model.problem import EconomicOCP

__all__ = ["state_box", "box_states", "study_states", "min_time_states"]


def state_box(prob: EconomicOCP, x_bar: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """The sampling box of the states: bounds, the model's ``sample_box``, else ``x̄ ± 1`` (said)."""
    lo, hi = prob.finite_box()
    lo, hi = lo[:prob.nx], hi[:prob.nx]
    note = "state bounds" + (" and sample box" if prob.sample_box is not None else "")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        lo = np.where(np.isfinite(lo), lo, x_bar - 1.0)
        hi = np.where(np.isfinite(hi), hi, x_bar + 1.0)
        note += "; x̄ ± 1 where a state has neither (pass --box)"
    return lo, hi, note


def box_states(prob: EconomicOCP, ss, n: int, seed: int = 0) -> np.ndarray:
    """``n`` scrambled Sobol points in :func:`state_box`."""
    from ..loops.sweep import sobol_states

    lo, hi, _ = state_box(prob, ss.x)
    return sobol_states(prob, n, seed=seed, lb=lo, ub=hi)


def study_states(ctx) -> tuple[np.ndarray, dict]:
    """Initial states over the state box: a grid up to ``nx = 2``, scrambled Sobol beyond."""
    from ..loops.sweep import grid_states, sobol_states

    prob, st = ctx.prob, ctx.settings
    lo, hi, note = state_box(prob, ctx.ss.x)
    box = [lo.tolist(), hi.tolist()]
    if prob.nx <= 2:
        n = st.grid if st.samples is None else max(2, int(round(st.samples ** (1.0 / prob.nx))))
        return grid_states(prob, n, lb=lo, ub=hi), {"kind": "grid", "per_axis": n, "count": n ** prob.nx,
                                                    "box": box, "note": note}
    n = st.samples if st.samples is not None else st.sobol
    return sobol_states(prob, n, seed=st.seed, lb=lo, ub=hi), {"kind": "sobol", "count": n, "box": box,
                                                               "note": note}


def min_time_states(ctx) -> tuple[np.ndarray, dict]:
    """Initial states of scheme (i): :func:`study_states`, or its reachable set where that is thinner.

    Where ``x_N = x̄`` is reachable (to first order, in ``N_max`` steps) only
    from a lower-dimensional set of states, points of the box miss it: the
    sample is then :func:`lqempc.reachable_states`, with the number drawn and
    kept in the description.  ``reproduce`` keeps the paper's grid.
    """
    from ..loops.reachable import reachable_basis, reachable_states

    G, desc = study_states(ctx)
    st = ctx.settings
    dim = reachable_basis(ctx.prob, ctx.lqa, st.N_max).shape[1]
    desc["reachable_dim"] = int(dim)
    if ctx.paper or dim == ctx.prob.nx:
        return G, desc
    lo, hi = np.array(desc["box"][0]), np.array(desc["box"][1])
    rs = reachable_states(ctx.prob, len(G), st.N_max, steady_state=ctx.ss, seed=st.seed, lb=lo, ub=hi)
    return rs.states, {**desc, "kind": "reachable", "count": rs.kept, "drawn": rs.sampled,
                       "note": f"{desc['note']}; {rs.note}"}
