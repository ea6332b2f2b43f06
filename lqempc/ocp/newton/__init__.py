"""Newton–Riccati, the structure-exploiting fast path of the nonlinear OCP (layer ``ocp``).

- :mod:`.method`: :class:`RiccatiNewton`, the iteration, its globalisation and its starts;
- :mod:`.stages`: the stage data of a step, one mapped CasADi function into preallocated arrays;
- :mod:`.step`: one Newton step, a homogeneous Riccati recursion with a working set;
- :mod:`.stage_rows`, :mod:`.rows`, :mod:`.batch`: the working set's rows inside the recursion;
- :mod:`.fused`, :mod:`.fused_rows`: whole iterations compiled into one CasADi function.
"""
