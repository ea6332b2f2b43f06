"""Build once, call often: the cache behind lqempc's plain functions.

``solve_ocp``, ``solve_lq_ocp``, ``simulate_closed_loop``, ``compare_lq_nl``,
``check_assumptions``, ``adjoint_invariance`` and ``min_time_horizon`` build
CasADi solvers and QP set-ups that are expensive compared to a solve.  They
find them again here, keyed by the objects they were given and the settings
that shape the build:

- entries hang off their *owner* (an :class:`EconomicOCP` or an
  :class:`LQApproximation`) through a weak reference: when the model is
  garbage collected its solvers go with it;
- at most :data:`MAX_PER_OWNER` entries per owner, least recently used
  dropped first;
- :func:`clear_cache` empties it; :data:`BUILDS` counts the builds by kind
  (``"OCPSolver"``, ``"LQOCPSolver"``, …), so that a test can check that a
  repeated call did not rebuild.

The solver objects themselves (:class:`lqempc.OCPSolver`,
:class:`lqempc.LQOCPSolver`) stay the explicit way to control builds.
"""

from __future__ import annotations

import weakref
from collections import Counter, OrderedDict
from typing import Any, Callable, Hashable

import numpy as np

__all__ = ["cached", "clear_cache", "BUILDS", "MAX_PER_OWNER", "array_key", "options_key"]

#: entries kept per owner object
MAX_PER_OWNER = 32
#: builds done through the cache, by kind
BUILDS: Counter = Counter()
_STORE: "weakref.WeakKeyDictionary[Any, OrderedDict]" = weakref.WeakKeyDictionary()


def cached(owner: Any, key: Hashable, build: Callable[[], Any], kind: str) -> Any:
    """Return the object stored for ``(owner, key)``, building it with ``build()`` if absent."""
    entries = _STORE.get(owner)
    if entries is None:
        entries = OrderedDict()
        _STORE[owner] = entries
    full = (kind, key)
    if full in entries:
        entries.move_to_end(full)
        return entries[full]
    obj = build()
    BUILDS[kind] += 1
    entries[full] = obj
    while len(entries) > MAX_PER_OWNER:
        entries.popitem(last=False)
    return obj


def clear_cache() -> None:
    """Drop every cached solver and steady state (the build counts stay).

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> a = lq.ocp_solver(prob, 5, "ii")
    >>> lq.clear_cache()
    >>> lq.ocp_solver(prob, 5, "ii") is a
    False
    """
    _STORE.clear()


def array_key(*arrays) -> tuple:
    """A hashable key of numeric arrays (their bytes and shapes)."""
    out = []
    for a in arrays:
        if a is None:
            out.append(None)
        else:
            a = np.ascontiguousarray(np.asarray(a, float))
            out.append((a.shape, a.tobytes()))
    return tuple(out)


def options_key(options: "dict | None") -> tuple:
    """A hashable key of a (nested) options dict."""
    if not options:
        return ()
    return tuple(sorted((str(k), options_key(v) if isinstance(v, dict) else repr(v))
                        for k, v in options.items()))


def steady_state_key(ss) -> tuple:
    return array_key(ss.x, ss.u, ss.lam, ss.mu)
