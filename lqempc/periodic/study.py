"""Periodic operation for the study and its report: one function to run, one to render.

:func:`periodic_study` runs the search (the witness), and, when an orbit beats
the steady state, its certificate, the two parts of the invariance argument,
the LQ-versus-nonlinear comparison along it and the periodic Table 1;
:func:`periodic_markdown` renders the report's "Periodic operation" section
from its ``to_dict()``.  Every part that cannot run is a recorded reason.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..model.problem import EconomicOCP
from ..core.results import Result
from ..steady.sop import SteadyState

__all__ = ["PeriodicStudy", "periodic_study", "periodic_markdown"]


@dataclass(frozen=True)
class PeriodicStudy(Result):
    """Periodic operation of one model: the witness, the orbit, its certificate, invariance and Table 1.

    Attributes
    ----------
    model : str
    periods : tuple of int
    quick : bool
    N : int
        Horizon of the invariance tests and the comparison.
    search : PeriodicSearch or None
    witness : dict
        The check ``optimal_steady_state_operation``: ``holds``, ``detail``.
    orbit : PeriodicOrbit or None
        The orbit analysed (the best one, when it beats the steady state).
    certificate, invariance, comparison, table1
        :class:`~lqempc.periodic.PeriodicCertificate`, :class:`~lqempc.periodic.PeriodicInvariance`,
        :class:`~lqempc.periodic.OrbitComparison`, :class:`~lqempc.periodic.PeriodicHorizons`
        (``None`` when no orbit beats the steady state, or the part failed: see ``notes``).
    notes : dict
        Per part, why it was not computed.
    times : dict
        Per part, its wall time in seconds.
    time_s : float

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> st = lq.periodic_study(prob, lq.solve_steady_state(prob), range(1, 4), quick=True)
    >>> st.witness["holds"], st.orbit.period, st.invariance is None
    (None, 1, True)
    >>> lq.periodic_markdown(st.to_dict())[0]
    '## Periodic operation'
    """

    model: str
    periods: tuple
    quick: bool
    N: int
    search: Optional[object]
    witness: dict
    orbit: Optional[object] = None
    certificate: Optional[object] = None
    invariance: Optional[object] = None
    comparison: Optional[object] = None
    table1: Optional[object] = None
    notes: dict = field(default_factory=dict)
    times: dict = field(default_factory=dict)
    time_s: float = 0.0


def _part(notes: dict, key: str, fn):
    t0 = time.perf_counter()
    try:
        return fn()
    except Exception as exc:  # a part that cannot run is a recorded reason, never a crash of the study
        notes[key] = f"not computed: {type(exc).__name__}: {str(exc).splitlines()[0][:200] if str(exc) else ''}"
        return None
    finally:
        notes.setdefault("_times", {})[key] = round(time.perf_counter() - t0, 2)


def _witness(prob, ss, search) -> dict:
    from ..analysis.assumptions import run_check
    from ..analysis.checks import CheckContext
    from ..lq.approximation import linearize

    chk = run_check("optimal_steady_state_operation", CheckContext(prob, ss, linearize(prob, ss), periods=search))
    return {"holds": chk.holds, "detail": chk.detail}


def periodic_study(prob: EconomicOCP, steady_state: SteadyState, periods, *, quick: bool, N: int = 10,
                   period: Optional[int] = None) -> PeriodicStudy:
    """Search for a better periodic operation and, when one exists, analyse the time-varying schemes along it.

    Parameters
    ----------
    prob : EconomicOCP
    steady_state : SteadyState
    periods : iterable of int or str
        The search (``"1:20"``, ``range(1, 21)``, …; :func:`lqempc.best_periodic_operation`).
    quick : bool
        Fewer starts, phases, horizons and closed-loop steps: Table 1 at ``N = 1, 2, N/2, N``
        (else ``1, 2, 3, 4, 6, 8, N, N + 2``), closed loops of ``3P + 10`` steps (else ``6P + 20``).
    N : int
        Horizon of the invariance tests and the largest of Table 1 (the comparison uses ``min(N, 5)``
        when quick).
    period : int, optional
        Analyse the best orbit of this period instead of the best overall (it must be among ``periods``).

    Returns
    -------
    PeriodicStudy

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]))
    >>> st = lq.periodic_study(prob, lq.solve_steady_state(prob), "1:2", quick=True, N=2)
    >>> st.witness["holds"], st.orbit.period, st.invariance.stationary, st.table1.horizons
    (False, 2, True, (1, 2))
    """
    from .compare import compare_orbit_lq_nl
    from .dissipativity import periodic_certificate
    from .horizons import periodic_horizons
    from .invariance import periodic_invariance
    from .search import as_periods, best_periodic_operation

    t0, notes = time.perf_counter(), {}
    ps = as_periods(periods)
    ss = steady_state
    search = _part(notes, "search", lambda: best_periodic_operation(prob, ps, steady_state=ss,
                                                                   n_phases=2 if quick else 4))
    times = notes.pop("_times", {})
    common = dict(model=prob.name, periods=ps, quick=quick, N=int(N), search=search, notes=notes, times=times)
    if search is None:
        return PeriodicStudy(witness={"holds": None, "detail": notes["search"]}, **common,
                             time_s=time.perf_counter() - t0)
    witness = _part(notes, "witness", lambda: _witness(prob, ss, search)) or {"holds": None,
                                                                               "detail": notes.get("witness", "")}
    orbit = search.orbit
    if period is not None:
        orbit = next((o for o in search.orbits if o.period == period and o.success), None)
        if orbit is None:
            notes["orbit"] = f"no verified orbit of period {period} among the periods searched"
    if orbit is None or not (search.beats or period is not None) or not orbit.period > 1:
        times.update(notes.pop("_times", {}))
        return PeriodicStudy(witness=witness, orbit=orbit, **common, time_s=time.perf_counter() - t0)
    P = orbit.period
    cert = _part(notes, "certificate", lambda: periodic_certificate(prob, orbit))
    phases = sorted({0, P // 3, (2 * P) // 3}) if quick else None
    inv = _part(notes, "invariance", lambda: periodic_invariance(prob, orbit, N, steady_state=ss, phases=phases,
                                                                 n_sinusoids=1 if quick else 2, certificate=cert))
    cmp = _part(notes, "comparison", lambda: compare_orbit_lq_nl(prob, orbit, min(N, 5) if quick else N, "iii",
                                                                 steady_state=ss))
    Ns = sorted({1, 2, max(1, N // 2), N}) if quick else sorted({1, 2, 3, 4, 6, 8, N, N + 2})
    tab = _part(notes, "table1", lambda: periodic_horizons(prob, orbit, horizons=Ns, steady_state=ss,
                                                           steps=3 * P + 10 if quick else 6 * P + 20))
    times.update(notes.pop("_times", {}))
    return PeriodicStudy(witness=witness, orbit=orbit, certificate=cert, invariance=inv, comparison=cmp, table1=tab,
                         **common, time_s=time.perf_counter() - t0)


# -- the report's section --------------------------------------------------------------------------------------
def _num(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "—"
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return str(v)
    return f"{float(v):.{digits}g}"


def _table(header: list, rows: list) -> list:
    from ..core.markdown import table

    return table(header, [[str(c) for c in r] for r in rows])


def _searched(s: dict) -> str:
    ps = s.get("periods", [])
    span = f"P = {ps[0]}..{ps[-1]}" if ps and ps == list(range(ps[0], ps[-1] + 1)) and len(ps) > 2 else \
        "P = " + ", ".join(map(str, ps))
    return f"{span}, {s.get('starts', 0)} starts, {s.get('successes', 0)} converged"


def _stationarity(inv: dict) -> list:
    ph = inv.get("phases", [])
    if not ph:
        return []
    nco = max(p["nco_iii"] for p in ph)
    ret = max((p["return_error"] for p in ph), default=float("nan"))
    moved = [p["phase"] for p in ph if p.get("u0_move_ii") is not None and p["u0_move_ii"] > 1e-6]
    nco2 = min(p["nco_ii"] for p in ph)
    word = "holds" if inv.get("stationary") else "**fails**"
    return [f"- **Stationarity {word}** at the {len(ph)} phases tested (N = {inv['N']}): the orbit with λ̄_k "
            f"satisfies the NCOs of periodic scheme (iii) (λ_N = λ̄_(k+N)) with residual ≤ {_num(nco, 2)}, and "
            f"solves warm-started on it return it to {_num(ret, 2)}. Under scheme (ii) the NCOs fail there "
            f"(λ_N = 0; residual ≥ {_num(nco2, 3)}) and u₀ moves at {len(moved)} of {len(ph)} phases"
            + (f" ({', '.join(map(str, moved))})" if moved else "")
            + ("." if len(moved) == len(ph) else "; an active bound holds it at " + ("the others." if moved else "each."))]


def _table1(tab: dict) -> list:
    per, Ns = tab.get("per_scheme", {}), tab.get("horizons", [])
    labels = {"i": ("(i) V_f(x) = 0", "X_f = {x̄_(k+N)}"), "ii": ("(ii) V_f(x) = 0", "X_f = R^nx"),
              "iii": ("(iii) V_f(x) = λ̄_(k+N)ᵀx", "X_f = R^nx")}
    n0 = len(tab.get("initial_states", []))
    heads = tab.get("labels") or (["from x̄", "near the orbit"] if n0 == 2 else [f"state {i}" for i in range(n0)])
    none = f"none up to {max(Ns) if Ns else '—'}"
    rows = []
    for s in ("i", "ii", "iii"):
        d = per.get(s, {})
        cells = []
        for i, n in enumerate(d.get("N_min_per_state", [])):
            j = Ns.index(n) if n in Ns else None
            dev = d["deviation_per_state"][i][j] if j is not None else None
            r = d.get("rate_per_state", [[None] * len(Ns)] * (i + 1))[i][j] if j is not None else None
            tail = f", ×{_num(r, 2)} per period" if r is not None and dev is not None and dev > d.get("tol", 0) else ""
            cells.append(f"N = {n} ({_num(dev, 2)}{tail})" if n is not None else none)
        rows.append([*labels[s], *cells, _num(d.get("tol"), 1)])
    L = _table(["EMPC", "", *[f"minimal N, {h} (eventual deviation)" for h in heads], "tolerance"], rows)
    return L + ["", f"Closed loops of up to {tab.get('steps')} steps for N in {', '.join(map(str, Ns))}, from "
                + ("the steady state x̄ and from the orbit's phase 0 moved by 1 % of the state box"
                   if n0 == 2 else f"{n0} initial states")
                + f" (starting at the phases {', '.join(map(str, tab.get('start_phases', [])))} of the orbit's "
                "nearest points)"
                + "; eventual deviation: the largest distance to the orbit over the last period, each state over "
                "its range (scheme (ii) to the orbit at its best phase: it is time invariant). A closed loop "
                "converges when it ends within the tolerance or its deviation shrinks by a factor ≤ 0.8 per period "
                "over each of its last three periods (the factor is given); a horizon counts when it and every "
                "larger one tried converge."]


def periodic_markdown(d: dict, figure: Optional[str] = None) -> list:
    """The report's "## Periodic operation" section from :meth:`PeriodicStudy.to_dict` (Markdown lines).

    ``figure`` is the path of the orbit figure (:func:`lqempc.plot_orbit`) relative to the report.

    Examples
    --------
    >>> import lqempc as lq
    >>> lines = lq.periodic_markdown({"search": {"beats": False, "periods": [1, 2], "starts": 10, "successes": 10},
    ...                               "witness": {"detail": "inconclusive."}})
    >>> lines[2]
    'No periodic orbit is cheaper than the optimal steady state (P = 1, 2, 10 starts, 10 converged). Check `optimal_steady_state_operation`: inconclusive.'
    """
    L = ["## Periodic operation", ""]
    s, w = d.get("search") or {}, d.get("witness") or {}
    if not s:
        return L + [f"*Not computed*: {d.get('notes', {}).get('search', 'the search did not run')}.", ""]
    o = d.get("orbit") or {}
    if not s.get("beats"):
        return L + [f"No periodic orbit is cheaper than the optimal steady state ({_searched(s)}). "
                    f"Check `optimal_steady_state_operation`: {w.get('detail', '')}", ""]
    v = o.get("verification", {})
    ref, ell = o.get("gain_reference"), o.get("steady_state_cost")
    of = "" if ref is None or ell is None or abs(abs(ell) - ref) <= 1e-12 * max(ref, 1.0) else \
        f" of the model's cost scale {_num(ref, 3)}, as |ℓ(x̄, ū)| is below 1e-6 of it"
    L += [f"**A period-{o['period']} orbit is cheaper than the optimal steady state by {_num(100 * o['gain'], 4)} %"
          f"{of}** (average cost {_num(o['average_cost'], 6)} against ℓ(x̄, ū) = {_num(ell, 6)}): the "
          "steady state is not the optimal operating point, so the OCP is not strictly dissipative at it "
          f"(Assumption 1 fails). Searched {_searched(s)}; the orbit closes by simulation to "
          f"{_num(v.get('closure'), 2)} and its KKT residual is {_num(v.get('kkt'), 2)}.", ""]
    if figure:
        L += [f"![The period-{o['period']} orbit: states and inputs over one period, the steady state dashed]({figure})",
              ""]
    rows = [[r["period"], r["starts"], r["successes"], _num(r["average_cost"], 6), f"{_num(100 * r['gain'], 3)} %"
             if r.get("gain") is not None else "—"] for r in s.get("records", [])]
    L += _table(["P", "starts", "converged", "average cost", "gain"], rows) + [""]
    L += ["### The time-varying schemes along the orbit", ""]
    inv, cert = d.get("invariance") or {}, d.get("certificate") or {}
    L += _stationarity(inv)
    if inv:
        word = {False: "refuted", True: "certified locally", None: "not certified"}[inv.get("optimal")]
        L += [f"- **Optimality {word}**: {inv.get('optimality', '')}."]
    if cert:
        L += [f"- Certificate ({cert.get('method')}): {cert.get('detail', '')}"]
    if inv:
        L += ["", _verdict(inv), ""]
    cmp = d.get("comparison") or {}
    if cmp:
        od, er = cmp.get("order", {}), cmp.get("errors", {})
        slope = lambda k: _num(od.get(k), 3) if od.get(k) is not None else (
            "exact" if max(er.get(k) or [0.0]) <= 1e-9 else "—")
        how = ("errors at round-off: the LQ data are the model along the orbit" if cmp["outcome"] == "exact" else
               f"slopes of log error against log r: x {slope('x')}, u {slope('u')}, λ {slope('lam')}; exact where "
               "active bounds hold the variable")
        L += [f"LQ approximation along the orbit (A_k, B_k, W_k) against the nonlinear scheme (iii), N = {cmp['N']}, "
              f"from x̄_{cmp['phase']} + r·d: **{cmp['outcome']}** ({how}).", ""]
    tab = d.get("table1") or {}
    if tab:
        L += ["### Periodic Table 1", ""] + _table1(tab) + [""]
    for k, why in (d.get("notes") or {}).items():
        L += [f"*{k}*: {why}.", ""]
    if d.get("times"):
        L += ["Time: " + ", ".join(f"{k} {v:.1f} s" for k, v in d["times"].items()) + ".", ""]
    return L


def _verdict(inv: dict) -> str:
    if inv.get("stationary") and inv.get("optimal") is False:
        return ("So only the stationarity part of the invariance argument holds: the orbit is a fixed point of "
                "periodic scheme (iii)'s optimality conditions, but a cheaper horizon-N solution exists, so the "
                "closed loop need not stay on the orbit; invariance cannot be claimed from stationarity alone.")
    if inv.get("stationary") and inv.get("optimal"):
        return ("Both parts hold near the orbit: stationarity at every phase, and optimality by a local certificate "
                "(no cheaper solution found by the multistart); globally, optimality is not proven.")
    if inv.get("stationary"):
        return ("Stationarity holds; optimality is neither certified nor refuted, so invariance is not claimed.")
    return "Stationarity fails: the orbit is not a solution of periodic scheme (iii) here (see the residuals)."
