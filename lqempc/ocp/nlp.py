"""The nonlinear OCP (the paper's equation (1)) as an NLP: variables, bounds, objective, constraints, derivatives.

:class:`OCPNLP` builds, for one (model, N, scheme, steady state), the CasADi
expressions every backend of :class:`lqempc.OCPSolver` solves: the plain NLP
(Ipopt, FATROP) and the storage-rotated one with hand-assembled derivatives
(the SQP), in the layout of :class:`lqempc.model.layout.OCPLayout`; and it maps a
CasADi result back to an :class:`lqempc.OCPSolution` in lqempc's multiplier
convention.  It solves nothing itself.
"""

from __future__ import annotations

from typing import Optional

import casadi as ca
import numpy as np

from ..model.layout import OCPLayout
from ..core.multipliers import unrotate_adjoints
from ..model.problem import EconomicOCP, Scheme
from ..model.solution import OCPSolution
from ..status import Status
from ..steady.sop import SteadyState

__all__ = ["OCPNLP"]


class OCPNLP:
    r"""The NLP of one (model, N, scheme, steady state).

    Notes
    -----
    Path constraints are imposed at :math:`k = 0..N` (the paper's eq. (1d)).
    At :math:`k = N` the paper's :math:`g(x_N, u_N)` has no :math:`u_N` in the
    OCP; lqempc reads it as ":math:`x_N` lies in the x-projection of
    :math:`\mathbb Z`": the state bounds hold at :math:`x_N` and, when the
    model has constraints :math:`h`, an auxiliary :math:`u_N` within the input
    bounds must satisfy :math:`h(x_N, u_N) \le 0` (:math:`u_N` enters nothing
    else).  At :math:`k = 0` the state bounds are not imposed on :math:`x_0`:
    :math:`x_0 = \hat x` is fixed and already lies inside them (imposing both
    would make the multipliers of :math:`x_0` non-unique).

    **Rotation.**  With a storage :math:`P` lqempc adds to stage :math:`k`

    .. math:: \tfrac12 \Delta x_k^\top P \Delta x_k
              - \tfrac12 (f(x_k,u_k) - \bar x)^\top P (f(x_k,u_k) - \bar x)

    and :math:`\tfrac12 \Delta x_N^\top P \Delta x_N` at the end (not in
    scheme (i), where :math:`x_N` is fixed).  On the feasible set the sum
    telescopes to :math:`\tfrac12 \Delta x_0^\top P \Delta x_0`; adjoints map
    back as :math:`\lambda_k = \tilde\lambda_k - P\Delta x_k`.
    """

    def __init__(self, prob: EconomicOCP, N: int, scheme: Scheme, steady_state: SteadyState):
        self.prob, self.N, self.scheme, self.ss = prob, N, scheme, steady_state
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        te = scheme is Scheme.TERMINAL_EQUALITY
        self.layout = L = OCPLayout(nx, nu, nh, N, te)
        self.lbg = np.concatenate([np.zeros(L.i_h.start), np.full((N + 1) * nh, -np.inf),
                                   np.zeros(L.i_term.stop - L.i_term.start)])
        self.ubg = np.zeros(L.ng)
        inf = np.full(nx, np.inf)
        self.lbw = L.pack(np.vstack([-inf] + [prob.x_lb] * N), np.tile(prob.u_lb, (N, 1)), prob.u_lb)
        self.ubw = L.pack(np.vstack([inf] + [prob.x_ub] * N), np.tile(prob.u_ub, (N, 1)), prob.u_ub)

    @property
    def n_equalities(self) -> int:
        return self.layout.i_h.start + (self.layout.i_term.stop - self.layout.i_term.start)

    def args(self, x0: np.ndarray) -> dict:
        """Bounds and parameter of a CasADi ``nlpsol`` call from ``x̂ = x0``."""
        return dict(p=x0, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)

    def initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """Default guess: ``x_0 = x̂``, the steady state elsewhere."""
        ss, N = self.ss, self.N
        X = np.tile(ss.x, (N + 1, 1))
        X[0] = x0
        return self.layout.pack(X, np.tile(ss.u, (N, 1)), ss.u)

    def simulated_guess(self, x0: np.ndarray) -> Optional[np.ndarray]:
        """The model simulated from ``x̂`` with the steady input, each state clipped to its box (no gaps but
        where it was clipped), or None where the model fails along the way."""
        ss, N, prob = self.ss, self.N, self.prob
        X = [np.asarray(x0, float).reshape(-1)]
        with np.errstate(all="ignore"):
            try:
                for _ in range(N):
                    X.append(np.clip(np.asarray(prob.f(X[-1], ss.u), float).reshape(-1), prob.x_lb, prob.x_ub))
            except RuntimeError:
                return None
        X = np.array(X)
        return self.layout.pack(X, np.tile(ss.u, (N, 1)), ss.u) if np.all(np.isfinite(X)) else None

    def solution(self, res: dict, stats: dict, dt: float, solver: str, P: Optional[np.ndarray],
                 status: Status) -> OCPSolution:
        """An :class:`OCPSolution` from a CasADi result (``P``: the rotation it was solved with)."""
        L = self.layout
        w = np.asarray(res["x"]).reshape(-1)
        X, U, uN = L.unpack(w)
        lam, mu, nu_t = L.multipliers(res["lam_g"], res["lam_x"])
        cost = float(res["f"])
        if P is not None:
            dX = X - self.ss.x
            lam = unrotate_adjoints(lam, dX, P)
            cost -= 0.5 * float(dX[0] @ P @ dX[0])  # the rotation sums to ½Δx_0ᵀPΔx_0
        finite = bool(np.all(np.isfinite(w)) and np.all(np.isfinite(lam)))
        ok = status is Status.SOLVED and finite
        if status is Status.SOLVED and not finite:
            status = Status.FAILED
        text = str(stats.get("return_status", "unknown"))
        its = int(stats.get("iter_count", 0))
        msg = f"{solver}: {text} after {its} iterations" if ok else f"{solver} failed: {text}"
        return OCPSolution(x=X.copy(), u=U.copy(), lam=lam, mu=mu, cost=cost, success=ok, status=status,
                           message=msg, solver=solver, solve_time=dt, scheme=self.scheme,
                           terminal_multiplier=nu_t, u_terminal=None if uN is None else uN.copy(), iterations=its)

    def stage(self, P: Optional[np.ndarray]) -> ca.Function:
        """``(x, u) -> (f, ℓ + rotation, h)`` of one stage in SX, expanded once for every N."""
        prob, xb = self.prob, self.ss.x
        x, u = ca.SX.sym("x", prob.nx), ca.SX.sym("u", prob.nu)
        fx, ell = prob.f(x, u), prob.ell(x, u)
        if P is not None:
            ell += 0.5 * ca.bilin(P, x - xb, x - xb) - 0.5 * ca.bilin(P, fx - xb, fx - xb)
        return ca.Function("stage", [x, u], [fx, ell, prob.h(x, u)])

    def scales(self) -> tuple:
        """``(d_w, r_g, c)``: each variable's, each constraint row's and the cost's scale (:mod:`lqempc.model.scaling`)
        in this layout; the Ipopt backend solves the NLP in ``w / d_w``, ``g / r_g``, ``f / c`` so that its
        iterates, tolerances and verdicts are the same in any units."""
        from ..lq.approximation import linearize

        L, N, nh = self.layout, self.N, self.prob.nh
        sc = linearize(self.prob, self.ss).scaling
        sx, su, sh = sc.x, sc.u, sc.rows[2 * (self.prob.nx + self.prob.nu):]
        d = L.pack(np.tile(sx, (N + 1, 1)), np.tile(su, (N, 1)), su)
        r = np.concatenate([np.tile(sx, N + 1), np.tile(sh, N + 1) if nh else np.zeros(0),
                            sx if L.terminal_equality else np.zeros(0)])
        return d, r, float(sc.cost)

    def stage_nlp(self, scales=None):
        """This NLP (unrotated) as a :class:`lqempc.model.stage_nlp.StageNLP`: Ipopt on the stage evaluator, for
        models whose stages are composed (:mod:`lqempc.model.evaluation`)."""
        import scipy.sparse as spm

        from ..model.stage_nlp import Block, StageNLP

        prob, L, N, ss = self.prob, self.layout, self.N, self.ss
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        xi = lambda k: np.arange(k * nx, (k + 1) * nx)
        ui = lambda k: L.nX + np.arange(k * nu, (k + 1) * nu)
        points = [(xi(k), ui(k)) for k in range(N)]
        if L.aux:
            points.append((xi(N), L.nX + L.nU + np.arange(nu)))
        first = spm.csr_matrix((-np.ones(nx), (np.arange(nx), xi(0))), shape=(nx, L.nw))
        blocks = [Block("linear", A=first, Ap=spm.identity(nx, format="csr"), b=np.zeros(nx)),
                  Block("dynamics", points=tuple(range(N)), nxt=tuple(xi(k + 1) for k in range(N)))]
        if L.aux:
            blocks.append(Block("path", points=tuple(range(N + 1))))
        if L.terminal_equality:
            last = spm.csr_matrix((np.ones(nx), (np.arange(nx), xi(N))), shape=(nx, L.nw))
            blocks.append(Block("linear", A=last, b=-ss.x))
        c = np.zeros(L.nw)
        if self.scheme is Scheme.LINEAR_PENALTY:
            c[xi(N)] = ss.lam
        sigma = [1.0] * N + ([0.0] if L.aux else [])
        return StageNLP(prob, L.nw, nx, points, blocks, sigma, c=c, scales=scales)

    def scaled_nlp(self) -> tuple:
        """The plain NLP in scaled variables: ``(nlp, d_w, r_g, c)`` with ``w = d_w w̃``, rows ``g / r_g`` and
        the objective ``f / c`` (:meth:`scales`); :meth:`unscale` maps a result back."""
        d, r, c = self.scales()
        base = self.nlp(None)
        ws = ca.MX.sym("w_scaled", self.layout.nw)
        f, g = ca.Function("ocp_unscaled", [base["x"], base["p"]], [base["f"], base["g"]])(ws * ca.DM(d), base["p"])
        return {"x": ws, "p": base["p"], "f": f / c, "g": g / ca.DM(r)}, d, r, c

    @staticmethod
    def unscale(res: dict, d: np.ndarray, r: np.ndarray, c: float) -> dict:
        """A CasADi result of :meth:`scaled_nlp` in the original variables and multipliers:
        ``w = d w̃``, ``λ_g = c λ̃_g / r``, ``λ_x = c λ̃_x / d``, ``f = c f̃``."""
        return {"x": np.asarray(res["x"]).reshape(-1) * d, "lam_g": c * np.asarray(res["lam_g"]).reshape(-1) / r,
                "lam_x": c * np.asarray(res["lam_x"]).reshape(-1) / d, "f": c * float(res["f"])}

    def nlp(self, P: Optional[np.ndarray]) -> dict:
        """The NLP in the layout of :class:`~lqempc.model.layout.OCPLayout`, rotated by ``P`` when given.

        The stages are one SX function mapped over the horizon inside an MX
        graph, so the graph's size does not grow with the density of ``P``.
        The SQP gets its derivatives from
        :class:`lqempc.ocp.nlp_derivatives.RotatedDerivatives`; Ipopt expands the (unrotated) graph to SX.
        """
        prob, ss, L, N = self.prob, self.ss, self.layout, self.N
        nx, nu = prob.nx, prob.nu
        w = ca.MX.sym("w", L.nw)
        xhat = ca.MX.sym("xhat", nx)
        X = ca.reshape(w[:L.nX], nx, N + 1)
        U = ca.reshape(w[L.nX:L.nX + L.nU], nu, N)
        F, ell, H = self.stage(P).map(N)(X[:, :N], U)
        J = ca.sum2(ell)
        if self.scheme is Scheme.LINEAR_PENALTY:
            J += ca.dot(ss.lam, X[:, N])
        if P is not None and self.scheme is not Scheme.TERMINAL_EQUALITY:
            J += 0.5 * ca.bilin(P, X[:, N] - ss.x, X[:, N] - ss.x)
        g = [xhat - X[:, 0], ca.vec(F - X[:, 1:])]
        if L.aux:
            g += [ca.vec(H), prob.h(X[:, N], w[L.nX + L.nU:])]
        if self.scheme is Scheme.TERMINAL_EQUALITY:
            g.append(X[:, N] - ss.x)
        return {"x": w, "p": xhat, "f": J, "g": ca.vertcat(*g)}

