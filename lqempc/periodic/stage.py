"""One stage of a periodic orbit, with every derivative the orbit's KKT conditions need."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..model.problem import EconomicOCP

__all__ = ["StageDerivatives", "stage_derivatives"]


class StageDerivatives:
    r"""``(x, u, λ⁺, μ) -> f, f_z, ∇ℓ, ℓ, g, g_z, ∇²_zz(ℓ + λ⁺ᵀf + μᵀg)`` of one stage, mapped over a period.

    Built once per model from the model's SX functions: the orbit's KKT
    residuals, its Newton polish and its LQ data are all assembled from
    these stage blocks in numpy, so no SX graph of the whole period is
    needed.  ``g`` is the stacked constraint function of
    :meth:`lqempc.EconomicOCP.g`, bounds first.
    """

    def __init__(self, prob: EconomicOCP):
        self.prob = prob
        nx, nu, ng = prob.nx, prob.nu, prob.ng
        x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        lam, mu = ca.SX.sym("lam", nx), ca.SX.sym("mu", ng)
        z = ca.vertcat(x, u)
        self._maps: dict = {}
        if prob.evaluation == "compose":  # f and ℓ from the composed stages, g (bounds and h) in SX
            from ..model.evaluation import stages_of

            self._composed = stages_of(prob)
            g = prob.g(x, u)
            self._rows = ca.Function("orbit_rows", [x, u], [g, ca.densify(ca.jacobian(g, z))])
            return
        self._composed = None
        f, ell, g = prob.f(x, u), prob.ell(x, u), prob.g(x, u)
        H = ca.hessian(ell + ca.dot(lam, f) + ca.dot(mu, g), z)[0]
        self._fun = ca.Function("orbit_stage", [x, u, lam, mu],
                                [f, ca.densify(ca.jacobian(f, z)), ca.densify(ca.gradient(ell, z)), ell, g,
                                 ca.densify(ca.jacobian(g, z)), ca.densify(H)])


    def evaluate(self, X: np.ndarray, U: np.ndarray, lam_next: np.ndarray, mu: np.ndarray) -> dict:
        """Stage blocks at every row of ``X, U`` (each ``(P, ·)``): arrays with a leading stage axis."""
        P = X.shape[0]
        if self._composed is not None:
            prob = self.prob
            d = self._composed.second(X, U, lam_next, mu[:, prob.ng - prob.nh:])
            rows = [tuple(np.asarray(v, float) for v in self._rows(X[k], U[k])) for k in range(P)]
            return {"f": d.F, "fz": d.J, "lz": d.G, "ell": d.ell, "g": np.array([r[0].ravel() for r in rows]),
                    "gz": np.array([r[1] for r in rows]), "H": d.H}
        if P not in self._maps:
            self._maps[P] = self._fun.map(P)
        out = self._maps[P](X.T, U.T, lam_next.T, mu.T)
        nx, nz, ng = self.prob.nx, self.prob.nx + self.prob.nu, self.prob.ng
        f, fz, lz, ell, g, gz, H = (np.asarray(v, float) for v in out)
        return {"f": f.T.reshape(P, nx), "fz": fz.T.reshape(P, nz, nx).transpose(0, 2, 1),
                "lz": lz.T.reshape(P, nz), "ell": ell.reshape(P), "g": g.T.reshape(P, ng),
                "gz": gz.T.reshape(P, nz, ng).transpose(0, 2, 1), "H": H.T.reshape(P, nz, nz)}


def stage_derivatives(prob: EconomicOCP) -> StageDerivatives:
    """The :class:`StageDerivatives` of ``prob``, built once (:mod:`lqempc.core.cache`)."""
    from ..core.cache import cached, make_key

    return cached(prob, make_key("StageDerivatives"), lambda: StageDerivatives(prob), "StageDerivatives")
