"""Numerical checks of the paper's assumptions on a user's model: the report and its entry point.

The checks themselves are registered in :mod:`lqempc.analysis.checks`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Optional

from .._compat import keyword_only
from .checks import ACTIVE_TOL, CHECKS, CheckContext
from ..core.results import Result
from ..lq.approximation import linearize
from ..model.problem import EconomicOCP, check_horizon
from ..steady.sop import SteadyState, solve_steady_state

__all__ = ["Check", "AssumptionReport", "check_assumptions", "ACTIVE_TOL", "run_check"]


@dataclass(frozen=True)
class Check(Result):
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

    _exclude = ("name",)  # the report's key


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

    def to_dataframe(self):
        """One row per check as a pandas ``DataFrame`` (:func:`lqempc.interop.frames.to_dataframe`).

        Examples
        --------
        >>> import lqempc as lq
        >>> df = lq.check_assumptions(lq.models.cstr(), N=5, compare=False).to_dataframe()
        >>> list(df.columns)[:3]
        ['name', 'assumption', 'holds']
        """
        from ..core.frames import pandas, report_frame

        return report_frame(pandas(), self)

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




def run_check(name: str, ctx: CheckContext) -> Check:
    """Run the registered check ``name`` on ``ctx``; an exception inside it is an inconclusive result."""
    spec = CHECKS[name]
    try:
        holds, detail, data = spec.fn(ctx)
    except Exception as exc:  # a failed check is a recorded result, never a crash of the report
        holds, detail, data = None, f"not computed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}", {}
    return Check(spec.name, holds, detail, data, spec.assumption)


def check_controllable(lqa, *, rank_rtol: Optional[float] = None) -> tuple[Check, Check]:
    """``controllable`` and ``stabilizable`` of LQ data alone (one staircase decides both)."""
    ctx = CheckContext(None, None, lqa, rank_rtol=rank_rtol)
    return run_check("controllable", ctx), run_check("stabilizable", ctx)


def check_lq_convex(lqa, N: int) -> Check:
    """``lq_ocp_convex`` of LQ data alone, for the horizons ``1..N``."""
    return run_check("lq_ocp_convex", CheckContext(None, None, lqa, N=check_horizon(N)))


def check_second_order(prob, ss, lqa, N: int, comparisons: Optional[dict] = None) -> Check:
    """``lq_nl_second_order``; ``comparisons`` maps a scheme to an :class:`LQComparison` already computed
    (or to the ``SolverError`` that prevented it); missing schemes are computed."""
    return run_check("lq_nl_second_order", CheckContext(prob, ss, lqa, N=check_horizon(N),
                                                        comparisons=comparisons or {}))


@keyword_only("steady_state", "N")
def check_assumptions(prob: EconomicOCP, *, steady_state: Optional[SteadyState] = None, N: int = 10,
                      compare: bool = True, n_samples: int = 2048, sample_box=None,
                      rank_rtol: Optional[float] = None) -> AssumptionReport:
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
    rank_rtol : float, optional
        Relative tolerance of the rank decisions (default: the accuracy of
        the model's derivatives, :attr:`EconomicOCP.derivative_rtol`, at
        least round-off).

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
        ``lq_nl_second_order`` (3(iii), per scheme where defined), run in
        this order from the registry of :mod:`lqempc.analysis.checks`.  Every verdict is
        decided in units-free coordinates (:mod:`lqempc.model.scaling`).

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
        from ..core.cache import cached, make_key

        steady_state = cached(prob, make_key("SteadyState", extra="unchecked"), lambda: solve_steady_state(prob),
                              "SteadyState")
    ss = steady_state
    if not ss.success:
        c = Check("steady_state", False, f"the steady-state problem failed: {ss.status}", {}, "SOP")
        return AssumptionReport([c], prob.name, N)
    ctx = CheckContext(prob, ss, linearize(prob, ss), N=N, n_samples=n_samples, sample_box=sample_box,
                       rank_rtol=rank_rtol)
    checks = [run_check(name, ctx) for name, spec in CHECKS.items() if compare or not spec.compare]
    return AssumptionReport(checks, prob.name, N)
