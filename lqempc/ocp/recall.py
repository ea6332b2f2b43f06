r"""Solutions of a closed loop remembered by their state: a revisited state starts from its own solution.

A closed loop of an economic MPC can come back to a state it has been in:
a loop on a periodic orbit of period :math:`p` meets the same :math:`\hat x`
every :math:`p` steps, and a loop at its fixed point meets the same state at
every step.  The OCP from that state is the one solved then; its solution is
a better start than the shifted previous solution, which keeps the previous
working set one stage earlier and appends a copy of the last stage, where the
working set is the least like the solution's.

:class:`SolutionRecall` keeps the last few solutions of one
closed loop with their :math:`\hat x`.  :meth:`lqempc.OCPSolver.solve`, given
a warm start, starts instead from the solution of a state that agrees with
:math:`\hat x` to :data:`REVISIT` (relative to each state's scale,
:func:`lqempc.model.scaling.variable_scales`).  Its result is checked as every
other (Newton–Riccati certifies it in zero iterations as a KKT point of the
full OCP with its :math:`\mu`).  A cold solve (no warm start) clears the
memory, so that cold solves, and closed loops that begin with one, do not
depend on what the solver did before.  The memory belongs to the solver, not
to a loop: loops interleaved on one solver share it (a state one of them met
is then started from the other's solution there, a KKT point from the same
state, though possibly another local minimum than its own shifted start
would reach).

What chose it (``python analysis/bench.py --section peers``, scheme (iii),
N = 20): the jacketed CSTR's closed loop settles after five steps into a
period-2 cycle (the feed alternating between 7.22 and 5.97 kmol/m³ at
``T = T_max``, the two phases' last stages holding different rows).  Every
shifted start declined ("not finite", or an indefinite reduced Hessian on the
other phase's working set), and Ipopt solved every step (20 ms a step,
FATROP 13 ms).  With the solution two steps back, each step of the cycle is
one evaluation of the KKT conditions.  The steps before the cycle still
decline: from the shifted start with the solution's own working set
Newton–Riccati converges in three steps, so what fails there is the working
set the shift predicts.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Optional

import numpy as np

from ..model.problem import EconomicOCP
from ..model.scaling import variable_scales
from ..model.solution import OCPSolution

__all__ = ["SolutionRecall", "REVISIT"]

#: two states are the same where they differ by at most this, relative to each state's scale (a
#: periodic loop of the jacketed CSTR meets its states again to 1e-14)
REVISIT = 1e-9


class SolutionRecall:
    """The last ``size`` successful solutions of a closed loop, with the states they were solved from.

    Parameters
    ----------
    prob : EconomicOCP
        Supplies the state scales of the distance.
    size : int
        How many solutions are kept (0: none): cycles of period up to ``size`` are recognised
        (:attr:`lqempc.OCPOptions.recall`, default 4).

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> from lqempc.ocp.recall import SolutionRecall
    >>> prob = lq.models.cstr()
    >>> memo = SolutionRecall(prob)
    >>> sol = lq.solve_ocp(prob, [0.3, 0.6], 10, "iii")
    >>> memo.add([0.3, 0.6], sol)
    >>> bool(np.array_equal(memo.revisited([0.3, 0.6]).u, sol.u)), memo.revisited([0.3, 0.6 + 1e-6])
    (True, None)
    """

    def __init__(self, prob: EconomicOCP, size: int = 4):
        lo, hi = prob.sample_bounds
        self.scale, _ = variable_scales(prob.x_lb, prob.x_ub, lo, hi, np.ones(prob.nx))
        self.items: deque = deque(maxlen=max(0, int(size)))

    def clear(self) -> None:
        self.items.clear()

    def add(self, x0, sol: OCPSolution) -> None:
        """Remember a successful solution from ``x̂ = x0``."""
        if self.items.maxlen and sol.success:  # a copy: the caller owns the arrays it was given
            keep = replace(sol, **{k: np.array(getattr(sol, k)) for k in ("x", "u", "lam", "mu", "terminal_multiplier",
                                                                          "u_terminal") if getattr(sol, k) is not None})
            self.items.append((np.asarray(x0, float).reshape(-1).copy(), keep))

    def revisited(self, x0) -> Optional[OCPSolution]:
        """The latest stored solution (a copy of the one added) from a state within :data:`REVISIT` of ``x0``
        (scaled), or None."""
        x0 = np.asarray(x0, float).reshape(-1)
        for xs, sol in reversed(self.items):
            if float(np.max(np.abs(xs - x0) / self.scale)) <= REVISIT:
                return sol
        return None
