"""Built-in models.

- :func:`cstr`: the paper's reactor (eq. (18), with its sign corrected);
  :func:`cstr_chain`: a chain of them, a model that scales (``nx = 2·n_tanks``).
- :func:`lq_example`: linear-quadratic with an indefinite Hessian, steady state
  and LQ approximation known in closed form.
- :func:`bound_active`: the optimal steady state on an input bound.
- :func:`indefinite_storage`: strictly dissipative only with an indefinite storage.
- :func:`active_indefinite`: an indefinite ``W`` that is positive definite on the
  critical cone of its active bound.
- :func:`van_de_vusse`: Klatt & Engell's four-state reactor with jacket cooling
  (an ODE; its optimum lies on the cooling bound).
- :func:`bailey`: Sincic & Bailey's stiff reactor, where periodic operation beats
  the steady state (an ODE, Radau collocation).

Models from the economic MPC literature, with their published data
(:mod:`lqempc.models.literature`):

- :func:`williams_otto`: the Williams–Otto reactor (six mass fractions, profit,
  composition limits active at the optimum, uncontrollable conservation mode).
- :func:`ethylene_oxide`: the dimensionless ethylene oxide reactor.
- :func:`jacketed_cstr`: an exothermic CSTR whose heat-removal limit (a mixed
  state/input path constraint) is active at the optimum.
- :func:`evaporator`: the forced-circulation evaporator (``X2 ≥ 25 %`` active).
- :func:`growth`: the Brock–Mirman optimal growth model.
- :func:`quadruple_tank`: Johansson's quadruple tank.
- :func:`gruene_linear`: the scalar example ``x⁺ = 2x + u``, ``ℓ = u²``.
- :func:`cstr_cvodes`: the paper's reactor in continuous time with a CVODES
  integrator as dynamics.

A model of real-plant size: :func:`distillation_column`, Skogestad's column A
(82 states, composed evaluation, :mod:`lqempc.model.evaluation`).

:data:`ZOO` maps a short name to each factory.
"""

from .continuous import bailey, van_de_vusse
from .cstr import cstr, cstr_chain
from .distillation import distillation_column
from .examples import active_indefinite, bound_active, indefinite_storage, lq_example
from .literature import (ModelZoo, cstr_cvodes, ethylene_oxide, evaporator, growth, gruene_linear,
                         jacketed_cstr, quadruple_tank, williams_otto)

#: Short name → model factory (every factory takes keyword arguments for its variants).
ZOO = ModelZoo({
    "cstr": cstr,
    "cstr_chain": cstr_chain,
    "van_de_vusse": van_de_vusse,
    "bailey": bailey,
    "williams_otto": williams_otto,
    "ethylene_oxide": ethylene_oxide,
    "jacketed_cstr": jacketed_cstr,
    "evaporator": evaporator,
    "growth": growth,
    "quadruple_tank": quadruple_tank,
    "gruene_linear": gruene_linear,
    "cstr_cvodes": cstr_cvodes,
})

__all__ = ["cstr", "lq_example", "bound_active", "indefinite_storage", "active_indefinite",
           "van_de_vusse", "bailey", "cstr_chain",
           "williams_otto", "ethylene_oxide", "jacketed_cstr", "evaporator", "growth", "quadruple_tank",
           "gruene_linear", "cstr_cvodes", "distillation_column", "ZOO"]
