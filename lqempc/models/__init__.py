"""Built-in models.

- :func:`cstr`: the paper's reactor (eq. ex_nonlin, with its sign corrected);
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
"""

from .continuous import bailey, van_de_vusse
from .cstr import cstr, cstr_chain
from .examples import active_indefinite, bound_active, indefinite_storage, lq_example

__all__ = ["cstr", "lq_example", "bound_active", "indefinite_storage", "active_indefinite",
           "van_de_vusse", "bailey", "cstr_chain"]
