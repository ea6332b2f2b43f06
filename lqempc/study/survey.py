"""The paper's Table 1 across many models: one row of the zoo per model.

:func:`survey` runs, for one model, the analyses the zoo page tabulates: the
optimal steady state and its active constraints, the dissipativity margin,
the exact convexity of the LQ-OCP per scheme, the LQ-versus-nonlinear outcome
per scheme, and the minimal stabilizing horizons per scheme from closed loops
(scheme (i) from the phase-1 problems, (ii) and (iii) from the eventual
deviation relative to the state box).  Each part that cannot be computed is a
recorded reason, never a crash.  :func:`survey_markdown` renders the table.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..model.problem import EconomicOCP, Scheme
from ..core.results import Result
from ..core.wording import plural

__all__ = ["ModelSurvey", "survey", "survey_markdown", "RHO_II", "RHO_III"]

#: scheme (ii): minimal N with an eventual deviation below this share of the state box (as in a report)
RHO_II = 0.1
#: scheme (iii): minimal N with an eventual deviation below this share of the state box (as in a report)
RHO_III = 1e-8


@dataclass(frozen=True)
class ModelSurvey(Result):
    """One model's row of the zoo table.

    Attributes
    ----------
    name : str
    nx, nu : int
    active : list of str
        Constraints active at the optimal steady state.
    dissipative : bool or None
        ``local_strict_dissipativity``.
    margin : float
        Its margin (scaled, :func:`lqempc.quadratic_storage`).
    controllable : bool or None
    convex : dict
        Scheme → the LQ-OCP strictly convex at ``N``.
    outcomes : dict
        Scheme → the LQ-versus-nonlinear outcome (:data:`lqempc.analysis.compare.OUTCOMES`).
    horizons : dict
        Scheme → minimal stabilizing ``N`` found (None: none up to the largest tried).  Not computed
        when a periodic orbit is cheaper than the steady state (see ``steady_state_optimal``).
    horizon_cells : dict
        Scheme → the table's cell: the horizon, or what was tried and why there is none ("none for
        N ≤ 8", "infeasible from 2 of 2 states"), with the states the OCP is infeasible from.
    steady_state_optimal : bool or None
        The check ``optimal_steady_state_operation``: False when a periodic orbit (``P = 2..12``) is
        cheaper than ``ℓ(x̄, ū)``, with its period and gain in ``notes``.
    notes : dict
        Per part, what was computed or why it was not.
    time_s : float
    """

    name: str
    nx: int
    nu: int
    active: list = field(default_factory=list)
    dissipative: Optional[bool] = None
    margin: float = float("nan")
    controllable: Optional[bool] = None
    convex: dict = field(default_factory=dict)
    outcomes: dict = field(default_factory=dict)
    horizons: dict = field(default_factory=dict)
    steady_state_optimal: Optional[bool] = None
    notes: dict = field(default_factory=dict)
    time_s: float = 0.0
    horizon_cells: dict = field(default_factory=dict)


def _part(notes: dict, key: str, fn):
    try:
        return fn()
    except Exception as exc:  # a part that cannot run is a recorded reason
        notes[key] = f"not computed: {type(exc).__name__}: {str(exc).splitlines()[0][:160] if str(exc) else ''}"
        return None


def survey(prob: EconomicOCP, *, N: int = 10, quick: bool = False, n_states: Optional[int] = None,
           seed: int = 0) -> ModelSurvey:
    """The zoo row of ``prob`` (module docstring).

    Parameters
    ----------
    prob : EconomicOCP
    N : int
        Horizon of the checks and comparisons.
    quick : bool
        Fewer initial states, horizons and closed-loop steps.
    n_states : int, optional
        Initial states of the closed loops (default 2 quick, 4 otherwise).

    Examples
    --------
    >>> import lqempc as lq
    >>> from lqempc.study.survey import survey
    >>> row = survey(lq.models.cstr(), N=5, quick=True)
    >>> row.nx, row.dissipative, row.horizons["iii"]
    (2, True, 1)
    """
    from ..analysis.assumptions import check_assumptions
    from ..steady.sop import solve_steady_state

    t0 = time.perf_counter()
    notes: dict = {}
    ss = solve_steady_state(prob)
    if not ss.success:
        return ModelSurvey(prob.name, prob.nx, prob.nu, notes={"steady state": f"not computed: {ss.status}"},
                           time_s=time.perf_counter() - t0)
    rep = _part(notes, "assumptions", lambda: check_assumptions(prob, steady_state=ss, N=N, n_samples=256))
    row = dict(name=prob.name, nx=prob.nx, nu=prob.nu)
    if rep is not None:
        lsd, conv = rep["local_strict_dissipativity"], rep["lq_ocp_convex"]
        row.update(active=[a["constraint"] for a in rep["steady_state_interior"].data.get("active", [])],
                   dissipative=lsd.holds, margin=float(lsd.data.get("margin", np.nan)),
                   controllable=rep["controllable"].holds,
                   convex={k: N in d["strictly_convex"] for k, d in conv.data.get("per_scheme", {}).items()},
                   outcomes={k: d.get("described", d.get("outcome", "not computed"))
                             for k, d in rep["lq_nl_second_order"].data.get("per_scheme", {}).items()},
                   steady_state_optimal=rep["optimal_steady_state_operation"].holds)
        wit = rep["optimal_steady_state_operation"]
        if wit.holds is False:  # Table 1's horizons to x̄ mean nothing where x̄ is not the optimal operation
            notes["optimal operation"] = f"period {wit.data['period']}, {100 * wit.data['gain']:.3g} % cheaper"
            notes["horizons"] = (f"not computed: a period-{wit.data['period']} orbit is cheaper than the steady "
                                 f"state by {100 * wit.data['gain']:.3g} %, so x̄ is not the optimal operating point "
                                 "and no closed loop of the three schemes need converge to it (see `lqempc "
                                 "analyze`'s periodic operation)")
            return ModelSurvey(**row, notes=notes, time_s=round(time.perf_counter() - t0, 2))
    row["horizons"], row["horizon_cells"] = _horizons(prob, ss, quick, n_states or (2 if quick else 4), seed, notes)
    return ModelSurvey(**row, notes=notes, time_s=round(time.perf_counter() - t0, 2))


def horizon_cell(N_min, N_max: int, feasible: int, of: int, what: str = "state") -> str:
    """A minimal-horizon cell that says what was tried where there is no number.

    Examples
    --------
    >>> horizon_cell(3, 8, 2, 2), horizon_cell(None, 2, 2, 2), horizon_cell(None, 8, 0, 2)
    ('3', 'none for N ≤ 2', 'infeasible from 2 of 2 states')
    >>> horizon_cell(1, 8, 1, 2)
    '1 (infeasible from 1 of 2 states)'
    """
    if of and not feasible:
        return f"infeasible from {of} of {plural(of, what)}"
    bad = f"infeasible from {of - feasible} of {plural(of, what)}" if feasible < of else ""
    if N_min is None:
        return f"none for N ≤ {N_max}" + (f"; {bad}" if bad else "")
    return f"{N_min}" + (f" ({bad})" if bad else "")


def _horizons(prob, ss, quick: bool, n: int, seed: int, notes: dict) -> dict:
    """Table 1's definitions (:mod:`lqempc.study.table1`) on ``n`` states of the state box; scheme (i) on
    its reachable set where that is thinner than the box."""
    from ..lq.approximation import linearize
    from . import box_states, closed_loop_steps, state_box
    from .table1 import minimal_horizon_of, relative_deviations
    from ..loops.sweep import stabilizing_horizon

    Ns = (1, 2, 3, 5, 8) if quick else tuple(range(1, 13))
    base = 80 if quick else 300
    if prob.evaluation == "compose":  # seconds per OCP solve: a bounded count, said in the notes
        n, Ns, base = 1, (1, 3, 8), 20
        notes["sized"] = (f"composed model ({prob.nx} states): 1 initial state, N in {Ns}, closed loops of at "
                          f"most {2 * base} steps")
    X0 = box_states(prob, ss, n, seed)
    lo, hi, _ = state_box(prob, ss.x)
    steps, _ = closed_loop_steps(linearize(prob, ss), RHO_III, base)
    out, cells = {}, {}
    reach = _part(notes, "i", lambda: _reach_times(prob, ss, X0, max(Ns), lo, hi, seed))
    if reach is not None:
        times, note, n = reach
        out["i"] = max(times) if times else None
        notes["i"] = f"{len(times)} of {note} reach x̄ within N = {max(Ns)}"
        cells["i"] = (str(out["i"]) if times else
                      f"x̄ not reached from {n} of {plural(n, 'state')} within N ≤ {max(Ns)}" if n else "no state sampled")
    for s, rho in (("ii", RHO_II), ("iii", RHO_III)):
        hs = _part(notes, s, lambda s=s: stabilizing_horizon(prob, s, X0, Ns, steady_state=ss, steps=steps,
                                                             serial=True, quiet=True))
        if hs is not None:
            dev = relative_deviations(hs, lo, hi)
            out[s] = minimal_horizon_of(dev, rho)
            cells[s] = horizon_cell(out[s], max(Ns), int(hs.feasible_states().size), len(X0))
            notes[s] = (f"deviation ≤ {rho:g} of the state box for N ≥ this (N tried: {', '.join(map(str, Ns))}; "
                        f"at N = {max(Ns)}: {dev[max(Ns)]:.2g} after up to {steps} steps)")
    return out, cells


def _reach_times(prob, ss, X0, N_max: int, lo, hi, seed: int) -> tuple:
    """Minimal times to reach x̄ (those that do), and what was sampled."""
    from ..loops.horizon import min_time_map
    from ..lq.approximation import linearize
    from ..loops.reachable import reachable_basis, reachable_states

    dim = reachable_basis(prob, linearize(prob, ss), N_max).shape[1]
    what = f"{len(X0)} box states"
    if dim < prob.nx:
        rs = reachable_states(prob, len(X0), N_max, steady_state=ss, seed=seed, lb=lo, ub=hi)
        X0, what = rs.states, f"{rs.kept} states of the reachable set ({rs.sampled} drawn)"
    mt = min_time_map(prob, X0, N_max, steady_state=ss, serial=True) if len(X0) else []
    return [r.N for r in mt if r.N is not None], what, len(X0)


def _cell(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "—" if not np.isfinite(v) else f"{v:.3g}"
    return str(v)


def survey_markdown(rows: list) -> str:
    """The zoo table (Markdown): one row per :class:`ModelSurvey`."""
    head = ("| model | nx | nu | active at x̄ | controllable | dissipative (margin) | steady state optimal "
            "| LQ-OCP convex (i/ii/iii) | LQ vs NL (i/ii/iii) | minimal N (i/ii/iii) | time [s] |")
    L = [head, "|" + "---|" * 11]
    for r in rows:
        sch = [s.value for s in Scheme]
        L.append(f"| {r.name} | {r.nx} | {r.nu} | {', '.join(r.active) or 'none'} | {_cell(r.controllable)} | "
                 f"{_cell(r.dissipative)} ({_cell(r.margin)}) | {_optimal(r)} | "
                 f"{' / '.join(_cell(r.convex.get(s)) for s in sch)} | "
                 f"{' / '.join(r.outcomes.get(s, '—') for s in sch)} | "
                 f"{' / '.join(r.horizon_cells.get(s, _cell(r.horizons.get(s))) for s in sch) if r.horizons else 'not computed'} | "
                 f"{r.time_s:.1f} |")
    return "\n".join(L)


def _optimal(r: ModelSurvey) -> str:
    """``no (period P)`` where an orbit wins, ``yes`` only when certified, else ``not proven``."""
    if r.steady_state_optimal is False:
        return "no: " + r.notes.get("optimal operation", "a periodic orbit is cheaper")
    return {True: "yes", None: "not proven"}[r.steady_state_optimal]
