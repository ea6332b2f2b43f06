"""Layer 4, ``ocp``: the nonlinear OCP for the three schemes, solved.

:mod:`.solver` (:class:`~lqempc.OCPSolver` and :func:`~lqempc.solve_ocp`), :mod:`.nlp` and
:mod:`.nlp_derivatives` (the NLP and its derivatives), :mod:`.backends` and :mod:`.chain` (the fallback chain
of Ipopt, SQP and Newton–Riccati), :mod:`.fatrop`, :mod:`.recall` (solutions remembered by their state) and
:mod:`.newton` (the structure-exploiting Newton–Riccati method).

The names of the old module ``lqempc.ocp`` (:class:`~lqempc.OCPSolver`, :func:`~lqempc.solve_ocp`, …) stay
attributes of this package.

May import: layers 0–3 (``core``, ``model``, ``steady``, ``lq``).
"""

from .._legacy import forward_attributes as _forward

__getattr__ = _forward(__name__, "solver")
