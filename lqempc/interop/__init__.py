r"""Bridges to other tools: do-mpc, python-control and pandas.

- :func:`from_do_mpc`: a do-mpc ``Model`` (and its ``MPC``) as an
  :class:`lqempc.EconomicOCP`; :func:`terminal_penalty`: scheme (iii)'s
  ``λ̄ᵀx`` back into do-mpc's ``mterm``; :func:`dompc_settings`: the do-mpc
  settings under which its OCP is lqempc's (:mod:`lqempc.interop.dompc`).
- :func:`to_statespace`: the LQ data ``(A, B)`` as a ``control.StateSpace``.
- :func:`to_dataframe`: sweeps, LQ comparisons and assumption reports as
  ``pandas.DataFrame`` (:mod:`lqempc.interop.frames`).

None of do-mpc, python-control's optional parts or pandas is imported until
a function that needs it is called.
"""

from __future__ import annotations

from ..model.expansion import to_statespace
from .dompc import dompc_settings, from_do_mpc, terminal_penalty
from .frames import to_dataframe

__all__ = ["from_do_mpc", "terminal_penalty", "dompc_settings", "to_statespace", "to_dataframe"]
