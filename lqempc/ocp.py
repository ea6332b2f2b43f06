"""The nonlinear OCP (eq. original_ocp) for the three schemes, with CasADi/Ipopt."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import casadi as ca
import numpy as np

from .exceptions import ModelError, SolverError
from .multipliers import merge_two_sided, rotate_adjoints, split_two_sided, unrotate_adjoints
from .newton import RiccatiNewton
from .problem import EconomicOCP, Scheme, as_scheme, check_horizon, check_state
from .steady_state import SteadyState, default_steady_state

__all__ = ["OCPSolution", "OCPSolver", "solve_ocp", "shift_solution", "ocp_solver", "METHODS"]


@dataclass(frozen=True)
class OCPSolution:
    """Primal-dual solution of an OCP (nonlinear or LQ), in absolute coordinates.

    Attributes
    ----------
    x : ndarray, shape (N+1, nx)
    u : ndarray, shape (N, nu)
    lam : ndarray, shape (N+1, nx)
        Adjoints ``λ_0..λ_N``; ``λ_0`` multiplies ``x̂ - x_0`` and ``λ_{k+1}``
        multiplies ``f(x_k,u_k) - x_{k+1}`` (README, "Multiplier convention").
    mu : ndarray, shape (N+1, ng)
        ``μ_k >= 0`` for the rows of ``g`` at ``k = 0..N``
        (order of :meth:`EconomicOCP.g_names`).
    cost : float
        Objective value ``Σ ℓ + V_f`` of the problem that was solved.
    success : bool
    status, message : str
        The solver's own status text, and a readable note.
    solver : str
    solve_time : float
        Wall time of the solve call, seconds.
    scheme : Scheme
    terminal_multiplier : ndarray or None
        ``ν`` of ``x_N - x̄ = 0`` in scheme (i).
    u_terminal : ndarray or None
        The auxiliary ``u_N`` of ``h(x_N, u_N) <= 0`` (models with ``h`` only).
    iterations : int

    Examples
    --------
    >>> import lqempc as lq
    >>> sol = lq.solve_ocp(lq.models.cstr(), [0.3, 0.6], 10, "iii")
    >>> sol.success, sol.N, sol.x.shape, sol.lam.shape, sol.mu.shape
    (True, 10, (11, 2), (11, 2), (11, 6))
    >>> print(sol.lam[-1])                       # scheme (iii): λ_N = λ̄
    [-100. -200.]
    """

    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    cost: float
    success: bool
    status: str
    message: str
    solver: str
    solve_time: float
    scheme: Scheme = Scheme.FREE
    terminal_multiplier: Optional[np.ndarray] = None
    u_terminal: Optional[np.ndarray] = None
    iterations: int = 0

    @property
    def N(self) -> int:
        return self.u.shape[0]

    def to_dict(self) -> dict:
        return {
            "x": self.x.tolist(), "u": self.u.tolist(), "lam": self.lam.tolist(),
            "mu": self.mu.tolist(), "cost": float(self.cost), "success": bool(self.success),
            "status": self.status, "message": self.message, "solver": self.solver,
            "solve_time": float(self.solve_time), "scheme": str(self.scheme),
        }


class _Layout:
    """Packing of the NLP decision vector and constraints: the one tested place.

    Decision vector ``w = [x_0, …, x_N, u_0, …, u_{N-1}, (u_N)]`` (``u_N``
    only when the model has constraints ``h``); constraint vector
    ``[x̂ - x_0, f(x_0,u_0) - x_1, …, f(x_{N-1},u_{N-1}) - x_N,
    h(x_0,u_0), …, h(x_N,u_N), (x_N - x̄)]``.
    """

    def __init__(self, nx: int, nu: int, nh: int, N: int, terminal_equality: bool):
        self.nx, self.nu, self.nh, self.N = nx, nu, nh, N
        self.aux = nh > 0
        self.nX = (N + 1) * nx
        self.nU = N * nu
        self.nw = self.nX + self.nU + (nu if self.aux else 0)
        self.i_init = slice(0, nx)
        self.i_dyn = slice(nx, nx + N * nx)
        self.i_h = slice(self.i_dyn.stop, self.i_dyn.stop + (N + 1) * nh)
        self.i_term = slice(self.i_h.stop, self.i_h.stop + (nx if terminal_equality else 0))
        self.ng = self.i_term.stop

    def pack(self, X: np.ndarray, U: np.ndarray, uN: Optional[np.ndarray] = None) -> np.ndarray:
        parts = [np.asarray(X, float).reshape(-1), np.asarray(U, float).reshape(-1)]
        if self.aux:
            parts.append(np.zeros(self.nu) if uN is None else np.asarray(uN, float).reshape(-1))
        return np.concatenate(parts)

    def unpack(self, w: np.ndarray):
        w = np.asarray(w, float).reshape(-1)
        X = w[: self.nX].reshape(self.N + 1, self.nx)
        U = w[self.nX: self.nX + self.nU].reshape(self.N, self.nu)
        uN = w[self.nX + self.nU:] if self.aux else None
        return X, U, uN

    def multipliers(self, lam_g: np.ndarray, lam_w: np.ndarray):
        """Map CasADi's ``lam_g``, ``lam_x`` to ``(λ, μ, ν)`` of lqempc's convention (module :mod:`lqempc.multipliers`)."""
        nx, nu, nh, N = self.nx, self.nu, self.nh, self.N
        lam_g = np.asarray(lam_g, float).reshape(-1)
        lam = np.vstack([lam_g[self.i_init], lam_g[self.i_dyn].reshape(N, nx)])
        lX, lU, luN = self.unpack(lam_w)
        lU_full = np.vstack([lU, luN.reshape(1, nu) if luN is not None else np.zeros((1, nu))])
        xu, xl = split_two_sided(lX)
        uu, ul = split_two_sided(lU_full)
        mh = np.maximum(lam_g[self.i_h].reshape(N + 1, nh), 0.0)
        mu = np.hstack([xu, xl, uu, ul, mh])
        nu_t = lam_g[self.i_term].copy() if self.i_term.stop > self.i_term.start else None
        return lam, mu, nu_t

    def pack_multipliers(self, lam: np.ndarray, mu: np.ndarray, nu_t: Optional[np.ndarray]):
        """Inverse of :meth:`multipliers`: ``(λ, μ, ν)`` to CasADi's ``(lam_g, lam_x)``."""
        nx, nu, N = self.nx, self.nu, self.N
        lam_g = np.zeros(self.ng)
        lam_g[self.i_init] = lam[0]
        lam_g[self.i_dyn] = np.asarray(lam[1:]).reshape(-1)
        lam_g[self.i_h] = mu[:, 2 * nx + 2 * nu:].reshape(-1)
        if nu_t is not None and self.i_term.stop > self.i_term.start:
            lam_g[self.i_term] = nu_t
        lX = merge_two_sided(mu[:, :nx], mu[:, nx:2 * nx])
        lU = merge_two_sided(mu[:, 2 * nx:2 * nx + nu], mu[:, 2 * nx + nu:2 * nx + 2 * nu])
        lam_w = self.pack(lX, lU[:N], lU[N] if self.aux else None)
        return lam_g, lam_w


METHODS = ("sqp", "ipopt")
DENSE_MX_NX = 16  # from this many states on, the SQP's rotated Hessian uses matrix products (_stage_hessian)
#: after this many consecutive SQP failures an OCPSolver uses Ipopt only
MAX_SQP_FAILURES = 2


class OCPSolver:
    r"""The nonlinear OCP of one (model, N, scheme), built once and solved many times.

    Parameters
    ----------
    prob : EconomicOCP
    N : int
        Horizon.
    scheme : Scheme or {"i", "ii", "iii"}
    steady_state : SteadyState, optional
        Supplies ``x̄`` (scheme i) and ``λ̄`` (scheme iii); solved if omitted.
    method : {"sqp", "ipopt"}
        ``"sqp"`` (default): first the Newton–Riccati path (Notes), then
        CasADi's ``sqpmethod`` with the ``qrqp`` QP solver on the *rotated*
        OCP (Notes), then Ipopt, each taking over when the one before fails;
        ``"ipopt"``: Ipopt only.
    ipopt_options : dict, optional
        Extra Ipopt options (merged over lqempc's defaults).
    sqp_options : dict, optional
        Extra ``sqpmethod`` options.
    storage : QuadraticStorage, optional
        Storage for the rotation (computed by an SDP when omitted).
    newton : bool
        Use the Newton–Riccati path with ``method="sqp"`` (default True).

    Notes
    -----
    Path constraints are imposed at :math:`k = 0..N` (eq. original_ocp_pc).
    At :math:`k = N` the paper's :math:`g(x_N, u_N)` has no :math:`u_N` in the
    OCP; lqempc reads it as ":math:`x_N` lies in the x-projection of
    :math:`\mathbb Z`": the state bounds hold at :math:`x_N` and, when the
    model has constraints :math:`h`, an auxiliary :math:`u_N` within the input
    bounds must satisfy :math:`h(x_N, u_N) \le 0` (:math:`u_N` enters nothing
    else).  At :math:`k = 0` the state bounds are not imposed on :math:`x_0`:
    :math:`x_0 = \hat x` is fixed and already lies inside them (imposing both
    would make the multipliers of :math:`x_0` non-unique).

    **Rotated OCP (method "sqp").**  The Hessian of the OCP's Lagrangian is
    indefinite for economic costs (it is for the reactor), which a
    convex-QP-based SQP cannot use.  With a storage :math:`P \succeq 0` of
    :func:`lqempc.quadratic_storage`, lqempc adds to stage :math:`k`

    .. math:: \tfrac12 \Delta x_k^\top P \Delta x_k
              - \tfrac12 (f(x_k,u_k) - \bar x)^\top P (f(x_k,u_k) - \bar x)

    and :math:`\tfrac12 \Delta x_N^\top P \Delta x_N` at the end.  On the
    feasible set the sum telescopes to the constant
    :math:`\tfrac12 \Delta x_0^\top P \Delta x_0`: the primal solution is
    unchanged, and near the turnpike the Lagrangian Hessian is the positive
    definite :math:`\tilde W(P)`, so exact-Hessian SQP converges in two or
    three iterations from a shifted guess.  Its adjoints :math:`\tilde\lambda`
    map back as :math:`\lambda_k = \tilde\lambda_k - P\Delta x_k`; :math:`\mu`
    and :math:`\nu` are unchanged.  When no storage convexifies the LQ
    problem, ``"sqp"`` uses Ipopt.

    **Newton–Riccati path (method "sqp").**  Near the
    turnpike no inequality is active, and :class:`lqempc.newton.RiccatiNewton`
    takes full Newton steps on the KKT conditions of the *unrotated* OCP
    without its inequalities, each one time-varying Riccati recursion in
    :math:`O(N n_x^3)`.  Only the reduced Hessian has to be positive definite,
    which the recursion checks.  A converged point that satisfies every
    inequality is returned (``solver="newton-riccati"``, :math:`\mu = 0`);
    otherwise the rotated SQP, built on first need, solves the OCP from the
    same guess.  In scheme (i) the recursion carries the multiplier of
    :math:`x_N = \bar x`; where that constraint is rank-deficient (the
    reactor) the adjoints are unique only modulo the unobservable subspace,
    and the iterates keep the representative they start from.

    Examples
    --------
    Build once, solve from many initial states:

    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> solver = lq.OCPSolver(prob, 10, "ii")
    >>> sols = [solver.solve(x0) for x0 in ([0.3, 0.6], [0.6, 0.3])]
    >>> [s.success for s in sols]
    [True, True]
    >>> print(np.round(sols[0].u[0], 4))
    [12.883]

    The default SQP and plain Ipopt agree:

    >>> ref = lq.OCPSolver(prob, 10, "ii", method="ipopt").solve([0.3, 0.6])
    >>> bool(np.max(np.abs(ref.u - sols[0].u)) < 1e-6)
    True
    """

    def __init__(self, prob: EconomicOCP, N: int, scheme, steady_state: Optional[SteadyState] = None,
                 *, method: str = "sqp", ipopt_options: Optional[dict] = None,
                 sqp_options: Optional[dict] = None, storage=None, newton: bool = True):
        if not isinstance(prob, EconomicOCP):
            raise ModelError(f"prob must be an EconomicOCP, got {type(prob).__name__}")
        if method not in METHODS:
            raise ModelError(f"unknown method {method!r}: expected one of {METHODS}")
        self.prob = prob
        self.N = check_horizon(N)
        self.scheme = as_scheme(scheme)
        ss = steady_state if steady_state is not None else default_steady_state(prob)
        if not ss.success:
            raise ModelError(f"the steady state of {prob.name} is a failed solve ({ss.status})")
        self.steady_state = ss
        nx, nu, nh, N = prob.nx, prob.nu, prob.nh, self.N
        te = self.scheme is Scheme.TERMINAL_EQUALITY
        self.layout = L = _Layout(nx, nu, nh, N, te)
        self._lbg = np.concatenate([np.zeros(L.i_h.start), np.full((N + 1) * nh, -np.inf),
                                    np.zeros(L.i_term.stop - L.i_term.start)])
        self._ubg = np.zeros(L.ng)
        inf = np.full(nx, np.inf)
        self._lbw = L.pack(np.vstack([-inf] + [prob.x_lb] * N), np.tile(prob.u_lb, (N, 1)), prob.u_lb)
        self._ubw = L.pack(np.vstack([inf] + [prob.x_ub] * N), np.tile(prob.u_ub, (N, 1)), prob.u_ub)
        self._ipopt_opts = {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 500,
                            "bound_relax_factor": 0.0, "mu_strategy": "adaptive"}
        if te:
            # x_N = x̄ is rank-deficient whenever (A, B) has uncontrollable modes (the reactor):
            # always regularise the constraint block of Ipopt's KKT system
            self._ipopt_opts["perturb_always_cd"] = "yes"
        self._ipopt_opts.update(ipopt_options or {})
        self._ipopt = None
        self._sqp = None
        self.P = None
        self.method = method
        self.note = ""
        self._sqp_failures = 0  # consecutive; after MAX_SQP_FAILURES the solver uses Ipopt only
        self._sqp_options = sqp_options or {}
        self._newton = None
        if method == "sqp" and newton:
            self._newton = RiccatiNewton(prob, N, self.scheme, ss, tol=1e-9)
        if method == "sqp":
            from .dissipativity import storage_for
            from .lq import linearize

            st = storage if storage is not None else storage_for(linearize(prob, ss), psd=True)
            n_eq = (N + 2) * nx if te else 0
            if n_eq > L.nw:
                # more equations than unknowns: the SQP failed in every case tried (the reactor at
                # N = 1, even from x̂ = x̄; chains of 16 and 32 tanks), and its infeasible QPs took
                # 83 s (nx = 32) and 759 s (nx = 64, N = 20) to fail; Ipopt refuses such an NLP at once
                self.method = "ipopt"
                self.note = (f"x_N = x̄ leaves {n_eq} equality constraints for {L.nw} unknowns "
                             f"(N·nu = {N * prob.nu} < nx = {nx})")
            elif st.convexifies:
                self.P = st.P
                if self._newton is None:
                    self._build_sqp()
            else:
                self.method = "ipopt"
                self.note = (f"no convexifying storage (SDP {st.status}, margin {st.margin:.3g}): "
                             "using Ipopt")
        if self.method == "ipopt" and self._newton is None:
            self._build_ipopt()

    def _build_sqp(self) -> None:
        """The rotated SQP; built on first need when the Newton–Riccati path is there."""
        if self._sqp is not None or self.P is None:
            return
        nlp = self._nlp(self.P)
        # qrqp's iteration cap: a QP that needs more is a failing SQP, which Ipopt then
        # takes over (uncapped, a singular KKT matrix kept qrqp busy for seconds)
        opts = {"qpsol": "qrqp", "qpsol_options": {"print_iter": False, "print_header": False,
                                                   "error_on_fail": False, "max_iter": 200},
                "print_time": False, "print_header": False, "print_iteration": False,
                "print_status": False, "max_iter": 50, "tol_pr": 1e-9, "tol_du": 1e-9,
                "min_step_size": 1e-16, "error_on_fail": False,
                "hess_lag": self._hess_lag(self.P), "jac_fg": self._jac_fg(nlp, self.P)}
        opts.update(self._sqp_options)
        self._sqp = ca.nlpsol(f"ocp_sqp_{self.scheme.value}_{self.N}", "sqpmethod", nlp, opts)

    def _stage(self, P: Optional[np.ndarray]) -> ca.Function:
        """``(x, u) -> (f, ℓ + rotation, h)`` of one stage in SX, expanded once for every N."""
        prob, xb = self.prob, self.steady_state.x
        x, u = ca.SX.sym("x", prob.nx), ca.SX.sym("u", prob.nu)
        fx, ell = prob.f(x, u), prob.ell(x, u)
        if P is not None:
            ell += 0.5 * ca.bilin(P, x - xb, x - xb) - 0.5 * ca.bilin(P, fx - xb, fx - xb)
        return ca.Function("stage", [x, u], [fx, ell, prob.h(x, u)])

    def _jac_fg(self, nlp: dict, P: Optional[np.ndarray]) -> ca.Function:
        """``(x, p) -> (f, ∇f, g, ∂g/∂x)`` for sqpmethod.

        CasADi's own ``nlp_jac_fg`` differentiates ``[f; g]`` together, and
        the dense row of the rotated ``f`` makes that 1.1 s at nx = 32; the
        gradient and the Jacobian taken apart cost 0.15 s and 0.01 s.  From
        ``DENSE_MX_NX`` states on the gradient is assembled stage by stage
        with matrix products (as in :meth:`_stage_hessian`).
        """
        w, p = nlp["x"], nlp["p"]
        if P is None or self.prob.nx < DENSE_MX_NX:
            F = ca.Function("nlp", [w, p], [nlp["f"], nlp["g"]]).expand()
            ws, ps = ca.SX.sym("w", F.size1_in(0)), ca.SX.sym("p", F.size1_in(1))
            f, g = F(ws, ps)
            return ca.Function("nlp_jac_fg", [ws, ps], [f, ca.gradient(f, ws), g, ca.jacobian(g, ws)],
                               ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])
        G = ca.Function("nlp_g", [w, p], [nlp["g"]]).expand()  # the constraints do not see P
        ws, ps = ca.SX.sym("w", G.size1_in(0)), ca.SX.sym("p", G.size1_in(1))
        jg = ca.Function("nlp_jac_g", [ws, ps], [ca.jacobian(G(ws, ps), ws)])
        return ca.Function("nlp_jac_fg", [w, p], [nlp["f"], self._gradient(w, P), nlp["g"], jg(w, p)],
                           ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])

    def _gradient(self, w: ca.MX, P: np.ndarray) -> ca.MX:
        """Gradient of the rotated objective, stage by stage, rotation by matrix products."""
        prob, ss, L, N = self.prob, self.steady_state, self.layout, self.N
        nx, nu = prob.nx, prob.nu
        x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        z = ca.vertcat(x, u)
        fx, ell, _ = self._stage(None)(x, u)
        parts = ca.Function("stage_parts", [x, u], [fx, ca.densify(ca.jacobian(fx, z)), ca.gradient(ell, z)])
        X, U = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
        fv, Jf, gl = parts(X, U)
        Pm = ca.DM(P)
        g = gl + ca.vertcat(ca.mtimes(Pm, X - ss.x), ca.MX.zeros(nu)) - ca.mtimes(Jf.T, ca.mtimes(Pm, fv - ss.x))
        stage = ca.Function("stage_grad", [X, U], [g])
        Xw = ca.reshape(w[:L.nX], nx, N + 1)
        Uw = ca.reshape(w[L.nX:L.nX + L.nU], nu, N)
        Gs = stage.map(N)(Xw[:, :N], Uw)
        gN = ca.MX.zeros(nx)
        if self.scheme is Scheme.LINEAR_PENALTY:
            gN += ss.lam
        if self.scheme is not Scheme.TERMINAL_EQUALITY:
            gN += ca.mtimes(Pm, Xw[:, N] - ss.x)
        out = [ca.vec(ca.horzcat(Gs[:nx, :], gN)), ca.vec(Gs[nx:, :])]
        if L.aux:
            out.append(ca.MX.zeros(nu))
        return ca.vertcat(*out)

    def _hess_lag(self, P: Optional[np.ndarray]) -> ca.Function:
        """The NLP's Lagrangian Hessian (full, as sqpmethod wants it), assembled stage by stage.

        The Lagrangian ``σ J + lam_gᵀ g`` is a sum over stages, so its Hessian
        is block diagonal in the variables ``(x_k, u_k)`` and ``(x_N, u_N)``:
        one SX Hessian of a single stage, mapped over the horizon and
        permuted into the layout, then expanded.  CasADi's own symbolic
        Hessian of the rotated NLP finds the same blocks but scales badly with
        their density (3.5 s at nx = 32, N = 20); this is linear in N.
        """
        prob, L, N = self.prob, self.layout, self.N
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        dense = P is not None and nx >= DENSE_MX_NX
        stage = self._stage_hessian(P, dense)
        x, u, sig, mu = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("sigma"), ca.SX.sym("mu", nh)
        zT = ca.vertcat(x, u) if L.aux else x
        term = ca.SX(0)
        if P is not None and self.scheme is not Scheme.TERMINAL_EQUALITY:
            term += sig * 0.5 * ca.bilin(P, x, x)
        if L.aux:
            term += ca.dot(mu, prob.h(x, u))
        terminal = ca.Function("terminal_hess", [x, u, sig, mu], [ca.densify(ca.hessian(term, zT)[0])])
        w, p = ca.MX.sym("w", L.nw), ca.MX.sym("p", nx)
        s, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", L.ng)
        X = ca.reshape(w[:L.nX], nx, N + 1)
        U = ca.reshape(w[L.nX:L.nX + L.nU], nu, N)
        LAM = ca.reshape(lg[L.i_dyn], nx, N)
        MU = ca.reshape(lg[L.i_h], nh, N + 1) if nh else ca.MX(0, N + 1)
        uN = w[L.nX + L.nU:] if L.aux else ca.MX.zeros(nu)
        blocks = ca.horzsplit(stage.map(N)(X[:, :N], U, s, LAM, MU[:, :N]), nx + nu)
        blocks.append(terminal(X[:, N], uN, s, MU[:, N]))
        # variable order of the block diagonal: (x_k, u_k) per stage, then (x_N, u_N)
        order = np.concatenate([np.r_[k * nx:(k + 1) * nx, L.nX + k * nu:L.nX + (k + 1) * nu] for k in range(N)]
                               + [np.r_[N * nx:(N + 1) * nx, L.nX + L.nU:L.nw]])
        inv = np.argsort(order)
        H = ca.diagcat(*blocks)[inv.tolist(), inv.tolist()]
        F = ca.Function("nlp_hess_l", [w, p, s, lg], [H], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        return F if dense else F.expand()

    def _stage_hessian(self, P: Optional[np.ndarray], dense: bool) -> ca.Function:
        r"""``(x, u, σ, λ, μ) -> ∇²_zz(σ ℓ̃ + λᵀf + μᵀh)`` of one stage, ``ℓ̃`` the rotated cost.

        With ``dense`` the rotation's part is formed by matrix products,

        .. math:: \nabla^2(\sigma\tilde\ell + \lambda^\top f + \mu^\top h)
                  = \nabla^2(\sigma\ell + \lambda_e^\top f + \mu^\top h)
                  + \sigma\big(\operatorname{diag}(P, 0) - f_z^\top P f_z\big),
                  \qquad \lambda_e = \lambda - \sigma P (f - \bar x),

        the same matrix; written out in SX it has ``O(n_x^3)`` scalar nodes
        per stage and dominated the build beyond nx = 16.
        """
        prob, xb = self.prob, self.steady_state.x
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        x, u, sig = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("sigma")
        lam, mu = ca.SX.sym("lam", nx), ca.SX.sym("mu", nh)
        z = ca.vertcat(x, u)
        fx, ell, hx = self._stage(None if dense else P)(x, u)
        H0 = ca.Function("stage_hess", [x, u, sig, lam, mu],
                         [ca.densify(ca.hessian(sig * ell + ca.dot(lam, fx) + ca.dot(mu, hx), z)[0])])
        if not dense:
            return H0
        fj = ca.Function("stage_fj", [x, u], [fx, ca.densify(ca.jacobian(fx, z))])
        X, U, S = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("sigma")
        LAM, MU = ca.MX.sym("lam", nx), ca.MX.sym("mu", nh)
        fv, Jf = fj(X, U)
        E = ca.DM(np.block([[P, np.zeros((nx, nu))], [np.zeros((nu, nx)), np.zeros((nu, nu))]]))
        H = H0(X, U, S, LAM - S * ca.mtimes(ca.DM(P), fv - xb), MU) + S * (E - ca.mtimes(Jf.T, ca.mtimes(ca.DM(P), Jf)))
        return ca.Function("stage_hess_dense", [X, U, S, LAM, MU], [H])

    def _nlp(self, P: Optional[np.ndarray]) -> dict:
        """The NLP in the layout of :class:`_Layout`, rotated by ``P`` when given.

        The stages are one SX function mapped over the horizon inside an MX
        graph, so the graph's size does not grow with the density of ``P``.
        The SQP gets its derivatives from :meth:`_hess_lag` and
        :meth:`_jac_fg`; Ipopt expands the (unrotated) graph to SX.
        """
        prob, ss, L, N = self.prob, self.steady_state, self.layout, self.N
        nx, nu = prob.nx, prob.nu
        w = ca.MX.sym("w", L.nw)
        xhat = ca.MX.sym("xhat", nx)
        X = ca.reshape(w[:L.nX], nx, N + 1)
        U = ca.reshape(w[L.nX:L.nX + L.nU], nu, N)
        F, ell, H = self._stage(P).map(N)(X[:, :N], U)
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

    def _build_ipopt(self) -> None:
        if self._ipopt is None:
            opts = {"ipopt": self._ipopt_opts, "print_time": False, "error_on_fail": False, "expand": True}
            self._ipopt = ca.nlpsol(f"ocp_{self.scheme.value}_{self.N}", "ipopt", self._nlp(None), opts)

    def initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """Default guess: ``x_0 = x̂``, the steady state elsewhere."""
        ss, N = self.steady_state, self.N
        X = np.tile(ss.x, (N + 1, 1))
        X[0] = x0
        return self.layout.pack(X, np.tile(ss.u, (N, 1)), ss.u)

    def solve(self, x0, *, warm_start: "OCPSolution | np.ndarray | None" = None,
              raise_on_failure: bool = False) -> OCPSolution:
        """Solve from ``x̂ = x0``.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
        warm_start : OCPSolution or ndarray, optional
            A previous solution (used as is, e.g. already shifted by
            :func:`shift_solution`; its multipliers warm-start the SQP) or a
            packed decision vector.
        raise_on_failure : bool
            Raise :class:`SolverError` instead of returning ``success=False``.
        """
        x0 = check_state(self.prob, x0)
        L = self.layout
        lam_g0 = lam_w0 = None
        if warm_start is None:
            w0 = self.initial_guess(x0)
        elif isinstance(warm_start, OCPSolution):
            w0 = L.pack(warm_start.x, warm_start.u, warm_start.u_terminal)
            if warm_start.lam.shape == (self.N + 1, self.prob.nx) and np.all(np.isfinite(warm_start.lam)):
                lam_g0, lam_w0 = L.pack_multipliers(warm_start.lam, warm_start.mu,
                                                    warm_start.terminal_multiplier)
        else:
            w0 = np.asarray(warm_start, float).reshape(-1)
            if w0.size != L.nw:
                raise ModelError(f"warm_start must have {L.nw} entries, got {w0.size}")
        args = dict(p=x0, lbx=self._lbw, ubx=self._ubw, lbg=self._lbg, ubg=self._ubg)
        note = self.note
        dt = 0.0
        if self._newton is not None:
            sol, dt = self._solve_newton(x0, w0, *((warm_start.lam, warm_start.terminal_multiplier)
                                                   if lam_g0 is not None else (None, None)))
            if sol is not None:
                return sol
            self._build_sqp()
        if self._sqp is not None and self._sqp_failures < MAX_SQP_FAILURES:
            sargs = dict(args, x0=w0)
            if lam_g0 is not None:
                dX = L.unpack(w0)[0] - self.steady_state.x
                lam_rot = rotate_adjoints(warm_start.lam, dX, self.P)
                lg = lam_g0.copy()
                lg[L.i_init] = lam_rot[0]
                lg[L.i_dyn] = lam_rot[1:].reshape(-1)
                sargs.update(lam_g0=lg, lam_x0=lam_w0)
            t0 = time.perf_counter()
            res = self._sqp(**sargs)
            dt += time.perf_counter() - t0
            st = self._sqp.stats()
            if st.get("success", False) and np.all(np.isfinite(np.asarray(res["x"]))):
                self._sqp_failures = 0
                return self._solution(res, st, dt, raise_on_failure, "sqpmethod/qrqp", self.P, note)
            self._sqp_failures += 1
            note = f"sqpmethod failed ({st.get('return_status')}); fell back to Ipopt"
            self._build_ipopt()
            t0 = time.perf_counter()
            res = self._ipopt(**dict(args, x0=w0))
            dt += time.perf_counter() - t0
            return self._solution(res, self._ipopt.stats(), dt, raise_on_failure, "ipopt", None, note)
        if self._sqp is not None:
            note = f"sqpmethod failed {MAX_SQP_FAILURES} times in a row; using Ipopt"
        self._build_ipopt()  # once: built on first need
        t0 = time.perf_counter()
        res = self._ipopt(**dict(args, x0=w0))
        dt += time.perf_counter() - t0
        return self._solution(res, self._ipopt.stats(), dt, raise_on_failure, "ipopt", None, note)

    def _solve_newton(self, x0: np.ndarray, w0: np.ndarray, lam: Optional[np.ndarray],
                      nu: Optional[np.ndarray]) -> tuple[Optional[OCPSolution], float]:
        """The Newton–Riccati path; ``(None, time spent)`` when it does not apply."""
        X, U, uN = self.layout.unpack(w0)
        if uN is None and self.layout.aux:
            uN = self.steady_state.u
        t0 = time.perf_counter()
        r = self._newton.solve(x0, X, U, lam, uN, nu)
        dt = time.perf_counter() - t0
        if not r.success:
            return None, dt
        prob, N = self.prob, self.N
        msg = f"newton-riccati: converged after {r.iterations} iterations, no inequality active"
        mu = np.zeros((N + 1, prob.ng))
        return OCPSolution(
            x=r.X.copy(), u=r.U.copy(), lam=r.lam.copy(), mu=mu, cost=r.cost, success=True, status=r.status,
            message=msg, solver="newton-riccati", solve_time=dt, scheme=self.scheme, terminal_multiplier=r.nu,
            u_terminal=None if uN is None else np.array(uN, float), iterations=r.iterations,
        ), dt

    def _solution(self, res, st, dt, raise_on_failure, solver: str, P, note: str) -> OCPSolution:
        L = self.layout
        w = np.asarray(res["x"]).reshape(-1)
        X, U, uN = L.unpack(w)
        lam, mu, nu_t = L.multipliers(res["lam_g"], res["lam_x"])
        cost = float(res["f"])
        if P is not None:
            dX = X - self.steady_state.x
            lam = unrotate_adjoints(lam, dX, P)
            cost -= 0.5 * float(dX[0] @ P @ dX[0])  # the rotation sums to ½Δx_0ᵀPΔx_0
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(w)))
        status = str(st.get("return_status", "unknown"))
        its = int(st.get("iter_count", 0))
        msg = (f"{solver}: {status} after {its} iterations" if ok else f"{solver} failed: {status}")
        if note:
            msg += f" ({note})"
        if not ok and raise_on_failure:
            raise SolverError(f"OCP (N={self.N}, scheme {self.scheme.value}) of {self.prob.name}: {msg}",
                              status)
        return OCPSolution(
            x=X.copy(), u=U.copy(), lam=lam, mu=mu, cost=cost, success=ok,
            status=status, message=msg, solver=solver, solve_time=dt, scheme=self.scheme,
            terminal_multiplier=nu_t, u_terminal=None if uN is None else uN.copy(), iterations=its,
        )


def shift_solution(sol: OCPSolution) -> OCPSolution:
    """Shift a solution one step for warm-starting the next closed-loop OCP.

    ``x_1..x_N, x_N``, ``u_1..u_{N-1}, u_{N-1}`` and likewise the multipliers.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> sol = lq.solve_ocp(lq.models.cstr(), [0.3, 0.6], 10, "iii")
    >>> guess = lq.shift_solution(sol)
    >>> bool(np.array_equal(guess.x[0], sol.x[1])), guess.x.shape
    (True, (11, 2))
    """
    from dataclasses import replace

    sh = lambda a: np.vstack([a[1:], a[-1:]])
    return replace(sol, x=sh(sol.x), u=sh(sol.u), lam=sh(sol.lam), mu=sh(sol.mu))


def solve_ocp(prob: EconomicOCP, x0, N: int, scheme, steady_state: Optional[SteadyState] = None,
              *, warm_start=None, raise_on_failure: bool = False, **solver_options) -> OCPSolution:
    r"""Solve the nonlinear OCP (eq. original_ocp) once.

    Uses the :class:`OCPSolver` of :func:`ocp_solver` (built once per model,
    horizon, scheme and settings, and found again on later calls); build one
    yourself for full control.

    Parameters
    ----------
    prob : EconomicOCP
    x0 : array_like, shape (nx,)
        Initial state ``x̂``.
    N : int
        Horizon (positive integer).
    scheme : Scheme or {"i", "ii", "iii"}
    steady_state : SteadyState, optional
    warm_start : OCPSolution or ndarray, optional
    raise_on_failure : bool
    **solver_options
        Passed to :class:`OCPSolver`.

    Returns
    -------
    OCPSolution

    Notes
    -----
    The Euler–Lagrange equations (eq. NCO) hold at the solution in lqempc's
    multiplier convention: for :math:`k < N`

    .. math:: \lambda_k = f_x^\top \lambda_{k+1} + \ell_x + g_x^\top \mu_k, \qquad
              0 = f_u^\top \lambda_{k+1} + \ell_u + g_u^\top \mu_k,

    and :math:`\lambda_N = \nabla V_f(x_N) + g_x^\top \mu_N` in schemes (ii)
    and (iii) (:math:`\nabla V_f = 0` and :math:`\bar\lambda`), or
    :math:`\lambda_N = \nu + g_x^\top \mu_N` in scheme (i).

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> sol = lq.solve_ocp(prob, ss.x, 10, "iii", steady_state=ss)
    >>> print(sol.u[0], sol.lam[0])              # started at x̄, (iii) stays there
    [12.] [-100. -200.]
    >>> sol = lq.solve_ocp(prob, ss.x, 10, "ii", steady_state=ss)
    >>> print(np.round(sol.u[0], 3), sol.lam[-1])   # (ii) leaves x̄, λ_N = 0
    [12.142] [0. 0.]
    """
    check_state(prob, x0)
    solver = ocp_solver(prob, N, scheme, steady_state, **solver_options)
    return solver.solve(x0, warm_start=warm_start, raise_on_failure=raise_on_failure)


def ocp_solver(prob: EconomicOCP, N: int, scheme, steady_state: Optional[SteadyState] = None,
               **solver_options) -> OCPSolver:
    """The :class:`OCPSolver` for these arguments, built once and found again in :mod:`lqempc.cache`.

    The key is ``(N, scheme, steady state, method, options, storage)``; the
    model is held weakly.  A cached solver keeps its state between calls (it
    stays with Ipopt after repeated SQP failures).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> lq.ocp_solver(prob, 10, "ii") is lq.ocp_solver(prob, 10, "ii")
    True
    """
    from .cache import array_key, cached, options_key, steady_state_key

    if not isinstance(prob, EconomicOCP):
        raise ModelError(f"prob must be an EconomicOCP, got {type(prob).__name__}")
    N = check_horizon(N)
    s = as_scheme(scheme)
    if steady_state is None:
        from .steady_state import default_steady_state

        steady_state = default_steady_state(prob)
    st = solver_options.get("storage")
    key = (N, s.value, steady_state_key(steady_state), solver_options.get("method", "sqp"),
           options_key(solver_options.get("ipopt_options")), options_key(solver_options.get("sqp_options")),
           array_key(st.P) if st is not None and st.P is not None else None)
    return cached(prob, key, lambda: OCPSolver(prob, N, s, steady_state, **solver_options), "OCPSolver")
