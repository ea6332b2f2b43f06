"""lqempc: economic MPC analysed through the LQ approximation of its OCP.

The pipeline follows Faulwasser & Zanon, "Primal or Dual Terminal
Constraints in Economic MPC?": steady state with its multiplier λ̄, LQ
approximation, convex LQ-OCP, nonlinear OCP for the three terminal schemes,
their comparison, the paper's assumptions, closed loops and stabilizing
horizons.
"""

from importlib.metadata import PackageNotFoundError, version as _version

from . import models
from .exceptions import ModelError, NotConvexError, SolverError, StudyError
from .status import Status
from .options import LQOptions, MinTimeOptions, OCPOptions
from .problem import EconomicOCP, Scheme, as_scheme
from .steady_state import SteadyState, solve_steady_state
from .lq import LQApproximation, linearize, lq_model
from .solution import Attempt, OCPSolution, shift_solution
from .ocp import OCPSolver, ocp_solver, solve_ocp
from .euler_lagrange import euler_lagrange_residuals
from .dissipativity import QuadraticStorage, quadratic_storage, storage_for
from .riccati import LQFeedback, RiccatiResult, lq_feedback, riccati_recursion
from .convexity import Convexity, lq_ocp_convexity
from .convexify import Convexification, convexify
from .systems import canonical_adjoint
from .qp import LQOCPSolver, lq_solver, solve_lq_ocp
from .compare import LQComparison, compare_lq_nl
from .assumptions import AssumptionReport, Check, check_assumptions
from .invariance import InvarianceResult, adjoint_invariance
from .turnpike import MultiplierEstimate, estimate_multiplier
from .closed_loop import ClosedLoop, simulate_closed_loop
from .invariant_planes import InvariantPlane, InvariantPlanes, invariant_planes
from .horizon import MinTimeResult, MinTimeSolver, min_time_horizon, min_time_map, min_time_maps
from .reachable import ReachableSample, reachable_basis, reachable_states
from .sweep import HorizonStudy, grid_states, sobol_states, stabilizing_horizon
from . import periodic
from .periodic import (OrbitComparison, OrbitPoint, PeriodicCertificate, PeriodicHorizons, PeriodicInvariance,
                       PeriodicLQ, PeriodicOrbit, PeriodicSearch, PeriodicStudy, best_periodic_operation,
                       compare_orbit_lq_nl, linearize_orbit, periodic_certificate, periodic_horizons,
                       periodic_invariance, periodic_markdown, periodic_ocp_solver, periodic_study, plot_orbit,
                       simulate_periodic_closed_loop, solve_periodic_ocp, solve_periodic_orbit)
from . import plotting
from .cache import clear_cache
from .interop.dompc import terminal_penalty
from . import noise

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
]
