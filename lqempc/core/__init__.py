"""Layer 0, ``core``: what every stage uses and that knows no stage.

Result base classes and their JSON form, the wording of sentences, CasADi helpers (buffered evaluation, code
generation, other arithmetics of an SX graph), the cache, system-theoretic tests on ``(A, B)``, the sign
convention of multipliers and the fixed-point acceleration of iterations.

May import: the standard library, numpy/scipy/casadi/control, and the top-level modules ``lqempc.exceptions``,
``lqempc.status``, ``lqempc.options``, ``lqempc.noise``, ``lqempc.plotting`` and ``lqempc._compat`` (layer 0 too).
"""
