"""Build once, call often: the one cache behind lqempc's plain functions.

``solve_ocp``, ``solve_lq_ocp``, ``simulate_closed_loop``, ``compare_lq_nl``,
``check_assumptions``, ``adjoint_invariance``, ``min_time_horizon`` and the
sweeps' worker processes build CasADi solvers, QP set-ups, storages and
Riccati recursions that are expensive compared to a solve.  They find them
again here.  Every key is made by :func:`make_key` from the kind of object,
the steady state *by value* (``x̄, ū, λ̄, μ̄``), the horizon, the scheme and
the options' ``key()``: a setting that changes what is built is part of the
key, so a changed setting rebuilds.

Two stores, one :func:`clear_cache`:

- :func:`cached` hangs entries off an *owner* (an :class:`EconomicOCP`, an
  :class:`LQApproximation`, a solver object) through a weak reference: when
  the owner is garbage collected its entries go with it; at most
  :data:`MAX_PER_OWNER` per owner, least recently used dropped first;
- :func:`cached_by_value` keys entries by value alone, the model by its
  fingerprint (:func:`model_fingerprint`): worker processes receive a new
  copy of the model with every task, so they find their solvers by value; at
  most :data:`MAX_BY_VALUE` entries.

:data:`BUILDS` counts the builds by kind (``"OCPSolver"``, ``"LQOCPSolver"``,
…), so that a test can check that a repeated call did not rebuild.
"""

from __future__ import annotations

import hashlib
import pickle
import weakref
from collections import Counter, OrderedDict
from typing import Any, Callable, Hashable

import numpy as np

__all__ = ["cached", "cached_by_value", "clear_cache", "make_key", "model_fingerprint", "BUILDS",
           "MAX_PER_OWNER", "MAX_BY_VALUE", "array_key", "steady_state_key"]

#: entries kept per owner object
MAX_PER_OWNER = 32
#: entries kept in the value-keyed store (worker processes)
MAX_BY_VALUE = 64
#: builds done through the cache, by kind
BUILDS: Counter = Counter()
_STORE: "weakref.WeakKeyDictionary[Any, OrderedDict]" = weakref.WeakKeyDictionary()
_BY_VALUE: OrderedDict = OrderedDict()


def _lru_get(entries: OrderedDict, key, build: Callable[[], Any], kind: str, limit: int) -> Any:
    if key in entries:
        entries.move_to_end(key)
        return entries[key]
    obj = build()
    BUILDS[kind] += 1
    entries[key] = obj
    while len(entries) > limit:
        entries.popitem(last=False)
    return obj


def cached(owner: Any, key: Hashable, build: Callable[[], Any], kind: str) -> Any:
    """Return the object stored for ``(owner, kind, key)``, building it with ``build()`` if absent."""
    entries = _STORE.get(owner)
    if entries is None:
        entries = OrderedDict()
        _STORE[owner] = entries
    return _lru_get(entries, (kind, key), build, kind, MAX_PER_OWNER)


def cached_by_value(key: Hashable, build: Callable[[], Any], kind: str) -> Any:
    """Return the object stored for ``(kind, key)`` (a key by value), building it if absent."""
    return _lru_get(_BY_VALUE, (kind, key), build, kind, MAX_BY_VALUE)


def clear_cache() -> None:
    """Drop every cached solver, storage, recursion and steady state (the build counts stay).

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
    _BY_VALUE.clear()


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


def steady_state_key(ss) -> tuple:
    """``x̄, ū, λ̄, μ̄`` by value (``None`` for no steady state)."""
    return None if ss is None else array_key(ss.x, ss.u, ss.lam, ss.mu)


def model_fingerprint(prob) -> str:
    """SHA-256 of the pickled model (its serialised CasADi functions, bounds and names)."""
    return hashlib.sha256(pickle.dumps(prob)).hexdigest()


def make_key(kind: str, *, model: Any = None, steady_state: Any = None, N: "int | None" = None,
             scheme: Any = None, options: Any = None, extra: Hashable = ()) -> tuple:
    """The key of a cache entry: kind, model, steady state by value, N, scheme, options' key.

    ``model`` is a fingerprint string (value-keyed store) or ``None`` when the
    model is the entry's owner; ``options`` an option object (its ``key()``)
    or ``None``; ``extra`` anything else that shapes the build.

    Examples
    --------
    >>> import lqempc as lq
    >>> from lqempc.core.cache import make_key
    >>> make_key("OCPSolver", N=5, scheme="ii", options=lq.OCPOptions()) == \\
    ...     make_key("OCPSolver", N=5, scheme="ii", options=lq.OCPOptions(newton=False))
    False
    """
    from ..options import value_key

    return (kind, model, steady_state_key(steady_state), None if N is None else int(N),
            None if scheme is None else str(scheme), value_key(options), value_key(extra))
