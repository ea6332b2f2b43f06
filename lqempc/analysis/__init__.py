"""Layer 5, ``analysis``: the paper's assumptions checked on a model.

:mod:`.checks` (the registry of checks), :mod:`.assumptions` (:func:`~lqempc.check_assumptions` and its report),
:mod:`.compare` (LQ versus nonlinear, Assumption 3(iii)), :mod:`.invariance` (the paper's equation (11)),
:mod:`.invariant_planes` and :mod:`.plane_proofs` (x̄ out of reach, proved), :mod:`.turnpike` (λ̄ without the SOP).

May import: layers 0–4 (``core``, ``model``, ``steady``, ``lq``, ``ocp``).
"""
