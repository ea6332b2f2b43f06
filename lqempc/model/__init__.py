"""Layer 1, ``model``: the economic OCP of the paper's equation (1) as the user states it.

:mod:`.problem` (:class:`~lqempc.EconomicOCP` and its schemes), :mod:`.parts` (its boxes and other constructors),
:mod:`.discretize` (continuous-time models to sampled maps), :mod:`.evaluation` (expanded or composed stage
functions), :mod:`.scaling` (units-free coordinates), :mod:`.stage_nlp` (NLPs built from stage functions),
:mod:`.layout` (how an OCP's variables are packed) and :mod:`.solution` (the primal-dual solution record).
The built-in models (:mod:`lqempc.models`) are in this layer too.

May import: layer 0 (``lqempc.core`` and the top-level modules).
"""
