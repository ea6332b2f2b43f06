"""Hand-assembled derivatives of the storage-rotated NLP, for CasADi's ``sqpmethod``.

The rotated OCP (:class:`lqempc.ocp.nlp.OCPNLP`) has a dense objective row (the
storage ``P`` couples every state), which CasADi's own derivative graphs
handle badly at scale; :class:`RotatedDerivatives` assembles the Lagrangian
Hessian stage by stage and the gradient and Jacobian apart (measurements in
each method).
"""

from __future__ import annotations

from typing import Optional

import casadi as ca
import numpy as np

from ..model.problem import Scheme

__all__ = ["RotatedDerivatives", "rotated_gradient", "DENSE_MX_NX"]

DENSE_MX_NX = 16  # from this many states on, the rotated Hessian uses matrix products (stage_hessian)


class RotatedDerivatives:
    """``hess_lag`` and ``jac_fg`` of one :class:`~lqempc.ocp.nlp.OCPNLP` rotated by ``P``."""

    def __init__(self, nlp):
        self.nlp = nlp

    def jac_fg(self, nlp: dict, P: Optional[np.ndarray]) -> ca.Function:
        """``(x, p) -> (f, ∇f, g, ∂g/∂x)`` for sqpmethod.

        CasADi's own ``nlp_jac_fg`` differentiates ``[f; g]`` together, and
        the dense row of the rotated ``f`` makes that 1.1 s at nx = 32; the
        gradient and the Jacobian taken apart cost 0.15 s and 0.01 s.  From
        ``DENSE_MX_NX`` states on the gradient is assembled stage by stage
        with matrix products (as in :meth:`stage_hessian`).
        """
        w, p = nlp["x"], nlp["p"]
        if P is None or self.nlp.prob.nx < DENSE_MX_NX:
            F = ca.Function("nlp", [w, p], [nlp["f"], nlp["g"]]).expand()
            ws, ps = ca.SX.sym("w", F.size1_in(0)), ca.SX.sym("p", F.size1_in(1))
            f, g = F(ws, ps)
            return ca.Function("nlp_jac_fg", [ws, ps], [f, ca.gradient(f, ws), g, ca.jacobian(g, ws)],
                               ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])
        G = ca.Function("nlp_g", [w, p], [nlp["g"]]).expand()  # the constraints do not see P
        ws, ps = ca.SX.sym("w", G.size1_in(0)), ca.SX.sym("p", G.size1_in(1))
        jg = ca.Function("nlp_jac_g", [ws, ps], [ca.jacobian(G(ws, ps), ws)])
        return ca.Function("nlp_jac_fg", [w, p], [nlp["f"], rotated_gradient(self.nlp, w, P), nlp["g"], jg(w, p)],
                           ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])

    def hess_lag(self, P: Optional[np.ndarray]) -> ca.Function:
        """The NLP's Lagrangian Hessian (full, as sqpmethod wants it), assembled stage by stage.

        The Lagrangian ``σ J + lam_gᵀ g`` is a sum over stages, so its Hessian
        is block diagonal in the variables ``(x_k, u_k)`` and ``(x_N, u_N)``:
        one SX Hessian of a single stage, mapped over the horizon and
        permuted into the layout, then expanded.  CasADi's own symbolic
        Hessian of the rotated NLP finds the same blocks but scales badly with
        their density (3.5 s at nx = 32, N = 20); this is linear in N.
        """
        prob, L, N = self.nlp.prob, self.nlp.layout, self.nlp.N
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        dense = P is not None and nx >= DENSE_MX_NX
        stage = self.stage_hessian(P, dense)
        x, u, sig, mu = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("sigma"), ca.SX.sym("mu", nh)
        zT = ca.vertcat(x, u) if L.aux else x
        term = ca.SX(0)
        if P is not None and self.nlp.scheme is not Scheme.TERMINAL_EQUALITY:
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

    def stage_hessian(self, P: Optional[np.ndarray], dense: bool) -> ca.Function:
        r"""``(x, u, σ, λ, μ) -> ∇²_zz(σ ℓ̃ + λᵀf + μᵀh)`` of one stage, ``ℓ̃`` the rotated cost.

        With ``dense`` the rotation's part is formed by matrix products,

        .. math:: \nabla^2(\sigma\tilde\ell + \lambda^\top f + \mu^\top h)
                  = \nabla^2(\sigma\ell + \lambda_e^\top f + \mu^\top h)
                  + \sigma\big(\operatorname{diag}(P, 0) - f_z^\top P f_z\big),
                  \qquad \lambda_e = \lambda - \sigma P (f - \bar x),

        the same matrix; written out in SX it has ``O(n_x^3)`` scalar nodes
        per stage and dominated the build beyond nx = 16.
        """
        prob, xb = self.nlp.prob, self.nlp.ss.x
        nx, nu, nh = prob.nx, prob.nu, prob.nh
        x, u, sig = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("sigma")
        lam, mu = ca.SX.sym("lam", nx), ca.SX.sym("mu", nh)
        z = ca.vertcat(x, u)
        fx, ell, hx = self.nlp.stage(None if dense else P)(x, u)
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


def rotated_gradient(ocp, w: ca.MX, P: np.ndarray) -> ca.MX:
    """Gradient of the rotated objective, stage by stage, rotation by matrix products."""
    prob, ss, L, N = ocp.prob, ocp.ss, ocp.layout, ocp.N
    nx, nu = prob.nx, prob.nu
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    z = ca.vertcat(x, u)
    fx, ell, _ = ocp.stage(None)(x, u)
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
    if ocp.scheme is Scheme.LINEAR_PENALTY:
        gN += ss.lam
    if ocp.scheme is not Scheme.TERMINAL_EQUALITY:
        gN += ca.mtimes(Pm, Xw[:, N] - ss.x)
    out = [ca.vec(ca.horzcat(Gs[:nx, :], gN)), ca.vec(Gs[nx:, :])]
    if L.aux:
        out.append(ca.MX.zeros(nu))
    return ca.vertcat(*out)
