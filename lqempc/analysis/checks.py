r"""The paper's assumptions as a registry of checks over one context.

Each check is a function ``fn(ctx) -> (holds, detail, data)`` of a
:class:`CheckContext` (model, steady state, LQ data in the model's units and
scaled, horizon, storage, active rows), registered with :func:`check` under
its name and the assumption it tests; :func:`lqempc.check_assumptions` runs
them in registration order.  A new check is one decorated function.

``holds`` is ``True``, ``False`` or ``None`` (inconclusive).  Every verdict is
decided on the scaled LQ data (:mod:`lqempc.model.scaling`), so it does not change
with the units of a state, an input, a constraint row or the cost; rank
decisions use the accuracy of the model's derivatives
(:attr:`lqempc.EconomicOCP.derivative_rtol`) and report the singular-value
gap they were decided on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Optional

import casadi as ca
import numpy as np

from ..lq.dissipativity import QuadraticStorage, storage_for
from ..exceptions import SolverError
from ..lq.approximation import LQApproximation
from ..model.problem import EconomicOCP, Scheme
from ..lq.riccati import lq_feedback, recursion_for
from ..steady.sop import SteadyState
from ..core.systems import controllability_staircase, pbh_modes, uncontrollable_part
from ..core.wording import vec

__all__ = ["CheckContext", "CheckSpec", "CHECKS", "check", "ACTIVE_TOL", "ROUNDOFF_RTOL"]

#: a row of g counts as active when its scaled value g̃ >= -ACTIVE_TOL (LQApproximation.active_rows)
ACTIVE_TOL = 1e-6
#: rank tolerance of exact (SX) derivatives, relative to the scaled matrix's norm
ROUNDOFF_RTOL = 1e-12


def rank_tolerance(prob) -> float:
    """Relative tolerance of rank decisions for ``prob``: ten times its Jacobians' accuracy, at least round-off."""
    return max(ROUNDOFF_RTOL, 10.0 * (prob.derivative_rtol if prob is not None else 0.0))


@dataclass
class CheckContext:
    """What every check may read; derived data are computed once, on first use."""

    prob: Optional[EconomicOCP]
    ss: Optional[SteadyState]
    lqa: LQApproximation
    N: int = 10
    n_samples: int = 2048
    sample_box: object = None
    comparisons: dict = field(default_factory=dict)
    rank_rtol: Optional[float] = None
    #: periods searched by ``optimal_steady_state_operation``, or a ``PeriodicSearch`` already done (None: the default)
    periods: object = None

    @cached_property
    def lqs(self) -> LQApproximation:
        """The LQ data in scaled coordinates: every verdict is decided on these."""
        return self.lqa.scaled()

    @cached_property
    def names(self) -> list:
        if self.prob is not None:
            return self.prob.g_names()
        return [f"g[{j}]" for j in range(self.lqa.C.shape[0])]

    @cached_property
    def active(self) -> np.ndarray:
        return self.lqa.active_rows(ACTIVE_TOL)

    @cached_property
    def strictly_complementary(self) -> bool:
        return bool(self.lqa.strictly_complementary(self.active))

    @cached_property
    def cone(self):
        """The active rows whose critical cone dissipativity is tested on (None: all of R^(nx+nu))."""
        return self.active if self.active.size and self.strictly_complementary else None

    @cached_property
    def storage(self) -> QuadraticStorage:
        """The storage of the largest margin (symmetric ``P``, on the critical cone): the local verdict."""
        return storage_for(self.lqa, psd=False, active=self.cone)

    @cached_property
    def central_storage(self) -> QuadraticStorage:
        """A well-conditioned storage at half that margin: the one the sampled (global) test uses."""
        return storage_for(self.lqa, psd=False, active=self.cone, central=True)

    @cached_property
    def rtol(self) -> float:
        """Rank tolerance: the derivatives' accuracy, at least round-off."""
        if self.rank_rtol is not None:
            return float(self.rank_rtol)
        return rank_tolerance(self.prob)

    @cached_property
    def controllability(self) -> dict:
        """One staircase on the scaled ``(A, B)`` decides controllability, stabilizability and the
        unobservable subspace of ``(Aᵀ, Bᵀ)`` (its orthogonal complement): the three never disagree."""
        lqs, sx = self.lqs, self.lqa.scaling.x if self.lqa.scaling is not None else np.ones(self.lqa.nx)
        st = controllability_staircase(lqs.A, lqs.B, self.rtol)
        modes, W = uncontrollable_part(lqs.A, st["basis"])
        # back to the model's coordinates: left vectors w = S_x⁻¹ w̃, the unobservable subspace likewise
        W = W / sx[:, None]
        W = W / np.linalg.norm(W, axis=0, keepdims=True) if W.size else W
        from scipy.linalg import null_space, orth

        V = orth(null_space(st["basis"].T) / sx[:, None]) if st["dim"] < self.lqa.nx else np.zeros((self.lqa.nx, 0))
        return {**st, "modes": modes, "left_vectors": W, "unobservable": V}


@dataclass(frozen=True)
class CheckSpec:
    """A registered check: name, the paper's assumption label, the function, and whether it is slow."""

    name: str
    assumption: str
    fn: Callable
    compare: bool = False


#: the registry, in report order
CHECKS: dict = {}


def check(name: str, assumption: str, *, compare: bool = False):
    """Register ``fn(ctx) -> (holds, detail, data)`` as the check ``name`` of ``assumption``."""

    def deco(fn):
        CHECKS[name] = CheckSpec(name, assumption, fn, compare)
        return fn

    return deco


def _fmt_eig(e) -> str:
    e = complex(e)
    return f"{e.real:.4g}" if abs(e.imag) < 1e-12 else f"{e.real:.4g}{e.imag:+.4g}j"


def _gap_text(st: dict) -> str:
    if np.isfinite(st["gap"]):
        return (f"decided on the singular-value gap {st['margin']:.2g} kept / {st['dropped']:.2g} dropped "
                f"(tolerance {st['tolerance']:.1g})")
    return f"smallest singular value kept {st['margin']:.3g}, tolerance {st['tolerance']:.1g}"


# -- the checks, in report order ----------------------------------------------------------------------------
@check("multiplier_unique", "3(i)")
def multiplier_unique(ctx: CheckContext):
    lqs, act, nx = ctx.lqs, ctx.active, ctx.lqa.nx
    J = np.vstack([np.hstack([lqs.A - np.eye(nx), lqs.B]), np.hstack([lqs.C, lqs.D])[act]])
    sv = np.linalg.svd(J, compute_uv=False)
    smin = float(sv.min()) if sv.size == J.shape[0] else 0.0
    tol = max(1e-8, ctx.rtol) * max(1.0, float(sv.max()))
    ok = J.shape[0] <= J.shape[1] and smin > tol
    names = [ctx.names[i] for i in act]
    data = {"singular_values": sv, "active": names, "jacobian_shape": list(J.shape), "tolerance": tol}
    if ok:
        return True, (f"LICQ holds at the SOP optimum: the {J.shape[0]} rows of [f_z - [I 0]; g_z(active)] are "
                      f"independent (smallest singular value {smin:.3g}, scaled; tolerance {tol:.1g}), so λ̄ and "
                      "μ̄ are unique."), data
    return False, (f"LICQ fails: the steady-state equality and the {len(act)} active constraints "
                   f"({', '.join(names) or 'none'}) have dependent gradients (smallest singular value {smin:.3g} "
                   f"of a {J.shape[0]}x{J.shape[1]} scaled Jacobian, tolerance {tol:.1g}), so λ̄ need not be "
                   "unique."), data


@check("steady_state_interior", "2(iii)")
def steady_state_interior(ctx: CheckContext):
    lqa, act = ctx.lqa, ctx.active
    rows = [{"constraint": ctx.names[i], "g": float(lqa.g_bar[i]), "mu": float(lqa.mu_bar[i])} for i in act]
    if not rows:
        fin = ctx.lqs.g_bar[np.isfinite(ctx.lqs.g_bar)]
        dist = float(-fin.max()) if fin.size else float("inf")
        return True, (f"(x̄, ū) lies in the interior of Z: no constraint active, the nearest at {dist:.3g} of its "
                      "range."), {"active": [], "distance": dist}
    desc = ", ".join(f"{r['constraint']} (μ̄ = {r['mu']:.3g})" for r in rows)
    return False, f"(x̄, ū) lies on the boundary of Z: active {desc}.", {"active": rows}


def _controllability_data(ctx: CheckContext) -> dict:
    c = ctx.controllability
    modes = pbh_modes(ctx.lqs.A, ctx.lqs.B, ctx.rtol)  # a second opinion, for the record
    return {"staircase": {k: c[k] for k in ("dim", "controllable", "margin", "dropped", "gap", "tolerance",
                                             "steps")},
            "uncontrollable_modes": [{"eigenvalue": e, "left_vector": c["left_vectors"][:, j]}
                                     for j, e in enumerate(c["modes"])],
            "pbh": [{"eigenvalue": m["eigenvalue"], "sigma_min": m["sigma_min"],
                     "controllable": m["controllable"]} for m in modes],
            "rank_rtol": ctx.rtol}


@check("controllable", "2(ii)")
def controllable(ctx: CheckContext):
    c, n = ctx.controllability, ctx.lqa.nx
    data = _controllability_data(ctx)
    if c["controllable"]:
        weak = c["margin"] < max(1e-6, 1e3 * ctx.rtol)
        word = "weakly controllable" if weak else "controllable (n_x-step reachable)"
        return True, (f"(A, B) is {word}: the orthogonal staircase reaches all {n} states, {_gap_text(c)}"
                      + ("; a small perturbation of (A, B) can make it uncontrollable." if weak else ".")), data
    desc = "; ".join(f"λ = {_fmt_eig(e)} with left vector {vec(c['left_vectors'][:, j])}"
                     for j, e in enumerate(c["modes"]))
    return False, (f"(A, B) is not controllable: the controllable subspace has dimension {c['dim']} of {n} "
                   f"(orthogonal staircase, {_gap_text(c)}); uncontrollable mode(s) {desc}."), data


@check("stabilizable", "(2(ii))")
def stabilizable(ctx: CheckContext):
    c = ctx.controllability
    data = _controllability_data(ctx)
    if c["controllable"]:
        return True, "(A, B) is controllable, hence stabilizable.", data
    mags = np.abs(c["modes"])
    unstable = mags[mags >= 1.0 - 1e-12]
    if unstable.size == 0:
        return True, (f"every uncontrollable mode lies strictly inside the unit circle (largest |λ| = "
                      f"{mags.max():.4g})."), data
    return False, ("uncontrollable mode(s) on or outside the unit circle: |λ| = "
                   + ", ".join(f"{m:.4g}" for m in unstable) + "."), data


@check("strict_complementarity", "3(iii)")
def strict_complementarity(ctx: CheckContext):
    lqa, act = ctx.lqa, ctx.active
    rows = [{"constraint": ctx.names[i], "mu": float(lqa.mu_bar[i]), "mu_scaled": float(ctx.lqs.mu_bar[i])}
            for i in act]
    if not rows:
        return True, "no constraint is active at (x̄, ū): nothing to check.", {"active": []}
    desc = ", ".join(f"{r['constraint']} (μ̄ = {r['mu']:.3g})" for r in rows)
    if ctx.strictly_complementary:
        return True, (f"every active constraint has a positive multiplier: {desc}; the active set is locally "
                      "stable and dissipativity is tested on its critical cone."), {"active": rows}
    weak = [r["constraint"] for r in rows if not r["mu_scaled"] > 1e-3]
    return False, (f"an active constraint has a zero multiplier ({', '.join(weak)}; scaled μ̃ ≤ 1e-3 of the cost "
                   f"scale): {desc}; the critical cone is not a subspace."), {"active": rows}


@check("adjoint_observable", "(2(ii))")
def adjoint_observable(ctx: CheckContext):
    V = ctx.controllability["unobservable"]
    if V.shape[1] == 0:
        return True, ("(Aᵀ, Bᵀ) is observable (the dual of controllability, the same staircase): λ_k = λ_{k+1} = "
                      "λ̄ is the only adjoint solution of the LQ necessary conditions with u ≡ ū, so any terminal "
                      "mismatch λ_N - λ̄ ≠ 0 moves u_0 away from ū."), {"unobservable_basis": []}
    return False, (f"(Aᵀ, Bᵀ) has a {V.shape[1]}-dimensional unobservable subspace spanned by "
                   f"{vec(V.T)} (the orthogonal complement of the controllable subspace): adjoint "
                   "components there never reach Bᵀλ, so λ is unique only modulo it and only the component of "
                   "λ_N - λ̄ outside it moves u_0 away from ū."), {"unobservable_basis": V.T}


@check("local_strict_dissipativity", "1 (local)")
def local_strict_dissipativity(ctx: CheckContext):
    """``W̃(P) ≻ 0`` for a symmetric ``P``, on the critical cone when constraints are active."""
    lqa, act, names = ctx.lqa, ctx.active, ctx.names
    if act.size and not ctx.strictly_complementary:
        return None, ("constraints are active at (x̄, ū) without strict complementarity "
                      f"({', '.join(names[i] for i in act)}): the critical cone is not a subspace and the "
                      "quadratic test does not apply; inconclusive."), {}
    st = ctx.storage
    data = st.to_dict()
    listed = ", ".join(f"{names[i]} (μ̄ = {lqa.mu_bar[i]:.3g})" for i in st.active_rows)
    where = "on all of R^(nx+nu)" if not st.active_rows else "on the critical cone of the active rows " + listed
    data["active_names"] = [names[i] for i in st.active_rows]
    if not st.success:
        return None, f"the storage SDP did not solve (status {st.status}); inconclusive.", data
    if st.margin == float("inf"):
        return True, (f"the critical cone of the active rows {listed} is {{0}}: the active rows fix (Δx, Δu) near (x̄, ū), so "
                      "there is no direction left to dissipate along and the rotated cost grows linearly "
                      "(μ̄ > 0 on every active row): strictly dissipative near (x̄, ū)."), data
    if st.margin > 1e-9:
        return True, (f"a quadratic storage ½ΔxᵀPΔx (P symmetric) rotates the Lagrangian Hessian W to a matrix "
                      f"positive definite {where} (smallest eigenvalue {st.margin:.3g} in scaled units): strictly "
                      "dissipative near (x̄, ū)."), data
    return False, (f"no quadratic storage makes the rotated Hessian positive definite {where} (best margin "
                   f"{st.margin:.3g} in scaled units): not strictly dissipative near (x̄, ū) in the quadratic "
                   "sense, which for the LQ approximation is also necessary."), data


#: a sampled successor this many state ranges from x̄ (or a rotated cost this many squared cost scales)
#: is an overflow of the model's map, not a number to report
OVERFLOW_RANGES = 1e6


def _blown_up(fv: np.ndarray, x_bar: np.ndarray, sx: np.ndarray, vals: np.ndarray, c: float) -> np.ndarray:
    """Samples whose successor ``f(z)`` (columns of ``fv``) is not finite or lies more than
    :data:`OVERFLOW_RANGES` state ranges from ``x̄``, or whose rotated cost exceeds its square in cost
    scales: an explicit integrator that blew up at a corner of the box."""
    with np.errstate(over="ignore", invalid="ignore"):
        far = ~np.all(np.isfinite(fv), axis=0) | np.any(np.abs((fv - x_bar[:, None]) / sx[:, None]) > OVERFLOW_RANGES,
                                                         axis=0)
        return far | (np.abs(vals) > OVERFLOW_RANGES ** 2 * c)


@check("sampled_strict_dissipativity", "1")
def sampled_strict_dissipativity(ctx: CheckContext, seed: int = 0):
    """The paper's strict dissipation inequality (4b) on a deterministic Sobol sample of the box of Z
    (the ``sample_box`` where Z is unbounded), storage ``S(x) = -λ̄ᵀx + ½ΔxᵀPΔx``; points where ℓ, f or h are
    undefined (NaN), or where the map overflowed (:func:`_blown_up`), are counted and left out, and the
    worst finite sample is named."""
    from scipy.stats import qmc

    prob, ss, sc = ctx.prob, ctx.ss, ctx.lqa.scaling
    st = ctx.central_storage
    P = st.P if st.P is not None else np.zeros((prob.nx, prob.nx))
    lb, ub = (prob.replace(sample_box=ctx.sample_box) if ctx.sample_box is not None else prob).finite_box()
    if not (np.all(np.isfinite(lb)) and np.all(np.isfinite(ub))):
        return None, ("Z has infinite bounds and the model has no sample_box covering them; the dissipation "
                      "inequality was not sampled."), {}
    n = ctx.n_samples
    Z = qmc.scale(qmc.Sobol(d=lb.size, scramble=True, seed=seed).random(n), lb, ub)
    zb = np.concatenate([ss.x, ss.u])
    z = ca.SX.sym("z", lb.size)
    x, u = z[:prob.nx], z[prob.nx:]
    fx = prob.f(x, u)
    S = lambda d, xx: -ca.dot(ss.lam, xx) + 0.5 * ca.mtimes([d.T, P, d])
    rot = prob.ell(x, u) - ss.cost + S(x - ss.x, x) - S(fx - ss.x, fx)
    from ..noise import quiet

    with quiet():
        vals, hv, fv = (np.array(v) for v in ca.Function("rot", [z], [rot, prob.h(x, u), fx]).map(n)(Z.T))
    vals = vals.reshape(-1)
    undefined = ~np.isfinite(vals) | (~np.all(np.isfinite(hv), axis=0) if prob.nh else False)
    overflow = ~undefined & _blown_up(fv, ss.x, sc.x, vals, sc.cost)
    feas = ~undefined & ~overflow & (np.all(hv <= 1e-9, axis=0) if prob.nh else True)
    d2 = np.sum(((Z - zb) / sc.z) ** 2, axis=1)  # scaled distance: the ratio does not depend on units
    ratio = np.where(feas & (d2 > 1e-12), vals / sc.cost / np.maximum(d2, 1e-300), np.inf)
    n_und, n_over = int(undefined.sum()), int(overflow.sum())
    note = f"; {n_und} sampled points where ℓ, f or h is undefined (NaN) were left out" if n_und else ""
    if n_over:
        note += (f"; {n_over} sampled points where the model's map overflowed (the successor f(z) more than "
                 f"{OVERFLOW_RANGES:.0e} state ranges from x̄, or the rotated cost beyond {OVERFLOW_RANGES:.0e}² "
                 "cost scales: an explicit integrator that blew up) were left out")
    if not np.isfinite(ratio).any():
        return None, f"no sampled point of Z was usable{note}.", {"samples": 0, "undefined": n_und,
                                                                  "overflowed": n_over}
    i = int(np.argmin(ratio))
    worst = float(ratio[i])
    data = {"samples": int(feas.sum()), "undefined": n_und, "overflowed": n_over, "min_ratio": worst,
            "worst_point": Z[i], "worst_value": float(vals[i]), "storage_P": P}
    if worst > 0:
        return True, (f"on {int(feas.sum())} sampled points of Z the rotated cost ℓ - ℓ̄ + S(x) - S(f) is at "
                      f"least {worst:.3g}·|z - z̄|² (scaled units; storage -λ̄ᵀx + ½ΔxᵀPΔx){note}."), data
    return None, (f"with storage -λ̄ᵀx + ½ΔxᵀPΔx the dissipation inequality fails on the sample; worst at z = "
                  f"{vec(Z[i])} (rotated cost {vals[i]:.3g}){note}; another storage may still work, "
                  "so this is inconclusive."), data


@check("lq_ocp_convex", "(3(ii))")
def lq_ocp_convex(ctx: CheckContext):
    """Exact convexity of the LQ-OCP per scheme for the horizons ``1..N`` (Riccati pivots, scaled data).

    The recursion runs backwards from the same terminal condition whatever the
    horizon, so the horizon-``n`` problem has the last ``n`` stage pivots of
    the horizon-``N`` one: one recursion per scheme decides every ``n <= N``.
    """
    from ..lq.convexity import lq_ocp_convexity

    lqs, N = ctx.lqs, ctx.N
    per = {}
    for s in Scheme:
        rr = recursion_for(lqs, N, s)
        good = [bool(np.all(e > rr.tolerance)) for e in rr.pivot_eigenvalues]  # stage 0 first
        suffix_ok = np.flip(np.cumprod(np.flip(good))).astype(bool)  # stages k..N-1 all positive
        at_N = lq_ocp_convexity(lqs, N, s)
        convex_n = [n for n in range(1, N + 1) if suffix_ok[N - n]]
        if at_N.inertia == "dense eigenvalues":  # the pivots lost digits: every horizon by the dense test
            convex_n = [n for n in range(1, N + 1) if lq_ocp_convexity(lqs, n, s).strictly_convex]
        per[s.value] = {"tested": list(range(1, N + 1)), "strictly_convex": convex_n,
                        "at_N": at_N.to_dict(), "evidence": at_N.evidence()}
    ok = all(N in d["strictly_convex"] for d in per.values())

    def span(d):
        c = d["strictly_convex"]
        if not c:
            return "none"
        if c == list(range(c[0], c[-1] + 1)):
            return f"N = {c[0]}" if c[0] == c[-1] else f"N = {c[0]}..{c[-1]}"
        return "N = " + ", ".join(map(str, c))

    desc = "; ".join(f"({k}) {span(d)} ({d['evidence']} at N = {N}, scaled)" for k, d in per.items())
    extra = ""
    if not ok and ctx.cone is not None:
        extra = (" Constraints are active at (x̄, ū) with strict complementarity: near x̄ the LQ-OCP is solved "
                 "exactly on the critical cone of those rows (see local_strict_dissipativity).")
    return bool(ok), (f"the LQ-OCP is strictly convex on its feasible set (reduced Hessian ≻ 0, exact test) for: "
                      f"{desc}; horizons 1..{N} tested.{extra}"), {"per_scheme": per, "N": N}


@check("lq_receding_horizon_stabilizing", "3(ii)")
def lq_receding_horizon_stabilizing(ctx: CheckContext):
    per, N = {}, ctx.N
    for s in Scheme:
        fb = lq_feedback(ctx.lqs, N, s)
        per[s.value] = {k: getattr(fb, k) for k in ("spectral_radius", "reduced_hessian_min_eig", "convex",
                                                     "feasible", "stabilizing", "fixed_point", "reason")}
        sx, su = ctx.lqa.scaling.x, ctx.lqa.scaling.u
        per[s.value]["K"] = fb.K * su[:, None] / sx[None, :]  # the gain in the model's units
        per[s.value]["k"] = fb.k * su
    if ctx.active.size:  # the feedback ignores inequalities, which are active at (x̄, ū)
        for v in per.values():
            v["stabilizing"] = None
            v["reason"] = ("not decided: constraints are active at (x̄, ū), and the feedback of the LQ-OCP "
                           "without inequalities does not describe it near x̄ (" + v["reason"] + ")")
    word = {True: "yes", False: "no", None: "?"}
    desc = "; ".join(f"({k}) {word[v['stabilizing']]}: {v['reason']}" for k, v in per.items())
    vals = [v["stabilizing"] for v in per.values()]
    holds = True if any(vals) else (None if None in vals else False)
    return holds, f"N = {N}, LQ-OCP receding-horizon feedback stabilizes (A, B) per scheme — {desc}.", \
        {"per_scheme": per, "N": N}


def _second_order_one(ctx: CheckContext, s: Scheme) -> dict:
    from .compare import compare_lq_nl

    cmp = ctx.comparisons.get(s)
    if isinstance(cmp, Exception):
        return {"defined": False, "outcome": "not computed", "reason": str(cmp)}
    if cmp is None:
        try:
            cmp = compare_lq_nl(ctx.prob, ctx.N, s, steady_state=ctx.ss, lqa=ctx.lqa)
        except SolverError as exc:  # the LQ-OCP is not convex for this scheme and N
            return {"defined": False, "outcome": "not computed", "reason": str(exc)}
    orders = {k: cmp.order[k] for k in ("x", "u", "lam")}
    out = {"defined": True, "order": orders, "radii": cmp.radii, "errors": cmp.errors, "excluded": cmp.excluded,
           "failures": len(cmp.failures), "outcome": cmp.outcome, "described": cmp.describe(),
           "outcomes": cmp.outcomes,
           "active_set_changed": cmp.active_set_changed}
    lam = "λ mod unobservable subspace" if s is Scheme.TERMINAL_EQUALITY else "λ"
    fmt = lambda k: (f"{orders[k]:.2f}" if np.isfinite(orders[k]) else cmp.outcomes[k])
    slopes = f"slopes x {fmt('x')}, u {fmt('u')}, {lam} {fmt('lam')}"
    changed = (f"; the active set changed at radii {vec(cmp.active_set_changed, 3)}, left out"
               if cmp.active_set_changed else "")
    unique = "" if cmp.unique else (
        f"; {cmp.describe()[len(cmp.outcome) + 2:-1]}: the LQ-OCP has other optimal points or multipliers, so "
        "those differences are left out, and its KKT residual at the nonlinear solution is compared instead")
    text = {"exact": f"exact (largest scaled error {cmp.max_error:.2g}: the LQ-OCP is the model to solver accuracy)",
            "second order": slopes, "not second order": slopes,
            "not computed": f"too few radii solved ({len(cmp.failures)} failed solves)"}[cmp.outcome] + unique
    holds = {"exact": True, "second order": True, "not second order": False, "not computed": None}[cmp.outcome]
    out.update(holds=holds, text=text + changed + f"; {cmp.solves} nonlinear OCP solves", solves=cmp.solves)
    return out


@check("lq_nl_second_order", "3(iii)", compare=True)
def lq_nl_second_order(ctx: CheckContext):
    """Assumption 3(iii) per scheme where the LQ-OCP is defined; the verdict is scheme (iii)'s, the scheme
    whose analysis uses it."""
    per = {s.value: _second_order_one(ctx, s) for s in Scheme}
    parts = []
    for k, d in per.items():
        if not d["defined"]:
            parts.append(f"({k}) not defined: {d['reason']}")
        else:
            parts.append(f"({k}) {d.get('described', d['outcome'])}: {d['text']}")
    iii = per["iii"]
    holds = iii.get("holds") if iii["defined"] else None
    return holds, (f"N = {ctx.N}, LQ-vs-nonlinear errors as x̂ → x̄ per scheme — " + "; ".join(parts) + "."), \
        {"per_scheme": per, "N": ctx.N}
