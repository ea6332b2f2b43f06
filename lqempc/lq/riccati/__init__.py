"""All of lqempc's Riccati recursions, in one package.

- :mod:`~lqempc.lq.riccati.nullspace`: the LQ-OCP's recursion on its equality set,
  with the inertia of its pivots (exact convexity) and the reachable set of
  scheme (i);
- :mod:`~lqempc.lq.riccati.homogeneous`: the stage recursion of every Newton step
  (:mod:`lqempc.ocp.newton.method`), which also gives the LQ solutions with active rows;
- :mod:`~lqempc.lq.riccati.solutions`: the LQ-OCP's solution and feedback from them;
- :mod:`~lqempc.lq.riccati.dare`: the dissipativity margin by algebraic Riccati
  equations (the storage of :mod:`lqempc.lq.dissipativity` calls it).
"""

from .nullspace import PIVOT_RTOL, RANK_RTOL, RiccatiResult, recursion_for, riccati_recursion
from .solutions import LQFeedback, lq_feedback, riccati_solution, _lq_newton  # noqa: F401 (used by active_set)

__all__ = ["RiccatiResult", "riccati_recursion", "recursion_for", "PIVOT_RTOL", "RANK_RTOL", "LQFeedback",
           "lq_feedback", "riccati_solution"]
