"""A CasADi function evaluated through its buffer interface into preallocated numpy arrays.

``F(*args)`` converts every input to a ``DM`` and every output back; for the
small functions of a warm closed-loop step (one stage map, one Riccati
recursion, one plant step) those conversions cost more than the arithmetic
(at nx = 64, N = 100 a stage map's call took 5 ms and converting its outputs
60 ms more).  :class:`Buffered` binds the outputs once, as C-ordered arrays
that CasADi writes in column-major order (a ``horzcat`` of ``N`` blocks
``rows × cols`` is then an ``(N, cols, rows)`` array), and passes the inputs
as memory views.  A buffer is not shared between threads: one per user.
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

__all__ = ["Buffered"]


class Buffered:
    """``F`` with its outputs written into ``outs`` (the same arrays at every call).

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> x = ca.SX.sym("x", 2)
    >>> F = Buffered(ca.Function("F", [x], [2 * x, ca.sum1(x)]), [np.zeros(2), np.zeros(1)])
    >>> [a.tolist() for a in F(np.array([1.0, 3.0]))]
    [[2.0, 6.0], [4.0]]
    """

    def __init__(self, F: ca.Function, outs: Sequence[np.ndarray]):
        self.function = F
        self.outs = tuple(outs)
        self._buf, self._trigger = F.buffer()
        for j, a in enumerate(self.outs):
            self._buf.set_res(j, memoryview(a))

    def __call__(self, *ins: np.ndarray) -> tuple:
        """The outputs at ``ins`` (raises where the function does)."""
        args = [np.ascontiguousarray(a, float) for a in ins]  # kept alive until the call returns
        for i, a in enumerate(args):
            self._buf.set_arg(i, memoryview(a))
        self._trigger()
        return self.outs
