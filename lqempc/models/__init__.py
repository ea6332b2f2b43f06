"""Built-in models.

``cstr`` is the paper's reactor (eq. ex_nonlin, with its sign corrected);
``lq_example`` is a linear-quadratic model with an indefinite Hessian whose
steady state and LQ approximation are known in closed form;
``bound_active`` has its optimal steady state on an input bound;
``indefinite_storage`` is strictly dissipative only with an indefinite
storage; ``active_indefinite`` has an indefinite ``W`` that is positive
definite on the critical cone of its active bound.
"""

from .continuous import bailey, van_de_vusse
from .cstr import cstr, cstr_chain
from .examples import active_indefinite, bound_active, indefinite_storage, lq_example

__all__ = ["cstr", "lq_example", "bound_active", "indefinite_storage", "active_indefinite",
           "van_de_vusse", "bailey", "cstr_chain"]
