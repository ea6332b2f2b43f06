r"""The fallback chain of :class:`lqempc.OCPSolver`: which backends, in which order, and what happens between them.

- :func:`build_chain` — the backends of one OCP for its options, and the notes
  on any left out;
- :class:`ColdRetry` — when Newton–Riccati, declined from a warm start, is
  tried once more from the steady state;
- :func:`polish` — Newton–Riccati steps on the active set of another
  backend's solution;
- :func:`guess_from`, :func:`finished`, :func:`failed` — the guess from a
  warm start and the records of a chain that succeeded or failed.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Optional

import casadi as ca
import numpy as np

from .backends import Guess, IpoptBackend, NewtonBackend, SQPBackend
from ..exceptions import ModelError, SolverError
from .fatrop import FatropBackend
from .nlp import OCPNLP
from ..options import OCPOptions
from ..model.solution import Attempt, OCPSolution
from ..status import Status

__all__ = ["build_chain", "ColdRetry", "polish", "guess_from", "finished", "failed"]


def build_chain(nlp: OCPNLP, opts: OCPOptions, steady_state, terminal=None) -> tuple[list, list]:
    """The backends to try, in order (:class:`lqempc.OCPSolver` Notes), and notes on those left out."""
    notes: list[str] = []
    ipopt = IpoptBackend(nlp, opts.ipopt)
    fatrop = [FatropBackend(nlp, opts.fatrop)] if ca.has_nlpsol("fatrop") and nlp.prob.evaluation != "compose" \
        else []
    if opts.method == "fatrop":
        if not fatrop:
            notes.append("no FATROP: not in this CasADi, or the model's stages are composed (its NLP is written "
                         "out in SX)")
        return fatrop + [ipopt], notes
    if opts.method == "ipopt":
        return [ipopt], notes
    chain = [NewtonBackend(nlp)] if opts.newton else []
    sqp = _sqp_backend(nlp, opts, steady_state, terminal, notes)
    if sqp is not None:
        chain.append(sqp)
    return chain + [ipopt], notes  # FATROP only when asked for: it can loop for ever (lqempc.ocp.fatrop)


def _sqp_backend(nlp: OCPNLP, opts: OCPOptions, steady_state, terminal, notes: list) -> Optional[SQPBackend]:
    from ..lq.dissipativity import storage_for  # cycle: dissipativity -> lq -> ocp
    from ..lq.approximation import linearize

    prob, N = nlp.prob, nlp.N
    if terminal is not None:
        notes.append("no SQP: its storage rotates about the steady state, not about the orbit")
        return None
    if prob.evaluation == "compose":
        notes.append("no SQP: its derivatives are written out in SX, and this model's stages are composed "
                     "(lqempc.model.evaluation); Ipopt solves it on the composed derivatives")
        return None
    if nlp.layout.terminal_equality and nlp.n_equalities > nlp.layout.nw:
        # more equations than unknowns: the SQP failed in every case tried (the reactor at N = 1,
        # even from x̂ = x̄; chains of 16 and 32 tanks), and its infeasible QPs took 83 s (nx = 32)
        # and 759 s (nx = 64, N = 20) to fail; Ipopt refuses such an NLP at once
        notes.append(f"no SQP: x_N = x̄ leaves {nlp.n_equalities} equality constraints for "
                     f"{nlp.layout.nw} unknowns (N·nu = {N * prob.nu} < nx = {prob.nx})")
        return None
    st = opts.storage if opts.storage is not None else storage_for(linearize(prob, steady_state), psd=True)
    if not st.convexifies:
        notes.append(f"no SQP: no convexifying storage (SDP {st.status}, margin {st.margin:.3g})")
        return None
    return SQPBackend(nlp, st.P, opts.sqp)


class ColdRetry:
    """Newton–Riccati declined from a warm start: try it from the steady state before the slower backends.

    Notes
    -----
    A shifted closed-loop guess can sit where the reduced Hessian is
    indefinite although the solution's is not (van de Vusse, its input bound
    active: every warm step declined and fell to Ipopt, at 2–3× the cost of
    Newton from the steady state, which found the same solution to 1e-8).
    Not along an orbit, where the steady state is no guess.  Kept only while
    it pays: over the last retries, the share :math:`p` that succeeded times
    the median time of the backend that solved instead must exceed the
    retries' mean time (on the jacketed CSTR a retry that succeeds takes
    35 ms, Ipopt 20 ms, so it stops).
    """

    def __init__(self, enabled: bool = True, memory: int = 8):
        self.enabled = enabled
        self.retries: deque = deque(maxlen=memory)   # (time, success) of the last retries
        self.fallback: deque = deque(maxlen=memory)  # times of the backends that solved after a retry failed

    def wanted(self, backend, warm_start) -> bool:
        """Whether to retry ``backend`` from the steady state now."""
        if not (self.enabled and isinstance(backend, NewtonBackend) and warm_start is not None):
            return False
        recent, fallback = list(self.retries), list(self.fallback)
        if len(recent) < 2 or not fallback:
            return True  # too little seen to judge: try
        p = sum(ok for _, ok in recent) / len(recent)
        return p * float(np.median(fallback)) > float(np.mean([t for t, _ in recent]))

    def record_retry(self, att: Attempt, success: bool) -> Attempt:
        """Remember a retry; its attempt, marked as started from the steady state."""
        self.retries.append((att.time, success))
        return Attempt(att.solver, att.status, ("from the steady state: " + att.reason).rstrip(": "), att.time)

    def record_fallback(self, backend, att: Attempt, success: bool) -> None:
        """Remember the time of a later backend that solved where retries had been tried."""
        if self.retries and success and not isinstance(backend, NewtonBackend):
            self.fallback.append(att.time)


def polish(backends: list, layout, x0: np.ndarray, sol: OCPSolution) -> tuple[OCPSolution, float]:
    """Newton–Riccati steps from a solution of the SQP or Ipopt, on its active set.

    An interior-point solution stops about ``√tol`` inside weakly active
    rows, and at nearly dependent ones its accuracy is that of its barrier;
    one or two Newton steps on the KKT conditions of its active set reach
    round-off.  The polished point replaces the solver's only if it is a
    certified KKT point (as every Newton result) no costlier than it.
    """
    newton = next((b for b in backends if isinstance(b, NewtonBackend)), None)
    if newton is None:
        return sol, 0.0
    try:
        pol, att = newton.solve(x0, Guess(layout.pack(sol.x, sol.u, sol.u_terminal), sol.lam, sol.mu,
                                          sol.terminal_multiplier))
    except Exception:  # the polish is an optimisation: the solver's point stands
        return sol, 0.0
    tol = 1e-9 * max(1.0, abs(sol.cost))
    if pol is None or not pol.success or not pol.cost <= sol.cost + tol:
        return sol, att.time
    return replace(pol, solver=sol.solver, iterations=sol.iterations,
                   message=f"{sol.message}, polished by newton-riccati ({pol.iterations} steps)"), att.time


def guess_from(nlp: OCPNLP, x0: np.ndarray, warm_start) -> Guess:
    """The starting point: the steady-state guess, a previous solution with its multipliers, or a vector."""
    L = nlp.layout
    if warm_start is None:
        return Guess(nlp.initial_guess(x0))
    if isinstance(warm_start, OCPSolution):
        w = L.pack(warm_start.x, warm_start.u, warm_start.u_terminal)
        if warm_start.lam.shape == (nlp.N + 1, nlp.prob.nx) and np.all(np.isfinite(warm_start.lam)):
            return Guess(w, warm_start.lam, warm_start.mu, warm_start.terminal_multiplier)
        return Guess(w)
    w = np.asarray(warm_start, float).reshape(-1)
    if w.size != L.nw:
        raise ModelError(f"warm_start must have {L.nw} entries, got {w.size}")
    return Guess(w)


def _note(notes: list, attempts: list) -> str:
    parts = list(notes) + [f"{a.solver} {a.status}" + (f" ({a.reason})" if a.reason else "") for a in attempts]
    return "; ".join(parts)


def finished(sol: OCPSolution, notes: list, attempts: list, total: float) -> OCPSolution:
    """A successful solution with the record of the backends tried before it."""
    note = _note(notes, attempts)
    msg = sol.message + (f" (before: {note})" if note else "")
    return replace(sol, message=msg, solve_time=total, attempts=tuple(attempts))


def failed(nlp: OCPNLP, guess: Guess, last: Optional[OCPSolution], notes: list, attempts: list, total: float,
           raise_on_failure: bool) -> OCPSolution:
    """The chain failed: the last point returned (or the guess), every reason, or a :class:`SolverError`."""
    note = _note(notes, attempts)
    if last is None:  # nothing returned a point: report the guess, with every reason
        X, U, uN = nlp.layout.unpack(guess.w)
        nan = lambda shape: np.full(shape, np.nan)
        last = OCPSolution(x=X.copy(), u=U.copy(), lam=nan((nlp.N + 1, nlp.prob.nx)),
                           mu=nan((nlp.N + 1, nlp.prob.ng)), cost=float("nan"), success=False,
                           status=attempts[-1].status if attempts else Status.FAILED,
                           message="every method failed", solver=attempts[-1].solver if attempts else "",
                           solve_time=total, scheme=nlp.scheme, u_terminal=uN)
    msg = f"{last.message} ({note})" if note else last.message
    sol = replace(last, message=msg, solve_time=total, attempts=tuple(attempts), success=False)
    if raise_on_failure:
        raise SolverError(f"OCP (N={nlp.N}, scheme {nlp.scheme.value}) of {nlp.prob.name}: {msg}", sol.status)
    return sol
