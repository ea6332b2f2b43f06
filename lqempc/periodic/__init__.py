"""Periodic operation: when the optimal steady state is not the optimal operating point.

- :func:`solve_periodic_orbit`, :func:`best_periodic_operation`: the cheapest
  ``P``-periodic orbits, verified by simulation and KKT residuals;
- :func:`lift_model`: the ``P``-step model, whose steady states are the orbits;
- :func:`solve_periodic_ocp`, :func:`simulate_periodic_closed_loop` (also
  ``solve_ocp(..., orbit=)`` and ``simulate_closed_loop(..., orbit=)``): the
  time-varying terminal schemes along an orbit;
- :func:`periodic_invariance`: the periodic invariance argument, stationarity and optimality;
- :func:`linearize_orbit`, :func:`periodic_certificate`, :func:`compare_orbit_lq_nl`:
  the LQ analysis along the orbit;
- :func:`periodic_horizons`: minimal stabilizing horizons of the three periodic schemes (a periodic Table 1);
- :func:`periodic_study`, :func:`periodic_markdown`, :func:`plot_orbit`: the report's section.

The check ``optimal_steady_state_operation`` of :mod:`lqempc.analysis.checks` uses
:func:`lqempc.periodic.witness.steady_state_witness`.
"""

from .orbit import GAIN_TOL, OrbitPoint, PeriodicOrbit, check_period, solve_periodic_orbit
from .search import PeriodicSearch, as_periods, best_periodic_operation
from .schemes import orbit_guess, periodic_ocp_solver, solve_periodic_ocp
from .closed_loop import orbit_deviation, simulate_periodic_closed_loop
from .lq import PeriodicLQ, linearize_orbit
from .dissipativity import PeriodicCertificate, periodic_certificate
from .invariance import PeriodicInvariance, periodic_invariance
from .compare import OrbitComparison, compare_orbit_lq_nl
from .horizons import PeriodicHorizons, periodic_horizons
from .study import PeriodicStudy, periodic_markdown, periodic_study
from .plot import plot_orbit
from .lift import lift_model
from . import witness  # noqa: F401 (registers the check optimal_steady_state_operation)

__all__ = ["PeriodicOrbit", "OrbitPoint", "solve_periodic_orbit", "check_period", "GAIN_TOL", "PeriodicSearch",
           "best_periodic_operation", "as_periods", "orbit_guess", "periodic_ocp_solver", "solve_periodic_ocp",
           "simulate_periodic_closed_loop", "orbit_deviation", "PeriodicLQ", "linearize_orbit",
           "PeriodicCertificate", "periodic_certificate", "PeriodicInvariance", "periodic_invariance",
           "OrbitComparison", "compare_orbit_lq_nl", "PeriodicHorizons", "periodic_horizons", "PeriodicStudy",
           "periodic_study", "periodic_markdown", "plot_orbit", "lift_model"]
