"""Layer 2, ``steady``: the steady-state problem (SOP, the paper's equation (5)), its optimum and λ̄.

May import: layers 0–1 (``core``, ``model``, ``models``).
"""
