"""One Newton step of the OCP's KKT conditions: a homogeneous Riccati recursion with a working set.

:class:`NewtonStep` builds the stage matrices of the Newton LQ problem in
homogeneous form (:mod:`lqempc.lq.riccati.homogeneous`), reduces the stages that
carry rows of the working set (:mod:`lqempc.ocp.newton.stage_rows`), runs the backward
recursion and the forward pass, and recovers the rows' multipliers.
"""

from __future__ import annotations

import numpy as np

from .stages import Stages
from ...model.problem import Scheme
from ...lq.riccati.homogeneous import CompiledBackward, CompiledForward, backward, backward_list
from .batch import reduced_batched
from .rows import StageRows, homogeneous_rows, reduce_rows, row_costates
from .stage_rows import RowSet

__all__ = ["NewtonStep", "Recursions", "homogeneous", "stage_constraints", "reduced", "terminal_multiplier", "forward"]


class NewtonStep:
    """The step of one (model, N, scheme): its recursion compiled on first need for small stages."""

    def __init__(self, nx: int, nu: int, N: int, scheme: Scheme, x_bar: np.ndarray, qN: np.ndarray, rows: RowSet,
                 *, terminal_rows: bool = False):
        self.nx, self.nu, self.N, self.scheme = nx, nu, N, scheme
        self.x_bar, self.qN, self.rows = x_bar, qN, rows
        te = scheme is Scheme.TERMINAL_EQUALITY
        # x_N = x̄ either through ν in x̂ (pivots of the free end: sufficient) or as rows carried back
        # from stage N - 1 (pivots of the reduced Hessian on {x_N = x̄}: exact); see RiccatiNewton
        self.te, self.terminal_rows = te and not terminal_rows, te and terminal_rows
        self.m = nx + 1 + (nx if self.te else 0)  # dimension of x̂
        self.recursions = Recursions(N, self.m, nu, nx)

    def pivots_positive(self, st: Stages, X, W: np.ndarray) -> bool:
        """The reduced Hessian on the face of ``W`` is positive definite (one backward pass)."""
        r = reduced(self, st, X, W)
        return not isinstance(r, str) and not isinstance(backward_list(r[3], r[4], r[2]), str)

    def __call__(self, x0, X, st: Stages, W: np.ndarray):
        """``(dX, dU, λ, μ, ν)`` of the Newton LQ problem, or the reason there is none.

        ``ν`` of ``x_N = x̄`` solves the small system ``∂V_0/∂ν = 0``, by least
        squares since it is singular when ``(A, B)`` has uncontrollable modes;
        a residual left there means the linearised ``x_N = x̄`` is not
        reachable.  Stages with rows of the working set run in the inputs those
        rows leave free.
        """
        nx, N, m = self.nx, self.N, self.m
        r = reduced(self, st, X, W)
        if isinstance(r, str):
            return r
        Jt, Ht, Pt, Jr, Hr, red, rows, C0 = r
        back = self.recursions.backward(Jt, Ht, Pt, Jr, Hr, red)
        if isinstance(back, str):
            return back
        Ps, Ks = back
        xh = np.zeros(m)
        xh[:nx], xh[nx] = x0 - X[0], 1.0
        nu_t = None
        if self.te:
            nu_t = terminal_multiplier(Ps[0], xh, nx)
            if nu_t is None:
                return "x_N = x̄ not reachable"
            xh[nx + 1:] = nu_t
        if C0.shape[0] and np.abs(C0 @ xh).max() > 1e-9 * max(1.0, float(np.abs(C0).max())):
            return ("x_N = x̄ not reachable with the working set's rows" if self.terminal_rows else
                    "the working set's rows cannot all hold from x̂ (to first order)")
        Xh, dU, lam = self.recursions.forward(xh, Jt, Jr, red, Ks, Ps)
        if W.any() or self.terminal_rows:  # rows held: their multipliers, and the adjoints with them
            mu, lam, nu_rows = row_costates(self, rows, Jt, Ht, Ps, Xh, dU, st)
            nu_t = nu_rows if self.terminal_rows else nu_t
        else:
            mu = np.zeros((N + 1, self.rows.ng))
            if lam is None:
                lam = np.stack([Ps[k][:nx, :] @ Xh[k] for k in range(N + 1)])
        if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(mu))):
            return "not finite"
        return Xh[:, :nx], dU, lam, mu, nu_t


class Recursions:
    """The backward recursion and the forward pass of one step's stages, compiled (on first need, by the
    stages' free-input width) where they are small and of one width, else stage by stage in numpy."""

    def __init__(self, N: int, m: int, nu: int, nx: int):
        self.N, self.m, self.nu, self.nx = N, m, nu, nx
        self._by_width: dict = {}  # width -> (CompiledBackward, CompiledForward), False where numpy is faster

    def backward(self, Jt, Ht, Pt, Jr, Hr, red):
        if any(r is not None for r in red):
            nv = self._uniform(Jr, red)
            if nv is None:
                return backward_list(Jr, Hr, Pt)
            return backward(np.asarray(Jr), np.asarray(Hr), Pt, self._compiled_for(nv)[0] or None)
        return backward(Jt, Ht, Pt, self._compiled_for(self.nu)[0] or None)

    def forward(self, xh, Jt, Jr, red, Ks, Ps):
        """``(X̂, δU, λ or None)``."""
        unreduced = all(r is None for r in red)
        nv = self.nu if unreduced else self._uniform(Jr, red)
        fwd = self._compiled_for(nv)[1] if nv is not None else False
        if fwd and unreduced:
            return fwd(xh, Jt, np.asarray(Ks), np.asarray(Ps))
        if fwd:  # every stage reduced to the same width: compiled in (x̂, v), then δu = K⁰x̂ + Tv
            Xh, V, _ = fwd(xh, np.asarray(Jr), np.asarray(Ks), np.asarray(Ps))
            K0, T = np.asarray([r[0] for r in red]), np.asarray([r[1] for r in red])
            return Xh, np.einsum("kum,km->ku", K0, Xh[:-1]) + np.einsum("kuv,kv->ku", T, V), None
        return forward(xh, Ks, Jr, red, self.m, self.nu) + (None,)

    def _uniform(self, Jr, red):
        """The free-input width shared by every stage, each reduced; None where they differ."""
        if any(r is None for r in red):
            return None
        widths = {J.shape[1] for J in Jr}
        return widths.pop() - self.m if len(widths) == 1 else None

    def _compiled_for(self, nv: int):
        """``(CompiledBackward, CompiledForward)`` of stages with ``nv`` free inputs (False where numpy is faster)."""
        if nv not in self._by_width:
            ok = CompiledBackward.applies(self.m, nv)
            self._by_width[nv] = (CompiledBackward(self.N, self.m, nv) if ok else False,
                                  CompiledForward(self.N, self.m, nv, self.nx) if ok else False)
        return self._by_width[nv]


def homogeneous(step: "NewtonStep", X, st: Stages):
    """Stage Jacobians and Hessians in ``x̂ = (δx, 1, (ν))``, the terminal ``P̂_N`` and the gaps ``c``."""
    nx, nu, N, m = step.nx, step.nu, step.N, step.m
    n1 = nx + 1
    J, H, G, c = st.J, st.H, st.G, st.F - X[1:]
    # Ĵ_k = [[A, c, 0, B], [0, 1, 0, 0], [0, 0, I, 0]], Ĥ_k = [[H_xx, g_x, 0, H_xu], [g_xᵀ, 0, 0, g_uᵀ], 0, [H_ux, g_u, 0, H_uu]]
    Jt = np.zeros((N, m, m + nu))
    Jt[:, :nx, :nx], Jt[:, :nx, nx], Jt[:, :nx, m:], Jt[:, nx, nx] = J[:, :, :nx], c, J[:, :, nx:], 1.0
    Jt[:, n1:m, n1:m] = np.eye(m - n1)
    Ht = np.zeros((N, m + nu, m + nu))
    Ht[:, :nx, :nx], Ht[:, :nx, m:], Ht[:, m:, :nx], Ht[:, m:, m:] = (
        H[:, :nx, :nx], H[:, :nx, nx:], H[:, nx:, :nx], H[:, nx:, nx:])
    Ht[:, :nx, nx], Ht[:, nx, :nx], Ht[:, m:, nx], Ht[:, nx, m:] = G[:, :nx], G[:, :nx], G[:, nx:], G[:, nx:]
    Pt = np.zeros((m, m))
    Pt[:nx, nx] = Pt[nx, :nx] = step.qN
    if step.te:  # ½x̂ᵀP̂x̂ ∋ νᵀ(x_N + X_N - x̄)
        Pt[:nx, n1:] = Pt[n1:, :nx] = np.eye(nx)
        Pt[nx, n1:] = Pt[n1:, nx] = X[-1] - step.x_bar
    return Jt, Ht, Pt, c

def stage_constraints(step: "NewtonStep", st: Stages, W: np.ndarray, c: np.ndarray) -> list:
    """Per stage ``k < N``: ``(E_k, e_k, own rows, next-stage state rows, row scales, n_term)`` or None.

    Rows are normalised: their independence through the inputs must not
    depend on their units.  With ``terminal_rows`` the last stage also holds
    ``x_N = x̄`` (``n_term`` rows, after the others)."""
    N, nx, nu = step.N, step.nx, step.nu
    pure = step.rows.pure_state
    out = []
    for k in range(N):
        own = np.nonzero(W[k] & ~pure)[0]
        nxt = np.nonzero(W[k + 1] & pure)[0]
        n_term = nx if step.terminal_rows and k == N - 1 else 0  # x_N = x̄ as rows of the last stage
        if not (own.size or nxt.size or n_term):
            out.append(None)
            continue
        Eo = step.rows.jacobian(own, st.hz_at(k, N)) if own.size else np.zeros((0, nx + nu))
        Gn = step.rows.jacobian(nxt, st.hz_at(k + 1, N))[:, :nx] if nxt.size else np.zeros((0, nx))
        E = np.vstack([Eo, Gn @ st.J[k]] + ([st.J[k]] if n_term else []))
        # the terminal rows' value: X_N + c_{N-1} - x̄ = f(x_{N-1}, u_{N-1}) - x̄
        e = np.concatenate([st.g[k, own], st.g[k + 1, nxt] + Gn @ c[k]] + ([st.F[-1] - step.x_bar] if n_term else []))
        scale = np.maximum(np.abs(E).max(axis=1), 1e-300)
        out.append((E / scale[:, None], e / scale, own, nxt, scale, n_term))
    return out


def reduced(step: "NewtonStep", st: Stages, X, W: np.ndarray):
    """The stage data with working-set rows eliminated: ``(Jt, Ht, Pt, Jr, Hr, red, rows, C_0)`` or a reason.

    Backward over the stages: rows a stage's inputs cannot hold are carried to
    the stage before (:mod:`lqempc.ocp.newton.rows`); ``C_0`` is what reaches the
    fixed ``x_0``, a condition ``C_0 x̂_0 = 0``."""
    Jt, Ht, Pt, c = homogeneous(step, X, st)
    if W.any() and not step.terminal_rows:  # every stage at once, where none carries rows back
        b = reduced_batched(step, st, W, Jt, Ht, c)
        if b is not None:
            return (Jt, Ht, Pt) + b + (np.zeros((0, step.m)),)
    cons = stage_constraints(step, st, W, c) if W.any() or step.terminal_rows else [None] * step.N
    m, nx = step.m, step.nx
    Jr, Hr, red, rows = list(Jt), list(Ht), [None] * step.N, [None] * step.N
    carry = np.zeros((0, m))
    for k in range(step.N - 1, -1, -1):
        cs = cons[k]
        if cs is None and not carry.shape[0]:
            continue
        E, e, own, nxt, scale, n_term = cs if cs is not None else (
            np.zeros((0, nx + step.nu)), np.zeros(0), np.zeros(0, int), np.zeros(0, int), np.zeros(0), 0)
        Fc = carry @ Jt[k]
        sc = np.maximum(np.abs(Fc).max(axis=1, initial=0.0), 1e-300)
        F = np.vstack([homogeneous_rows(E, e, m, nx), Fc / sc[:, None]])
        Jr[k], Hr[k], K0, T, pinv, U2, carry = reduce_rows(Jt[k], Ht[k], F, m)
        if carry.shape[0] and step.te:  # ν in x̂: a condition carried back would reach x_0 through ν
            return f"active rows not independent through the inputs (stage {k}; scheme (i), ν in the state)"
        red[k] = (K0, T)
        rows[k] = StageRows(np.concatenate([scale, sc]), own, nxt, Fc.shape[0], pinv, U2, n_term)
    return Jt, Ht, Pt, Jr, Hr, red, rows, carry


def terminal_multiplier(P0: np.ndarray, xh: np.ndarray, nx: int):
    """``ν`` of ``x_N = x̄``: maximise ``V_0`` over it, ``P̂_νν ν = -P̂_ν,(x,1) x̂``, or None if unreachable.

    By least squares, since the system is singular when ``(A, B)`` has
    uncontrollable modes; a residual left there means the linearised
    ``x_N = x̄`` is not reachable."""
    n1 = nx + 1
    A_, b_ = P0[n1:, n1:], -P0[n1:, :n1] @ xh[:n1]
    nu_t = np.linalg.lstsq(A_, b_, rcond=None)[0]
    if np.abs(A_ @ nu_t - b_).max() > 1e-8 * max(1.0, np.abs(b_).max()):
        return None
    return nu_t


def forward(xh0: np.ndarray, Ks: list, Jr: list, red: list, m: int, nu: int):
    """The forward pass ``x̂_{k+1} = Ĵ_k (x̂_k, v_k)``, ``v_k = K_k x̂_k``, with the inputs of reduced stages."""
    N = len(Ks)
    Xh, dU = np.zeros((N + 1, m)), np.zeros((N, nu))
    Xh[0] = xh0
    for k in range(N):
        v = Ks[k] @ Xh[k]
        Xh[k + 1] = Jr[k][:, :m] @ Xh[k] + Jr[k][:, m:] @ v
        dU[k] = v if red[k] is None else red[k][0] @ Xh[k] + red[k][1] @ v
    return Xh, dU
