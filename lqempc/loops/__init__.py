"""Layer 6, ``loops``: closed loops and the horizons that stabilise them.

:mod:`.closed_loop` (the paper's equation (3)), :mod:`.horizon` (scheme (i)'s minimum-time horizon, problem
(16)), :mod:`.sweep` (sampled sweeps over horizon and initial state), :mod:`.reachable` (initial states on
scheme (i)'s reachable set) and :mod:`.parallel` (executors, worker caches, progress).

May import: layers 0–5 (``core`` … ``analysis``).
"""
