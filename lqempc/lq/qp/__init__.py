"""The LQ-OCP as a convex QP: :mod:`.solver` (:class:`~lqempc.LQOCPSolver`), :mod:`.assembly` (its Hessian and
equalities in the OCP's layout) and :mod:`.backends` (OSQP and Clarabel behind one interface). Layer ``lq``."""
