"""lqempc: economic MPC analysed through the LQ approximation of its OCP.

The pipeline follows Faulwasser & Zanon, "Primal or Dual Terminal
Constraints in Economic MPC?": steady state with its multiplier λ̄, LQ
approximation, convex LQ-OCP, nonlinear OCP for the three terminal schemes,
their comparison, the paper's assumptions, closed loops and stabilizing
horizons.
"""

from importlib.metadata import PackageNotFoundError, version as _version

from . import _legacy

_legacy.install()  # the module paths of the last release, for one release

from . import models
from .exceptions import ModelError, NotConvexError, SolverError, StudyError
from .status import Status
from .options import LQOptions, MinTimeOptions, OCPOptions
from .model.problem import EconomicOCP, Scheme, as_scheme
from .steady.sop import SteadyState, solve_steady_state
from .lq.approximation import LQApproximation, linearize, lq_model
from .model.solution import Attempt, OCPSolution, shift_solution
from .ocp.solver import OCPSolver, ocp_solver, solve_ocp
from .lq.euler_lagrange import euler_lagrange_residuals
from .lq.dissipativity import QuadraticStorage, quadratic_storage, storage_for
from .lq.riccati import LQFeedback, RiccatiResult, lq_feedback, riccati_recursion
from .lq.convexity import Convexity, lq_ocp_convexity
from .lq.convexify import Convexification, convexify
from .core.systems import canonical_adjoint
from .lq.qp.solver import LQOCPSolver, lq_solver, solve_lq_ocp
from .analysis.compare import LQComparison, compare_lq_nl
from .analysis.assumptions import AssumptionReport, Check, check_assumptions
from .analysis.invariance import InvarianceResult, adjoint_invariance
from .analysis.turnpike import MultiplierEstimate, estimate_multiplier
from .loops.closed_loop import ClosedLoop, simulate_closed_loop
from .analysis.invariant_planes import InvariantPlane, InvariantPlanes, invariant_planes
from .loops.horizon import MinTimeResult, MinTimeSolver, min_time_horizon, min_time_map, min_time_maps
from .loops.reachable import ReachableSample, reachable_basis, reachable_states
from .loops.sweep import HorizonStudy, grid_states, sobol_states, stabilizing_horizon
from .outlook.feasible import FeasibleSet, ViabilityKernel, feasible_set, feasible_sets, viability_kernel
from .outlook.performance import ClosedLoopPerformance, PerformanceRow, closed_loop_performance
from . import periodic
from .periodic import (OrbitComparison, OrbitPoint, PeriodicCertificate, PeriodicHorizons, PeriodicInvariance,
                       PeriodicLQ, PeriodicOrbit, PeriodicSearch, PeriodicStudy, best_periodic_operation,
                       compare_orbit_lq_nl, linearize_orbit, periodic_certificate, periodic_horizons,
                       periodic_invariance, periodic_markdown, periodic_ocp_solver, periodic_study, plot_orbit,
                       simulate_periodic_closed_loop, solve_periodic_ocp, solve_periodic_orbit)
from . import plotting
from .core.cache import clear_cache
from .interop.dompc import terminal_penalty
from . import noise



def __getattr__(name):
    # ``lqempc.<old module>`` as an attribute (``lq.sweep.grid_states``), as before the packages: through the
    # old module path, so with its DeprecationWarning
    if name in _legacy.MOVED:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


try:
    __version__ = _version("lqempc")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = [
    "EconomicOCP", "Scheme", "as_scheme", "models", "ModelError", "SolverError", "NotConvexError", "StudyError", "Status", "LQFeedback", "lq_feedback", "OCPOptions",
    "LQOptions", "MinTimeOptions", "Attempt",
    "SteadyState", "solve_steady_state", "LQApproximation", "linearize", "lq_model",
    "OCPSolution", "OCPSolver", "solve_ocp", "shift_solution", "euler_lagrange_residuals",
    "QuadraticStorage", "quadratic_storage", "LQOCPSolver", "solve_lq_ocp", "LQComparison",
    "compare_lq_nl", "plotting", "AssumptionReport", "Check", "check_assumptions",
    "InvarianceResult", "adjoint_invariance", "MultiplierEstimate", "estimate_multiplier",
    "ClosedLoop", "simulate_closed_loop", "InvariantPlane", "InvariantPlanes", "invariant_planes", "MinTimeResult", "MinTimeSolver", "min_time_horizon", "min_time_map", "min_time_maps",
    "ReachableSample", "reachable_states", "reachable_basis",
    "HorizonStudy", "grid_states", "sobol_states", "stabilizing_horizon", "storage_for",
    "RiccatiResult", "riccati_recursion", "Convexity", "lq_ocp_convexity", "Convexification", "convexify",
    "canonical_adjoint", "ocp_solver", "lq_solver", "clear_cache", "terminal_penalty", "noise",
    "periodic", "PeriodicOrbit", "OrbitPoint", "solve_periodic_orbit", "PeriodicSearch", "best_periodic_operation",
    "solve_periodic_ocp", "periodic_ocp_solver", "simulate_periodic_closed_loop", "PeriodicLQ", "linearize_orbit",
    "PeriodicCertificate", "periodic_certificate", "PeriodicInvariance", "periodic_invariance", "OrbitComparison",
    "compare_orbit_lq_nl", "PeriodicHorizons", "periodic_horizons", "PeriodicStudy", "periodic_study",
    "periodic_markdown", "plot_orbit",
    "FeasibleSet", "ViabilityKernel", "feasible_set", "feasible_sets", "viability_kernel", "ClosedLoopPerformance",
    "PerformanceRow", "closed_loop_performance",
]
