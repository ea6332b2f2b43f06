"""Layer 3, ``lq``: the LQ approximation at the SOP optimum and everything decided on it.

:mod:`.approximation` (the paper's LQ-OCP data, equation (8)), :mod:`.riccati` (Riccati recursions and laws),
:mod:`.qp` (the LQ-OCP as a convex QP with OSQP or Clarabel), :mod:`.active_set`, :mod:`.convexity`,
:mod:`.convexify`, :mod:`.dissipativity` (the quadratic storage, an SDP), :mod:`.euler_lagrange` (the paper's
equation (9)) and :mod:`.uniqueness`.

The names of the old module ``lqempc.lq`` (:func:`~lqempc.linearize`, :class:`~lqempc.LQApproximation`, …) stay
attributes of this package.

May import: layers 0–2 (``core``, ``model``, ``steady``).
"""

from .._legacy import forward_attributes as _forward

__getattr__ = _forward(__name__, "approximation")
