r"""The methods of :class:`lqempc.OCPSolver`'s fallback chain, behind one interface.

Every backend has a ``name``, a ``usable`` flag and
``solve(x0, guess) -> (solution or None, Attempt)``: a solution (successful or
not) with the record of the attempt, or ``None`` with the reason it declined.
A backend that meets a case it does not cover declines; an exception inside it
is the chain's business (:meth:`lqempc.OCPSolver.solve` records it and hands
over), never the caller's.

- :class:`NewtonBackend` — full Newton steps on the KKT conditions of the
  unrotated OCP with the inequalities left out (:mod:`lqempc.ocp.newton.method`); its
  result is used only when it satisfies every inequality.
- :class:`SQPBackend` — CasADi's ``sqpmethod`` with ``qrqp`` on the
  storage-rotated OCP, exact Hessian, built on first need.
- :class:`IpoptBackend` — Ipopt on the plain NLP in scaled variables
  (:meth:`lqempc.ocp.nlp.OCPNLP.scaled_nlp`: the same iterates in any units),
  the last resort; a run that reports infeasibility or fails is decided by
  further runs with the other barrier update.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Optional

import casadi as ca
import numpy as np

from ..core.multipliers import rotate_adjoints
from .newton.method import RiccatiNewton
from .nlp import OCPNLP
from .nlp_derivatives import RotatedDerivatives
from ..noise import quiet
from ..model.solution import Attempt, OCPSolution
from ..status import Status, ipopt_status, sqpmethod_status

__all__ = ["Guess", "NewtonBackend", "SQPBackend", "IpoptBackend", "MAX_SQP_FAILURES", "IPOPT_DEFAULTS"]

#: after this many consecutive failures the SQP is no longer tried by its OCPSolver
MAX_SQP_FAILURES = 2
#: lqempc's Ipopt settings (a user's ``OCPOptions.ipopt`` is merged over them)
IPOPT_DEFAULTS = {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 500, "bound_relax_factor": 0.0,
                  "mu_strategy": "adaptive"}


@dataclass(frozen=True)
class Guess:
    """A starting point in the NLP's layout, with multipliers in lqempc's convention when known."""

    w: np.ndarray
    lam: Optional[np.ndarray] = None
    mu: Optional[np.ndarray] = None
    nu: Optional[np.ndarray] = None

    @property
    def has_duals(self) -> bool:
        return self.lam is not None and self.mu is not None


class NewtonBackend:
    """Newton–Riccati (:class:`lqempc.ocp.newton.method.RiccatiNewton`): exact where no inequality is active."""

    name = "newton-riccati"
    usable = True

    def __init__(self, nlp: OCPNLP, tol: float = 1e-10):
        self.nlp = nlp
        self.newton = RiccatiNewton(nlp.prob, nlp.N, nlp.scheme, nlp.ss, tol=tol)

    def solve(self, x0: np.ndarray, guess: Guess) -> tuple[Optional[OCPSolution], Attempt]:
        nlp = self.nlp
        X, U, uN = nlp.layout.unpack(guess.w)
        if uN is None and nlp.layout.aux:
            uN = nlp.ss.u
        t0 = time.perf_counter()
        with quiet():  # a model evaluated outside its domain (an integrator failing) reports here
            r = self.newton.solve(x0, X, U, guess.lam, uN, guess.nu, guess.mu)
        dt = time.perf_counter() - t0
        if not r.success:
            return None, Attempt(self.name, Status.DECLINED, r.status, dt)
        n_act = int(r.active.sum()) if r.active is not None else 0
        sol = OCPSolution(
            x=r.X.copy(), u=r.U.copy(), lam=r.lam.copy(), mu=r.mu.copy(), cost=r.cost,
            success=True, status=Status.SOLVED,
            message=(f"newton-riccati: converged after {r.iterations} iterations, "
                     + (f"{n_act} rows active" if n_act else "no inequality active")),
            solver=self.name, solve_time=dt, scheme=nlp.scheme, terminal_multiplier=r.nu,
            u_terminal=None if r.uN is None else np.array(r.uN, float), iterations=r.iterations)
        return sol, Attempt(self.name, Status.SOLVED, "", dt)


class SQPBackend:
    """``sqpmethod``/``qrqp`` on the storage-rotated OCP (:meth:`lqempc.ocp.nlp.OCPNLP.hess_lag`).

    The rotation by a storage ``P ⪰ 0`` with ``W̃(P) ⪰ 0`` makes the
    Lagrangian Hessian positive definite near the turnpike, which a
    convex-QP-based SQP needs; it stops being tried after
    :data:`MAX_SQP_FAILURES` consecutive failures.
    """

    name = "sqpmethod/qrqp"

    def __init__(self, nlp: OCPNLP, P: np.ndarray, options: "dict | None" = None):
        self.nlp, self.P, self.options = nlp, P, dict(options or {})
        self.failures = 0
        self._solver = None

    @property
    def usable(self) -> bool:
        return self.failures < MAX_SQP_FAILURES

    def build(self) -> None:
        if self._solver is not None:
            return
        nlp, P = self.nlp, self.P
        problem, der = nlp.nlp(P), RotatedDerivatives(nlp)
        # qrqp's iteration cap: a QP that needs more is a failing SQP, which Ipopt then
        # takes over (uncapped, a singular KKT matrix kept qrqp busy for seconds)
        opts = {"qpsol": "qrqp", "qpsol_options": {"print_iter": False, "print_header": False,
                                                   "error_on_fail": False, "max_iter": 200},
                "print_time": False, "print_header": False, "print_iteration": False,
                "print_status": False, "max_iter": 50, "tol_pr": 1e-9, "tol_du": 1e-9,
                "min_step_size": 1e-16, "error_on_fail": False,
                "hess_lag": der.hess_lag(P), "jac_fg": der.jac_fg(problem, P)}
        opts.update(self.options)
        self._solver = ca.nlpsol(f"ocp_sqp_{nlp.scheme.value}_{nlp.N}", "sqpmethod", problem, opts)

    def solve(self, x0: np.ndarray, guess: Guess) -> tuple[Optional[OCPSolution], Attempt]:
        self.build()
        nlp = self.nlp
        L = nlp.layout
        args = dict(nlp.args(x0), x0=guess.w)
        if guess.has_duals:
            lam_g, lam_w = L.pack_multipliers(guess.lam, guess.mu, guess.nu)
            dX = L.unpack(guess.w)[0] - nlp.ss.x
            lam_rot = rotate_adjoints(guess.lam, dX, self.P)
            lam_g[L.i_init] = lam_rot[0]
            lam_g[L.i_dyn] = lam_rot[1:].reshape(-1)
            args.update(lam_g0=lam_g, lam_x0=lam_w)
        t0 = time.perf_counter()
        try:
            with quiet():
                res = self._solver(**args)
        finally:
            dt = time.perf_counter() - t0
        st = self._solver.stats()
        status = sqpmethod_status(st.get("return_status", ""), bool(st.get("success", False)))
        sol = nlp.solution(res, st, dt, self.name, self.P, status)
        self.failures = 0 if sol.success else self.failures + 1
        reason = "" if sol.success else f"{st.get('return_status')}"
        return sol, Attempt(self.name, sol.status, reason, dt)


class IpoptBackend:
    """Ipopt on the plain (unrotated) NLP, expanded to SX; built on first need.

    Notes
    -----
    Ipopt's "infeasible" is local: its restoration phase met a point of
    locally minimal constraint violation.  Where a run ends that way, its
    restoration or step computation fails, or it runs out of iterations,
    Ipopt runs again with the other barrier update (``mu_strategy`` monotone
    for adaptive and back), from the same start and then from the model
    simulated with the steady input (:meth:`lqempc.ocp.nlp.OCPNLP.simulated_guess`);
    only if both fail is the first run's status reported.  A Haldane chemostat
    (Henson & Seborg's parameters, the dilution rate at most 0.36 1/h,
    scheme (ii), N = 10): from ``x̂ = (3.0, 0.05)`` the adaptive run
    reported infeasible, the monotone one solved it (cost -3.7695); from
    ``(4.0, 0.05)`` (the cost integrated over each interval) the adaptive
    run spent its 500 iterations, the monotone one solved it in 131.  With
    a one-hour sample and ``ℓ = -D X`` (scheme (iii), x̂ = (3.685, 0.0352)):
    adaptive ran out of iterations from the steady-state guess, monotone
    reported infeasible from it and solved from the simulated start
    (cost -11.355).
    """

    name = "ipopt"
    usable = True
    #: Ipopt outcomes that say nothing certain about the NLP, decided by further runs
    SECOND_OPINION = ("Infeasible_Problem_Detected", "Restoration_Failed", "Error_In_Step_Computation",
                      "Maximum_Iterations_Exceeded")

    def __init__(self, nlp: OCPNLP, options: "dict | None" = None):
        self.nlp = nlp
        opts = dict(IPOPT_DEFAULTS)
        if nlp.layout.terminal_equality:
            # x_N = x̄ is rank-deficient whenever (A, B) has uncontrollable modes (the reactor):
            # always regularise the constraint block of Ipopt's KKT system
            opts["perturb_always_cd"] = "yes"
        opts.update(options or {})
        self.options = opts
        self._solvers: dict = {}
        self._scales = None  # (d_w, r_g, c) of the scaled NLP Ipopt solves (OCPNLP.scaled_nlp)

    @property
    def other_mu_strategy(self) -> str:
        """The barrier update of the further runs: monotone, or adaptive where the options ask for monotone."""
        return "adaptive" if self.options.get("mu_strategy") == "monotone" else "monotone"

    def _solver(self, second: bool = False):
        """The Ipopt of the NLP; ``second``: with the other barrier update (built on first need)."""
        if second not in self._solvers:
            nlp, opts = self.nlp, dict(self.options)
            if second:
                opts["mu_strategy"] = self.other_mu_strategy
            name = f"ocp_{nlp.scheme.value}_{nlp.N}" + ("_second" if second else "")
            if nlp.prob.evaluation == "compose":  # the composed stages' derivatives (lqempc.model.stage_nlp)
                self._scales = self._scales or nlp.scales()
                self._solvers[second] = nlp.stage_nlp(self._scales).solver(name, opts)
                return self._solvers[second]
            if self._scales is None:
                problem, *self._scales = nlp.scaled_nlp()
            else:
                problem = nlp.scaled_nlp()[0]
            self._solvers[second] = ca.nlpsol(name, "ipopt", problem, {
                "ipopt": opts, "print_time": False, "error_on_fail": False, "expand": True})
        return self._solvers[second]

    def build(self) -> None:
        self._solver()

    def solve(self, x0: np.ndarray, guess: Guess) -> tuple[Optional[OCPSolution], Attempt]:
        sol, att, first = self._run(x0, guess, False)
        if sol.success or first not in self.SECOND_OPINION:
            return sol, att
        mu = self.other_mu_strategy
        spent, tried = att.time, []
        simulated = self.nlp.simulated_guess(x0)
        for start, w in (("the same start", guess.w), ("the simulated start", simulated)):
            if w is None:
                continue
            again, att2, text = self._run(x0, Guess(w), True)
            spent += att2.time
            if again.success:
                msg = f"{again.message} (mu_strategy {mu} from {start}; the first run: {first})"
                return replace(again, message=msg, solve_time=spent), Attempt(self.name, again.status, "", spent)
            tried.append(f"{text} from {start}")
        reason = f"{first}; with mu_strategy {mu}: " + ", ".join(tried)
        return replace(sol, solve_time=spent), Attempt(self.name, sol.status, reason, spent)

    def _run(self, x0: np.ndarray, guess: Guess, second: bool):
        nlp, S = self.nlp, self._solver(second)
        d, r, c = self._scales
        a = nlp.args(x0)
        with np.errstate(invalid="ignore"):  # infinite bounds stay infinite
            args = dict(p=a["p"], lbx=a["lbx"] / d, ubx=a["ubx"] / d, lbg=a["lbg"] / r, ubg=a["ubg"] / r,
                        x0=np.asarray(guess.w, float) / d)
        t0 = time.perf_counter()
        try:
            with quiet():
                res = OCPNLP.unscale(S(**args), d, r, c)
        finally:
            dt = time.perf_counter() - t0
        st = S.stats()
        text = str(st.get("return_status", ""))
        status = ipopt_status(text, bool(st.get("success", False)))
        sol = nlp.solution(res, st, dt, self.name, None, status)
        return sol, Attempt(self.name, sol.status, "" if sol.success else text, dt), text
