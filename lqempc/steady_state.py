"""The steady-state optimisation problem (eq. SOP) and its multipliers."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import casadi as ca
import numpy as np

from .exceptions import SolverError
from .multipliers import bound_multipliers
from .problem import EconomicOCP

__all__ = ["SteadyState", "solve_steady_state", "default_steady_state"]


@dataclass(frozen=True)
class SteadyState:
    """Primal-dual optimum of the SOP.

    Attributes
    ----------
    x, u : ndarray
        Optimal steady state ``x̄`` and input ``ū``.
    lam : ndarray
        ``λ̄``, multiplier of ``f(x, u) - x = 0`` in the Lagrangian
        ``ℓ + λᵀ(f(x, u) - x) + μᵀg`` (README, "Multiplier convention").
    mu : ndarray
        ``μ̄ >= 0`` for the rows of ``g`` (see :meth:`EconomicOCP.g_names`).
    cost : float
        ``ℓ(x̄, ū)``.
    success, status, message
        Solver outcome; ``message`` also says whether the starts agreed.
    starts : tuple of dict
        One entry per start: initial guess, status, cost and optimum.
    """

    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    cost: float
    success: bool
    status: str
    message: str
    starts: tuple = field(default=(), repr=False)

    def to_dict(self) -> dict:
        return {
            "x": self.x.tolist(), "u": self.u.tolist(), "lam": self.lam.tolist(),
            "mu": self.mu.tolist(), "cost": float(self.cost), "success": bool(self.success),
            "status": self.status, "message": self.message,
        }


def _initial_guesses(prob: EconomicOCP, n_starts: int, sample_box=None) -> list[np.ndarray]:
    """Deterministic starts: box centre, then a Halton sequence over the sampling box.

    The box is :meth:`EconomicOCP.sampling_box` (bounds where finite, else the
    model's or the call's ``sample_box``, else a unit interval).
    """
    from scipy.stats import qmc

    lo, hi = (prob.replace(sample_box=sample_box) if sample_box is not None else prob).sampling_box()
    pts = [0.5 * (lo + hi)]
    if n_starts > 1:
        sample = qmc.Halton(d=lo.size, scramble=False).random(n_starts)[1:]
        # keep starts away from the bounds, where Ipopt's barrier pushes anyway
        pts += [lo + (0.05 + 0.9 * s) * (hi - lo) for s in sample]
    return pts[:n_starts]


def solve_steady_state(
    prob: EconomicOCP,
    *,
    n_starts: int = 8,
    initial_guesses: Optional[Sequence] = None,
    tol: float = 1e-10,
    agree_tol: float = 1e-5,
    raise_on_failure: bool = False,
    sample_box=None,
) -> SteadyState:
    """Solve the SOP ``min ℓ(x,u) s.t. x = f(x,u), g(x,u) <= 0`` with Ipopt.

    Parameters
    ----------
    prob : EconomicOCP
    n_starts : int
        Number of deterministic starts (box centre plus Halton points).
    initial_guesses : sequence of array_like, optional
        Explicit starts, each a vector ``[x; u]`` of length ``nx + nu``; they
        replace the automatic ones (box centre plus Halton points).
    tol : float
        Ipopt tolerance.
    agree_tol : float
        Two successful starts "agree" when their optima differ by less than
        this (max norm); otherwise ``message`` says so.
    raise_on_failure : bool
        Raise :class:`SolverError` when no start succeeds.
    sample_box : pair of array_like, optional
        Box for the automatic starts where variables are unbounded (see
        :class:`EconomicOCP`); overrides the model's.

    Returns
    -------
    SteadyState
        The best successful start (lowest cost).

    Notes
    -----
    The Lagrangian is ``L̄ = ℓ + λᵀ(f - x) + μᵀ g`` (paper, after eq. L), so
    CasADi's multiplier of the constraint ``f(x,u) - x = 0`` is ``λ̄`` with
    no sign change, and stationarity reads
    ``λ̄ = f_xᵀ λ̄ + ℓ_x + g_xᵀ μ̄`` and ``0 = f_uᵀ λ̄ + ℓ_u + g_uᵀ μ̄``.
    """
    nx, nu = prob.nx, prob.nu
    z = ca.SX.sym("z", nx + nu)
    x, u = z[:nx], z[nx:]
    gcon = ca.vertcat(prob.f(x, u) - x, prob.h(x, u))
    nlp = {"x": z, "f": prob.ell(x, u), "g": gcon}
    opts = {"ipopt": {"print_level": 0, "tol": tol, "sb": "yes", "max_iter": 3000, "bound_relax_factor": 0.0},
            "print_time": False, "error_on_fail": False}
    solver = ca.nlpsol("sop", "ipopt", nlp, opts)
    lbx = np.concatenate([prob.x_lb, prob.u_lb])
    ubx = np.concatenate([prob.x_ub, prob.u_ub])
    lbg = np.concatenate([np.zeros(nx), np.full(prob.nh, -np.inf)])
    ubg = np.zeros(nx + prob.nh)
    guesses = (
        [np.asarray(g, dtype=float).reshape(-1) for g in initial_guesses]
        if initial_guesses is not None
        else _initial_guesses(prob, n_starts, sample_box)
    )
    starts = []
    for z0 in guesses:
        res = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        st = solver.stats()
        starts.append({
            "guess": z0.tolist(), "success": bool(st["success"]),
            "status": st["return_status"], "cost": float(res["f"]),
            "z": np.asarray(res["x"]).reshape(-1), "lam_g": np.asarray(res["lam_g"]).reshape(-1),
            "lam_x": np.asarray(res["lam_x"]).reshape(-1),
        })
    good = [s for s in starts if s["success"]]
    public = tuple({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                    for k, v in s.items() if k in ("guess", "success", "status", "cost", "z")}
                   for s in starts)
    if not good:
        msg = "no start converged: " + "; ".join(sorted({s["status"] for s in starts}))
        if raise_on_failure:
            raise SolverError(f"steady-state problem of {prob.name}: {msg}", starts[0]["status"])
        best = min(starts, key=lambda s: s["cost"])
        success, status = False, best["status"]
    else:
        best = min(good, key=lambda s: s["cost"])
        success, status = True, best["status"]
        far = [s for s in good if np.max(np.abs(s["z"] - best["z"])) > agree_tol]
        if far:
            msg = (f"{len(good)} of {len(starts)} starts converged; {len(far)} of them reached a "
                   f"different point (worst cost {max(s['cost'] for s in far):.6g} vs best "
                   f"{best['cost']:.6g}); the best is kept")
        else:
            msg = (f"{len(good)} of {len(starts)} start{'s' if len(starts) != 1 else ''} converged, "
                   + ("all to the same point" if len(good) > 1 else "to this point"))
        bad = [(i, s) for i, s in enumerate(starts) if not s["success"]]
        if bad:
            msg += "; failed: " + ", ".join(f"start {i} ({s['status']}, cost {s['cost']:.3g})" for i, s in bad)
    zb = best["z"]
    mu = np.concatenate([bound_multipliers(best["lam_x"][:nx], best["lam_x"][nx:]),
                         np.maximum(best["lam_g"][nx:], 0.0)])
    return SteadyState(
        x=zb[:nx].copy(), u=zb[nx:].copy(), lam=best["lam_g"][:nx].copy(), mu=mu,
        cost=float(best["cost"]), success=success, status=status, message=msg, starts=public,
    )


def default_steady_state(prob: EconomicOCP) -> SteadyState:
    """``solve_steady_state(prob, raise_on_failure=True)``, solved once per model (:mod:`lqempc.cache`)."""
    from .cache import cached

    return cached(prob, "default", lambda: solve_steady_state(prob, raise_on_failure=True), "SteadyState")
