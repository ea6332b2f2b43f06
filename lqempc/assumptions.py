"""Numerical checks of the paper's assumptions on a user's model."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Optional

import casadi as ca
import numpy as np

from .dissipativity import QuadraticStorage, storage_for
from .exceptions import SolverError
from .jsonable import jsonable
from .lq import linearize
from .problem import EconomicOCP, Scheme, check_horizon
from .qp import lq_feedback
from .steady_state import SteadyState, solve_steady_state
from .systems import controllability_staircase, pbh_modes, unobservable_subspace

__all__ = ["Check", "AssumptionReport", "check_assumptions", "ACTIVE_TOL"]

#: a row of g counts as active when g(z̄) >= -ACTIVE_TOL·max(1, |bound|)
ACTIVE_TOL = 1e-6


@dataclass(frozen=True)
class Check:
    """One assumption check: ``holds`` is True, False or None (inconclusive).

    Examples
    --------
    >>> import lqempc as lq
    >>> rep = lq.check_assumptions(lq.models.cstr(), N=5, compare=False)
    >>> chk = rep["stabilizable"]
    >>> chk.holds, chk.assumption
    (True, '(2(ii))')
    >>> print(chk.detail)
    every uncontrollable mode lies strictly inside the unit circle (largest |λ| = 0.88).
    """

    name: str
    holds: Optional[bool]
    detail: str
    data: dict = field(default_factory=dict)
    assumption: str = ""

    def to_dict(self) -> dict:
        return {"holds": self.holds, "detail": self.detail, "assumption": self.assumption,
                "data": jsonable(self.data)}


class AssumptionReport(dict):
    """Mapping from check name to :class:`Check`; ``str()`` is a readable table.

    Examples
    --------
    >>> import json
    >>> import lqempc as lq
    >>> rep = lq.check_assumptions(lq.models.cstr(), N=5, compare=False)
    >>> rep["controllable"].holds, rep["local_strict_dissipativity"].holds
    (False, True)
    >>> json.loads(rep.to_json())["checks"]["adjoint_observable"]["holds"]
    False
    """

    def __init__(self, checks, model: str = "", N: int = 0):
        super().__init__((c.name, c) for c in checks)
        self.model, self.N = model, N

    def to_dict(self) -> dict:
        return {k: c.to_dict() for k, c in self.items()}

    def to_json(self) -> str:
        return json.dumps({"model": self.model, "N": self.N, "checks": self.to_dict()}, indent=2)

    def __str__(self) -> str:
        sym = {True: "yes", False: "NO", None: "?"}
        w = max(len(k) for k in self) if self else 10
        lines = [f"Assumptions of {self.model} (N = {self.N})",
                 f"{'check':<{w}}  {'paper':<10} holds  detail", "-" * (w + 60)]
        for k, c in self.items():
            lines.append(f"{k:<{w}}  {c.assumption:<10} {sym[c.holds]:<5}  {c.detail}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"AssumptionReport({self.model!r}, {{{', '.join(f'{k}: {c.holds}' for k, c in self.items())}}})"




def check_multiplier_unique(prob, ss, lqa) -> Check:
    nx = prob.nx
    act = lqa.active_rows(ACTIVE_TOL)
    J = np.vstack([np.hstack([lqa.A - np.eye(nx), lqa.B]), np.hstack([lqa.C, lqa.D])[act]])
    sv = np.linalg.svd(J, compute_uv=False)
    smin = float(sv.min()) if sv.size == J.shape[0] else 0.0
    ok = J.shape[0] <= J.shape[1] and smin > 1e-8 * max(1.0, float(sv.max()))
    names = [prob.g_names()[i] for i in act]
    if ok:
        detail = (f"LICQ holds at the SOP optimum: the {J.shape[0]} rows of [f_z - [I 0]; g_z(active)] "
                  f"are independent (smallest singular value {smin:.3g}), so λ̄ and μ̄ are unique.")
    else:
        detail = (f"LICQ fails: the steady-state equality and the {len(act)} active constraints "
                  f"({', '.join(names) or 'none'}) have dependent gradients (smallest singular value "
                  f"{smin:.3g} of a {J.shape[0]}x{J.shape[1]} Jacobian), so λ̄ need not be unique.")
    return Check("multiplier_unique", bool(ok), detail,
                 {"singular_values": sv, "active": names, "jacobian_shape": list(J.shape)}, "3(i)")


def check_interior(prob, ss, lqa) -> Check:
    act = lqa.active_rows(ACTIVE_TOL)
    names = prob.g_names()
    rows = [{"constraint": names[i], "g": float(lqa.g_bar[i]), "mu": float(ss.mu[i])} for i in act]
    if not rows:
        fin = lqa.g_bar[np.isfinite(lqa.g_bar)]
        dist = float(-fin.max()) if fin.size else float("inf")
        return Check("steady_state_interior", True,
                     f"(x̄, ū) lies in the interior of Z: no constraint active, the nearest is {dist:.3g} away.",
                     {"active": [], "distance": dist}, "2(iii)")
    desc = ", ".join(f"{r['constraint']} (μ̄ = {r['mu']:.3g})" for r in rows)
    return Check("steady_state_interior", False,
                 f"(x̄, ū) lies on the boundary of Z: active {desc}.", {"active": rows}, "2(iii)")


def _fmt_eig(e) -> str:
    e = complex(e)
    return f"{e.real:.4g}" if abs(e.imag) < 1e-12 else f"{e.real:.4g}{e.imag:+.4g}j"


def check_controllable(lqa) -> tuple[Check, Check]:
    """Controllability from an orthogonal staircase (scale-aware margin), modes from the PBH test."""
    modes = pbh_modes(lqa.A, lqa.B)
    stair = controllability_staircase(lqa.A, lqa.B)
    pbh_min = min(m["sigma_min"] for m in modes)
    data = {"modes": [{"eigenvalue": m["eigenvalue"], "sigma_min": m["sigma_min"],
                       "controllable": m["controllable"], "left_vector": m["left_vector"]} for m in modes],
            "staircase": stair}
    try:  # third opinion (rank of the controllability matrix), for the record only
        import control

        data["ctrb_rank"] = int(np.linalg.matrix_rank(control.ctrb(lqa.A, lqa.B)))
    except Exception:  # pragma: no cover
        pass
    bad = [m for m in modes if not m["controllable"]]
    n = lqa.nx
    if stair["controllable"] and not bad:
        c = Check("controllable", True,
                  f"(A, B) is controllable (n_x-step reachable): the orthogonal staircase reaches all {n} "
                  f"states (margin {stair['margin']:.3g} relative to ‖[A, B]‖), and the PBH test passes at all "
                  f"{len(modes)} eigenvalues (smallest σ_min {pbh_min:.3g}).", data, "2(ii)")
    elif stair["controllable"]:
        bad = []  # the PBH verdict came from clustered eigenvalues, not from a missing direction
        c = Check("controllable", True,
                  f"(A, B) is weakly controllable: the orthogonal staircase reaches all {n} states with margin "
                  f"{stair['margin']:.3g} (tolerance {stair['tolerance']:.1g}), while the PBH test at the computed "
                  f"eigenvalues gives σ_min {pbh_min:.3g}: a small perturbation of (A, B) can make it uncontrollable.",
                  data, "2(ii)")
    else:
        desc = "; ".join(f"λ = {_fmt_eig(m['eigenvalue'])} with left vector "
                         f"{np.round(np.real_if_close(m['left_vector']), 4).tolist()}" for m in bad)
        c = Check("controllable", False,
                  f"(A, B) is not controllable: the controllable subspace has dimension {stair['dim']} of {n} "
                  f"(orthogonal staircase, tolerance {stair['tolerance']:.1g})"
                  + (f"; uncontrollable mode(s) {desc}." if bad else "."), data, "2(ii)")
    unstable = [m for m in bad if abs(m["eigenvalue"]) >= 1.0 - 1e-12]
    if not stair["controllable"] and not bad:
        s = Check("stabilizable", None,
                  "inconclusive: the staircase finds a smaller controllable subspace, but the PBH test names no "
                  "uncontrollable mode to locate.", data, "(2(ii))")
    elif not bad:
        s = Check("stabilizable", True, "(A, B) is controllable, hence stabilizable.", data, "(2(ii))")
    elif not unstable:
        s = Check("stabilizable", True,
                  f"every uncontrollable mode lies strictly inside the unit circle (largest |λ| = "
                  f"{max(abs(m['eigenvalue']) for m in bad):.4g}).", data, "(2(ii))")
    else:
        s = Check("stabilizable", False,
                  "uncontrollable mode(s) on or outside the unit circle: |λ| = "
                  + ", ".join(f"{abs(m['eigenvalue']):.4g}" for m in unstable) + ".", data, "(2(ii))")
    return c, s


def check_adjoint_observable(lqa) -> Check:
    V = unobservable_subspace(lqa.A, lqa.B)
    if V.shape[1] == 0:
        return Check("adjoint_observable", True,
                     "(Aᵀ, Bᵀ) is observable: λ_k = λ_{k+1} = λ̄ is the only adjoint solution of eq. "
                     "LQNCO with u ≡ ū, so any terminal mismatch λ_N - λ̄ ≠ 0 moves u_0 away from ū.",
                     {"unobservable_basis": []}, "(2(ii))")
    return Check("adjoint_observable", False,
                 f"(Aᵀ, Bᵀ) has a {V.shape[1]}-dimensional unobservable subspace spanned by "
                 f"{np.round(V.T, 4).tolist()}: adjoint components there never reach Bᵀλ, so λ is unique "
                 "only modulo it and only the component of λ_N - λ̄ outside it moves u_0 away from ū.",
                 {"unobservable_basis": V.T}, "(2(ii))")


def check_strict_complementarity(prob, lqa) -> Check:
    act = lqa.active_rows(ACTIVE_TOL)
    names = prob.g_names()
    rows = [{"constraint": names[i], "mu": float(lqa.mu_bar[i])} for i in act]
    if not rows:
        return Check("strict_complementarity", True, "no constraint is active at (x̄, ū): nothing to check.",
                     {"active": []}, "3(iii)")
    ok = lqa.strictly_complementary(act)
    desc = ", ".join(f"{r['constraint']} (μ̄ = {r['mu']:.3g})" for r in rows)
    if ok:
        return Check("strict_complementarity", True,
                     f"every active constraint has a positive multiplier: {desc}; the active set is "
                     "locally stable and dissipativity is tested on its critical cone.", {"active": rows},
                     "3(iii)")
    return Check("strict_complementarity", False,
                 f"an active constraint has a zero multiplier: {desc}; the critical cone is not a subspace.",
                 {"active": rows}, "3(iii)")


def check_local_dissipativity(prob, lqa, st: QuadraticStorage) -> Check:
    """Local strict dissipativity: ``W̃(P) ≻ 0`` for a symmetric ``P``, on the critical cone when
    constraints are active (``st`` must be the storage for those rows)."""
    names = prob.g_names()
    act = lqa.active_rows(ACTIVE_TOL)
    data = st.to_dict()
    if act.size and not lqa.strictly_complementary(act):
        return Check("local_strict_dissipativity", None,
                     "constraints are active at (x̄, ū) without strict complementarity "
                     f"({', '.join(names[i] for i in act)}): the critical cone is not a subspace and the "
                     "quadratic test does not apply; inconclusive.", data, "1 (local)")
    where = ("on all of R^(nx+nu)" if not st.active_rows else
             "on the critical cone of the active rows " + ", ".join(
                 f"{names[i]} (μ̄ = {lqa.mu_bar[i]:.3g})" for i in st.active_rows))
    data["active_names"] = [names[i] for i in st.active_rows]
    if not st.success:
        return Check("local_strict_dissipativity", None,
                     f"the storage SDP did not solve (status {st.status}); inconclusive.", data, "1 (local)")
    if st.margin > 1e-9:
        return Check("local_strict_dissipativity", True,
                     f"a quadratic storage ½ΔxᵀPΔx (P symmetric) rotates the Lagrangian Hessian W to a matrix "
                     f"positive definite {where} (smallest eigenvalue {st.margin:.3g}): strictly dissipative "
                     "near (x̄, ū).", data, "1 (local)")
    return Check("local_strict_dissipativity", False,
                 f"no quadratic storage makes the rotated Hessian positive definite {where} (best margin "
                 f"{st.margin:.3g}): not strictly dissipative near (x̄, ū) in the quadratic sense.",
                 data, "1 (local)")


def check_sampled_dissipativity(prob, ss, lqa, st: QuadraticStorage, n_samples: int = 2048,
                                seed: int = 0, sample_box=None) -> Check:
    """Eq. DI_str on a deterministic Sobol sample of the box of Z (the model's ``sample_box``
    where Z is unbounded), with storage
    ``S(x) = -λ̄ᵀx + ½ΔxᵀPΔx`` (``-λ̄ᵀx`` in lqempc's multiplier sign)."""
    from scipy.stats import qmc

    P = st.P if st.P is not None else np.zeros((prob.nx, prob.nx))
    lb, ub = (prob.replace(sample_box=sample_box) if sample_box is not None else prob).finite_box()
    if not (np.all(np.isfinite(lb)) and np.all(np.isfinite(ub))):
        return Check("sampled_strict_dissipativity", None,
                     "Z has infinite bounds and the model has no sample_box covering them; the "
                     "dissipation inequality was not sampled.", {}, "1")
    Z = qmc.scale(qmc.Sobol(d=lb.size, scramble=True, seed=seed).random(n_samples), lb, ub)
    zb = np.concatenate([ss.x, ss.u])
    z = ca.SX.sym("z", lb.size)
    x, u = z[:prob.nx], z[prob.nx:]
    dx, dxp = x - ss.x, prob.f(x, u) - ss.x
    S = lambda d, xx: -ca.dot(ss.lam, xx) + 0.5 * ca.mtimes([d.T, P, d])
    rot = prob.ell(x, u) - ss.cost + S(dx, x) - S(dxp, prob.f(x, u))
    fun = ca.Function("rot", [z], [rot, prob.h(x, u)]).map(n_samples)
    vals, hv = (np.array(v) for v in fun(Z.T))
    vals = vals.reshape(-1)
    feas = np.all(hv <= 1e-9, axis=0) if prob.nh else np.ones(n_samples, bool)
    d2 = np.sum((Z - zb) ** 2, axis=1)
    ratio = np.where(d2 > 1e-12, vals / np.maximum(d2, 1e-300), np.inf)
    ratio = np.where(feas, ratio, np.inf)
    i = int(np.argmin(ratio))
    worst = float(ratio[i])
    data = {"samples": int(feas.sum()), "min_ratio": worst, "worst_point": Z[i],
            "worst_value": float(vals[i]), "storage_P": P}
    if worst > 0:
        return Check("sampled_strict_dissipativity", True,
                     f"on {int(feas.sum())} sampled points of Z the rotated cost ℓ - ℓ̄ + S(x) - S(f) is at "
                     f"least {worst:.3g}·|z - z̄|² (storage -λ̄ᵀx + ½ΔxᵀPΔx).", data, "1")
    return Check("sampled_strict_dissipativity", None,
                 f"with storage -λ̄ᵀx + ½ΔxᵀPΔx the dissipation inequality fails on the sample; worst at "
                 f"z = {np.round(Z[i], 4).tolist()} (rotated cost {vals[i]:.3g}); another storage may "
                 "still work, so this is inconclusive.", data, "1")


def check_lq_convex(lqa, N: int) -> Check:
    """Exact convexity of the LQ-OCP per scheme for the horizons ``1..N`` (Riccati pivots).

    The recursion runs backwards from the same terminal condition whatever the
    horizon, so the horizon-``n`` problem has the last ``n`` stage pivots of
    the horizon-``N`` one: one recursion per scheme decides every ``n <= N``.
    """
    from .convexity import lq_ocp_convexity
    from .riccati import recursion_for

    per = {}
    for s in Scheme:
        rr = recursion_for(lqa, N, s)
        good = [bool(np.all(e > rr.tolerance)) for e in rr.pivot_eigenvalues]  # stage 0 first
        suffix_ok = np.flip(np.cumprod(np.flip(good))).astype(bool)  # stages k..N-1 all positive
        at_N = lq_ocp_convexity(lqa, N, s)
        per[s.value] = {"tested": list(range(1, N + 1)),
                        "strictly_convex": [n for n in range(1, N + 1) if suffix_ok[N - n]],
                        "at_N": at_N.to_dict(), "evidence": at_N.evidence()}
    ok = all(N in d["strictly_convex"] for d in per.values())

    def span(d):
        c = d["strictly_convex"]
        if not c:
            return "none"
        if c == list(range(c[0], c[-1] + 1)):
            return f"N = {c[0]}" if c[0] == c[-1] else f"N = {c[0]}..{c[-1]}"
        return "N = " + ", ".join(map(str, c))

    desc = "; ".join(f"({k}) {span(d)} ({d['evidence']} at N = {N})" for k, d in per.items())
    act = lqa.active_rows(ACTIVE_TOL)
    extra = ""
    if not ok and act.size and lqa.strictly_complementary(act):
        extra = (" Constraints are active at (x̄, ū) with strict complementarity: near x̄ the LQ-OCP is "
                 "solved exactly on the critical cone of those rows (see local_strict_dissipativity).")
    return Check("lq_ocp_convex", bool(ok),
                 f"the LQ-OCP is strictly convex on its feasible set (reduced Hessian ≻ 0, exact test) for: "
                 f"{desc}; horizons 1..{N} tested.{extra}", {"per_scheme": per, "N": N}, "(3(ii))")


def check_lq_rh(lqa, N: int) -> Check:
    per = {}
    for s in Scheme:
        fb = lq_feedback(lqa, N, s)
        per[s.value] = {k: fb[k] for k in ("spectral_radius", "reduced_hessian_min_eig", "convex", "feasible",
                                           "stabilizing", "K", "k", "fixed_point", "reason")}
    act = lqa.active_rows(ACTIVE_TOL)
    if act.size:  # the feedback ignores inequalities, which are active at (x̄, ū)
        for v in per.values():
            v["stabilizing"] = None
            v["reason"] = ("not decided: constraints are active at (x̄, ū), and the feedback of the LQ-OCP "
                           "without inequalities does not describe it near x̄ (" + v["reason"] + ")")
    word = {True: "yes", False: "no", None: "?"}
    desc = "; ".join(f"({k}) {word[v['stabilizing']]}: {v['reason']}" for k, v in per.items())
    vals = [v["stabilizing"] for v in per.values()]
    holds = True if any(vals) else (None if None in vals else False)
    return Check("lq_receding_horizon_stabilizing", holds,
                 f"N = {N}, LQ-OCP receding-horizon feedback stabilizes (A, B) per scheme — {desc}.",
                 {"per_scheme": per, "N": N}, "3(ii)")


def _second_order_one(prob, ss, lqa, N, s, cmp=None) -> dict:
    from .compare import compare_lq_nl

    if isinstance(cmp, Exception):
        return {"defined": False, "reason": str(cmp)}
    if cmp is None:
        try:
            cmp = compare_lq_nl(prob, N, s, steady_state=ss, lqa=lqa)
        except SolverError as exc:  # the LQ-OCP is not convex for this scheme and N
            return {"defined": False, "reason": str(exc)}
    orders = {k: cmp.order[k] for k in ("x", "u", "lam")}
    errs = [cmp.errors[k] for k in ("x", "u", "lam")]
    worst = max((float(np.nanmax(e)) for e in errs if np.isfinite(e).any()), default=np.nan)
    out = {"defined": True, "order": orders, "radii": cmp.radii, "errors": cmp.errors,
           "excluded": cmp.excluded, "failures": len(cmp.failures)}
    if np.isfinite(worst) and worst < 1e-8:
        out.update(holds=True, text=f"exact (largest error {worst:.2g})")
    elif any(not np.isfinite(v) for v in orders.values()):
        out.update(holds=None, text=f"too few radii solved (orders {orders})")
    else:
        ok = all(v > 1.7 for v in orders.values())
        lam = "λ mod unobservable subspace" if s is Scheme.TERMINAL_EQUALITY else "λ"
        out.update(holds=bool(ok), text=f"slopes x {orders['x']:.2f}, u {orders['u']:.2f}, {lam} {orders['lam']:.2f}")
    return out


def check_second_order(prob, ss, lqa, N: int, comparisons: Optional[dict] = None) -> Check:
    """Assumption 3(iii) per scheme where the LQ-OCP is defined; the verdict is scheme (iii)'s,
    the scheme whose analysis uses it.

    ``comparisons`` maps a scheme to an :class:`LQComparison` already computed
    (or to the ``SolverError`` that prevented it); missing schemes are computed.
    """
    comparisons = comparisons or {}
    per = {s.value: _second_order_one(prob, ss, lqa, N, s, comparisons.get(s)) for s in Scheme}
    parts = []
    for k, d in per.items():
        if not d["defined"]:
            parts.append(f"({k}) not defined: {d['reason']}")
        else:
            v = {True: "order 2", False: "not order 2", None: "?"}[d["holds"]]
            parts.append(f"({k}) {v}: {d['text']}")
    iii = per["iii"]
    holds = iii.get("holds") if iii["defined"] else None
    return Check("lq_nl_second_order", holds,
                 f"N = {N}, LQ-vs-nonlinear errors as x̂ → x̄ per scheme — " + "; ".join(parts) + ".",
                 {"per_scheme": per, "N": N}, "3(iii)")


def check_assumptions(prob: EconomicOCP, steady_state: Optional[SteadyState] = None, N: int = 10, *,
                      compare: bool = True, n_samples: int = 2048, sample_box=None) -> AssumptionReport:
    r"""Check the paper's assumptions numerically.

    Parameters
    ----------
    prob : EconomicOCP
    steady_state : SteadyState, optional
    N : int
        Horizon for the receding-horizon and LQ-vs-nonlinear checks.
    compare : bool
        Run the (slower) LQ-vs-nonlinear comparison.
    n_samples : int
        Points of the sampled dissipation check.
    sample_box : pair of array_like, optional
        Box over ``[x; u]`` (or ``x``) for the sampled check where the model is
        unbounded; overrides the model's ``sample_box``.

    Returns
    -------
    AssumptionReport
        Checks ``multiplier_unique`` (Ass. 3(i)), ``steady_state_interior``
        (2(iii)), ``controllable`` (2(ii)), ``stabilizable``,
        ``strict_complementarity``, ``adjoint_observable``,
        ``local_strict_dissipativity`` (on the critical cone of the active
        rows when there are any) and ``sampled_strict_dissipativity``
        (Ass. 1), ``lq_ocp_convex`` (exact, per scheme and horizon),
        ``lq_receding_horizon_stabilizing`` (3(ii), per scheme) and
        ``lq_nl_second_order`` (3(iii), per scheme where defined).

    Notes
    -----
    Strict dissipativity (Definition 1) with a storage :math:`S` is equivalent
    to the rotated stage cost

    .. math:: \tilde\ell(z) = \ell(z) - \ell(\bar z) + S(x) - S(f(x,u)) \ge \alpha(|z - \bar z|).

    With :math:`S(x) = -\bar\lambda^\top x` (lqempc's sign of :math:`\lambda`),
    :math:`\tilde\ell = \bar L(z, \bar\lambda) - \bar\ell` has Hessian
    :math:`W` at :math:`\bar z`; adding :math:`\tfrac12 \Delta x^\top P \Delta x`
    gives :math:`\tilde W(P)`, so :math:`\tilde W(P) \succ 0` is the local
    (second-order) certificate.

    Examples
    --------
    >>> import lqempc as lq
    >>> rep = lq.check_assumptions(lq.models.cstr(), N=5, compare=False)
    >>> for name, chk in rep.items():
    ...     print(f"{name:32s} {chk.holds}")
    multiplier_unique                True
    steady_state_interior            True
    controllable                     False
    stabilizable                     True
    strict_complementarity           True
    adjoint_observable               False
    local_strict_dissipativity       True
    sampled_strict_dissipativity     True
    lq_ocp_convex                    True
    lq_receding_horizon_stabilizing  True
    """
    N = check_horizon(N)
    if steady_state is None:
        from .cache import cached

        steady_state = cached(prob, "default-unchecked", lambda: solve_steady_state(prob), "SteadyState")
    ss = steady_state
    if not ss.success:
        c = Check("steady_state", False, f"the steady-state problem failed: {ss.status}", {}, "SOP")
        return AssumptionReport([c], prob.name, N)
    lqa = linearize(prob, ss)
    checks = [check_multiplier_unique(prob, ss, lqa), check_interior(prob, ss, lqa)]
    checks += list(check_controllable(lqa))
    act = lqa.active_rows(ACTIVE_TOL)
    cone = act if act.size and lqa.strictly_complementary(act) else None
    storage = storage_for(lqa, psd=False, active=cone)  # one SDP for both dissipativity checks
    checks += [check_strict_complementarity(prob, lqa), check_adjoint_observable(lqa),
               check_local_dissipativity(prob, lqa, storage),
               check_sampled_dissipativity(prob, ss, lqa, storage, n_samples, sample_box=sample_box),
               check_lq_convex(lqa, N),
               check_lq_rh(lqa, N)]
    if compare:
        checks.append(check_second_order(prob, ss, lqa, N))
    return AssumptionReport(checks, prob.name, N)
