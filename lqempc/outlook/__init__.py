"""Layer 7, ``outlook``: the two open points of the paper's outlook.

- :mod:`.feasible`: feasible sets of the three schemes and the viability kernel, exact for the LQ
  approximation (polyhedra by cddlib, :mod:`.polyhedra`) and sampled for the nonlinear model;
- :mod:`.performance`: the closed loops' economic performance per scheme against the best achievable.

May import: layers 0–6 (``core`` … ``loops``).
"""
