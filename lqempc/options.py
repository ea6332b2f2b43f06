"""Solver settings as frozen option objects, each with one ``key()`` for the caches.

Every setting that changes what a solver builds or returns lives in one of
these objects, and every cache key is made from its ``key()``
(:func:`lqempc.core.cache.make_key`): a setting left out of a key would hand back a
solver built for other settings, silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping, Optional

import numpy as np

from .exceptions import ModelError

__all__ = ["OCPOptions", "LQOptions", "MinTimeOptions", "OCP_METHODS", "LQ_METHODS", "value_key"]

#: algorithms of the nonlinear OCP: the fallback chain starts at the named one
OCP_METHODS = ("sqp", "ipopt", "fatrop")
#: methods of the LQ-OCP
LQ_METHODS = ("auto", "osqp", "clarabel", "riccati")


def value_key(v: Any) -> Any:
    """A hashable, value-based key of nested options (dicts, arrays, option objects, storages)."""
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if hasattr(v, "key") and callable(v.key):
        return v.key()
    if isinstance(v, np.ndarray) or (hasattr(v, "__array__") and not isinstance(v, (list, tuple, dict))):
        a = np.ascontiguousarray(np.asarray(v, float))
        return ("array", a.shape, a.tobytes())
    if isinstance(v, Mapping):
        return tuple(sorted((str(k), value_key(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(value_key(x) for x in v)
    if hasattr(v, "__dataclass_fields__"):
        return (type(v).__name__,) + tuple(value_key(getattr(v, f.name)) for f in fields(v))
    return repr(v)


class _Options:
    """Value semantics from ``key()``: equal options are interchangeable in every cache."""

    def key(self) -> tuple:
        return (type(self).__name__,) + tuple((f.name, value_key(getattr(self, f.name))) for f in fields(self))

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other.key() == self.key()

    def __hash__(self) -> int:
        return hash(self.key())

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def _freeze_dicts(self, *names: str) -> None:
        for name in names:
            v = getattr(self, name)
            if v is None:
                v = {}
            if not isinstance(v, Mapping):
                raise ModelError(f"{type(self).__name__}.{name} must be a dict of solver options, got {v!r}")
            object.__setattr__(self, name, dict(v))


@dataclass(frozen=True, eq=False)
class OCPOptions(_Options):
    """Settings of the nonlinear OCP solver (:class:`lqempc.OCPSolver`).

    Parameters
    ----------
    method : {"sqp", "ipopt", "fatrop"}
        Where the fallback chain starts.  ``"sqp"`` (default): the
        Newton–Riccati path (if ``newton``), then the rotated SQP, then Ipopt;
        ``"fatrop"``: FATROP, then Ipopt; ``"ipopt"``: Ipopt only.
    newton : bool
        Try the Newton–Riccati path first with ``method="sqp"``.
    ipopt, sqp, fatrop : dict
        Extra options of Ipopt, CasADi's ``sqpmethod`` and FATROP, merged over
        lqempc's defaults.
    storage : QuadraticStorage, optional
        Storage of the SQP's rotation (default: the one computed for the model).
    recall : int
        Solutions a closed loop keeps with their states (:mod:`lqempc.ocp.recall`):
        a warm-started solve from a state met again starts from its solution.
        0 switches this off; at most 1000.

    Examples
    --------
    >>> import lqempc as lq
    >>> a = lq.OCPOptions(method="sqp", ipopt={"max_iter": 100})
    >>> a == lq.OCPOptions(ipopt={"max_iter": 100}), a == a.replace(newton=False)
    (True, False)
    """

    method: str = "sqp"
    newton: bool = True
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    sqp: Mapping[str, Any] = field(default_factory=dict)
    fatrop: Mapping[str, Any] = field(default_factory=dict)
    storage: Optional[Any] = None
    recall: int = 4

    def __post_init__(self) -> None:
        if self.method not in OCP_METHODS:
            raise ModelError(f"unknown method {self.method!r}: expected one of {OCP_METHODS}")
        if not isinstance(self.newton, (bool, np.bool_)):
            raise ModelError(f"newton must be True or False, got {self.newton!r}")
        if isinstance(self.recall, (bool, np.bool_)) or not isinstance(self.recall, (int, np.integer)) \
                or not 0 <= self.recall <= 1000:
            raise ModelError(f"recall must be an integer from 0 to 1000, got {self.recall!r}")
        self._freeze_dicts("ipopt", "sqp", "fatrop")


@dataclass(frozen=True, eq=False)
class LQOptions(_Options):
    """Settings of the LQ-OCP solver (:func:`lqempc.solve_lq_ocp`).

    Parameters
    ----------
    method : {"auto", "osqp", "clarabel", "riccati"}
        ``"auto"`` (default, the fastest that is equally right): the exact
        recursion, the active-set recursion, and Clarabel where both decline;
        ``"riccati"``: the exact recursion alone, certified only where no
        inequality is active; ``"osqp"``, ``"clarabel"``: that QP solver.
    settings : dict
        Solver settings merged over lqempc's tight defaults (OSQP, Clarabel).
    storage : QuadraticStorage, optional
        Storage of the rotation.

    Examples
    --------
    >>> import lqempc as lq
    >>> lq.LQOptions(method="clarabel").key() == lq.LQOptions(method="osqp").key()
    False
    """

    method: str = "auto"
    settings: Mapping[str, Any] = field(default_factory=dict)
    storage: Optional[Any] = None

    def __post_init__(self) -> None:
        if self.method not in LQ_METHODS:
            raise ModelError(f"unknown method {self.method!r}: expected one of {LQ_METHODS}")
        self._freeze_dicts("settings")


@dataclass(frozen=True, eq=False)
class MinTimeOptions(_Options):
    """Settings of the phase-1 problems of scheme (i) (:class:`lqempc.MinTimeSolver`).

    Parameters
    ----------
    ipopt : dict
        Extra Ipopt options.
    certify : bool
        Exclude horizons by invariant hyperplanes (:func:`lqempc.analysis.invariant_planes`)
        before any phase-1 solve; ``False`` solves every horizon the search asks for.

    Examples
    --------
    >>> import lqempc as lq
    >>> lq.MinTimeOptions(ipopt={"tol": 1e-10}).ipopt
    {'tol': 1e-10}
    """

    ipopt: Mapping[str, Any] = field(default_factory=dict)
    certify: bool = True

    def __post_init__(self) -> None:
        self._freeze_dicts("ipopt")
        if not isinstance(self.certify, bool):
            raise ModelError(f"certify must be True or False, got {self.certify!r}")
