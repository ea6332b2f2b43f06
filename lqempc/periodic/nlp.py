"""The P-periodic problem as one CasADi NLP per (model, period), built once and solved from many guesses."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..core.multipliers import split_two_sided
from ..noise import quiet
from ..model.problem import EconomicOCP
from .stage import stage_derivatives

__all__ = ["OrbitNLP", "orbit_nlp", "IPOPT_ORBIT", "MAX_PERIODS"]

#: Ipopt settings of the periodic problem (those of the steady-state problem, with fewer iterations)
IPOPT_ORBIT = {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 400, "bound_relax_factor": 0.0}


class OrbitNLP:
    r"""The periodic problem of one model and period ``P``; its solver is parametric in nothing but the guess.

    Decision vector ``w = [x_0, …, x_{P-1}, u_0, …, u_{P-1}]``; constraints
    ``f(x_k, u_k) - x_{(k+1) mod P} = 0`` then ``h(x_k, u_k) <= 0``; the
    box bounds hold at every stage.  The objective is the *sum*
    :math:`\sum_k \ell(x_k, u_k)`, so that CasADi's multiplier of the
    ``k``-th gap is :math:`\lambda_{k+1}` of lqempc's convention with no
    scaling (:class:`lqempc.periodic.PeriodicOrbit`, Notes).
    """

    def __init__(self, prob: EconomicOCP, P: int, ipopt: "dict | None" = None):
        self.prob, self.P = prob, P
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        if prob.evaluation == "compose":  # the composed stages' derivatives (lqempc.model.stage_nlp)
            self.solver = _stage_orbit_nlp(prob, P).solver(f"orbit_{P}", {**IPOPT_ORBIT, **(ipopt or {})})
        else:
            x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
            stage = ca.Function("stage", [x, u], [prob.f(x, u), prob.ell(x, u), prob.h(x, u)])
            w = ca.MX.sym("w", P * (nx + nu))
            X = ca.reshape(w[:P * nx], nx, P)
            U = ca.reshape(w[P * nx:], nu, P)
            F, L, H = stage.map(P)(X, U)
            gaps = F - ca.horzcat(X[:, 1:], X[:, :1])
            opts = {"ipopt": {**IPOPT_ORBIT, **(ipopt or {})}, "print_time": False, "error_on_fail": False,
                    "expand": True}
            self.solver = ca.nlpsol(f"orbit_{P}", "ipopt", {"x": w, "f": ca.sum2(L),
                                                            "g": ca.vertcat(ca.vec(gaps), ca.vec(H))}, opts)
        self.lbw = self.pack(np.tile(prob.x_lb, (P, 1)), np.tile(prob.u_lb, (P, 1)))
        self.ubw = self.pack(np.tile(prob.x_ub, (P, 1)), np.tile(prob.u_ub, (P, 1)))
        self.lbg = np.concatenate([np.zeros(P * nx), np.full(P * nh, -np.inf)])
        self.ubg = np.zeros(P * (nx + nh))
        self.stages = stage_derivatives(prob)

    def pack(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(X, float).reshape(-1), np.asarray(U, float).reshape(-1)])

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.asarray(w, float).reshape(-1)
        n = self.P * self.prob.nx
        return w[:n].reshape(self.P, self.prob.nx), w[n:].reshape(self.P, self.prob.nu)

    def solve(self, X0: np.ndarray, U0: np.ndarray) -> dict:
        """Ipopt from ``(X0, U0)``: states, inputs, adjoints and ``μ`` in lqempc's convention, and the outcome."""
        prob, P = self.prob, self.P
        nx, nh = prob.nx, prob.nh
        w0 = np.clip(self.pack(X0, U0), self.lbw, self.ubw)
        t0 = time.perf_counter()
        with quiet():  # NaN warnings where a guess leaves the model's domain
            res = self.solver(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        st = self.solver.stats()
        X, U = self.unpack(res["x"])
        lam_g = np.asarray(res["lam_g"], float).reshape(-1)
        lam = np.roll(lam_g[:P * nx].reshape(P, nx), 1, axis=0)  # gap k carries λ_{k+1}
        lX, lU = self.unpack(res["lam_x"])
        (xu, xl), (uu, ul) = split_two_sided(lX), split_two_sided(lU)
        mu = np.hstack([xu, xl, uu, ul, np.maximum(lam_g[P * nx:].reshape(P, nh), 0.0)])
        return {"X": X, "U": U, "lam": lam, "mu": mu, "cost": float(res["f"]), "success": bool(st["success"]),
                "return_status": str(st["return_status"]), "iterations": int(st.get("iter_count", 0)),
                "time": time.perf_counter() - t0}


def _stage_orbit_nlp(prob: EconomicOCP, P: int):
    """The periodic problem as a :class:`lqempc.model.stage_nlp.StageNLP` (models whose stages are composed)."""
    from ..model.stage_nlp import Block, StageNLP

    nx, nu = prob.nx, prob.nu
    xi = lambda k: np.arange(k * nx, (k + 1) * nx)
    ui = lambda k: P * nx + np.arange(k * nu, (k + 1) * nu)
    blocks = [Block("dynamics", points=tuple(range(P)), nxt=tuple(xi((k + 1) % P) for k in range(P)))]
    if prob.nh:
        blocks.append(Block("path", points=tuple(range(P))))
    return StageNLP(prob, P * (nx + nu), 0, [(xi(k), ui(k)) for k in range(P)], blocks, [1.0] * P)


#: periods whose solvers are kept per model (least recently used dropped first)
MAX_PERIODS = 24


def orbit_nlp(prob: EconomicOCP, P: int) -> OrbitNLP:
    """The :class:`OrbitNLP` of ``(prob, P)``, built once.

    All periods of a model share one entry of :mod:`lqempc.core.cache` (an inner
    store of :data:`MAX_PERIODS`), so that a search over twenty periods does
    not push the model's steady state and OCP solvers out of its entries.
    """
    from collections import OrderedDict

    from ..core.cache import BUILDS, cached, make_key

    store = cached(prob, make_key("OrbitNLPs"), OrderedDict, "OrbitNLPs")
    if P not in store:
        store[P] = OrbitNLP(prob, P)
        BUILDS["OrbitNLP"] += 1
        while len(store) > MAX_PERIODS:
            store.popitem(last=False)
    store.move_to_end(P)
    return store[P]
