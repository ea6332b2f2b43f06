"""The economic optimal control problem (the paper's equation (1)) and its schemes.

An :class:`EconomicOCP` holds the model parts that the paper's OCP needs:
dynamics ``f``, stage cost ``ℓ``, box bounds and optional path constraints
``h(x, u) <= 0``.  Together, bounds and ``h`` form the constraint function
``g`` of the paper's eq. (2); :meth:`EconomicOCP.g_names` gives the fixed ordering of
its rows that every multiplier array ``mu`` in lqempc follows.
"""

from __future__ import annotations

import enum
import numbers
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import casadi as ca
import numpy as np

from ..exceptions import ModelError
from .parts import ModelBoxes, ModelConstructors, ModelRows
from ..core.wording import plural

__all__ = ["EconomicOCP", "Scheme", "as_scheme", "check_horizon", "check_state"]


class Scheme(str, enum.Enum):
    """The three terminal schemes compared by the paper.

    ``TERMINAL_EQUALITY`` is (i) ``V_f = 0, X_f = {x̄}``; ``FREE`` is (ii)
    ``V_f = 0, X_f = R^nx``; ``LINEAR_PENALTY`` is (iii) ``V_f = λ̄ᵀx``.
    The values are the paper's labels ``"i"``, ``"ii"``, ``"iii"``.

    Examples
    --------
    >>> import lqempc as lq
    >>> [str(s) for s in lq.Scheme]
    ['i', 'ii', 'iii']
    >>> lq.Scheme("iii") is lq.Scheme.LINEAR_PENALTY
    True
    """

    TERMINAL_EQUALITY = "i"
    FREE = "ii"
    LINEAR_PENALTY = "iii"

    def __str__(self) -> str:  # "i", not "Scheme.TERMINAL_EQUALITY"
        return self.value


def as_scheme(scheme: "Scheme | str") -> Scheme:
    """Return ``scheme`` as a :class:`Scheme`, accepting ``"i"``, ``"ii"``, ``"iii"``.

    Raises
    ------
    ModelError
        For anything else.

    Examples
    --------
    >>> import lqempc as lq
    >>> lq.as_scheme("ii")
    <Scheme.FREE: 'ii'>
    >>> lq.as_scheme("iv")
    Traceback (most recent call last):
        ...
    lqempc.exceptions.ModelError: unknown scheme 'iv': expected one of 'i', 'ii', 'iii' or a lqempc.Scheme
    """
    if isinstance(scheme, Scheme):
        return scheme
    if isinstance(scheme, str):
        key = scheme.strip()
        for s in Scheme:
            if key == s.value or key.upper() == s.name:
                return s
    raise ModelError(
        f"unknown scheme {scheme!r}: expected one of 'i', 'ii', 'iii' or a lqempc.Scheme"
    )


def check_horizon(N: object, name: str = "N") -> int:
    """Return ``N`` as an ``int`` if it is a positive integer, else raise ``ModelError``."""
    if isinstance(N, bool) or not isinstance(N, numbers.Integral) or int(N) < 1:
        raise ModelError(f"{name} must be a positive integer, got {N!r}")
    return int(N)


def check_steps(steps: object) -> int:
    """Return ``steps`` (closed-loop steps) as an ``int`` if it is a non-negative integer, else raise ``ModelError``."""
    if isinstance(steps, bool) or not isinstance(steps, numbers.Integral) or int(steps) < 0:
        raise ModelError(f"steps must be a non-negative integer, got {steps!r}")
    return int(steps)


def _as_vector(value: object, n: int, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what} must be numeric, got {value!r}") from exc
    if arr.size == 1 and n > 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,):
        raise ModelError(f"{what} must have length {n}, got shape {np.shape(value)}")
    if np.isnan(arr).any():
        raise ModelError(f"{what} contains NaN: {arr}")
    return arr


def _bounds(bounds: object, n: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    if bounds is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    try:
        lb, ub = bounds  # type: ignore[misc]
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{what} must be a pair (lb, ub), got {bounds!r}") from exc
    # None on a side, or for one entry, means "no bound" there
    def side(v, inf, name):
        if v is None:
            return np.full(n, inf)
        if isinstance(v, (list, tuple)):
            v = [inf if e is None else e for e in v]
        return _as_vector(v, n, f"{what} {name} bound")

    lb = side(lb, -np.inf, "lower")
    ub = side(ub, np.inf, "upper")
    bad = np.nonzero(lb > ub)[0]
    if bad.size:
        raise ModelError(
            f"{what}: lower bound exceeds upper bound at index {bad.tolist()} "
            f"(lb={lb[bad].tolist()}, ub={ub[bad].tolist()})"
        )
    return lb, ub


@dataclass(frozen=True, eq=False)
class EconomicOCP(ModelConstructors, ModelRows, ModelBoxes):
    r"""An economic OCP: dynamics, stage cost, bounds and path constraints.

    Parameters
    ----------
    dynamics : callable
        ``f(x, u) -> x_next``, evaluated on CasADi symbols of shapes
        ``(nx, 1)`` and ``(nu, 1)``; must return ``nx`` entries.
    stage_cost : callable
        ``ℓ(x, u) -> scalar``.
    nx, nu : int
        State and input dimensions (at least 1).
    x_bounds, u_bounds : pair of array_like, optional
        ``(lb, ub)``; infinite entries are allowed, NaN is not, ``lb <= ub``;
        ``None`` for a side means no bound on that side.
    constraints : callable, optional
        ``h(x, u) -> g`` with ``g <= 0`` (a column of any length).
    name : str
        A label used in reports.
    x_names, u_names : sequence of str, optional
        Labels of the states and inputs in figures and tables (default
        ``x[0]``, …, ``u[0]``, …).
    sample_box : pair of array_like, optional
        ``(lo, hi)`` of length ``nx`` (states) or ``nx + nu`` (states, then
        inputs): the box that every sampler (multi-start of the steady state,
        sampled dissipativity, initial-state grids) uses where a variable has
        no finite bound.  ``None`` entries fall back to the bounds.
    continuous : dict, optional
        Set by :meth:`from_ode`: the ODE, running cost, ``h`` and the method,
        so that a model can be rebuilt with one part changed.
    evaluation : {"expand", "compose"}
        How the stage functions' derivatives are evaluated
        (:mod:`lqempc.model.evaluation`): written out in SX (default), or, for a
        model of :meth:`from_ode` with an explicit scheme, composed of its
        substeps from the compiled right-hand side (large models; ``from_ode``
        chooses by the map's size).
    jacobian_rtol : float, optional
        Relative accuracy of the model's derivatives, which sets the
        tolerance of rank decisions (controllability, LICQ).  Default: round-off
        for models in plain SX; ``1e-6`` (CasADi's default CVODES/IDAS
        ``reltol``) when the dynamics call an adaptive integrator, whose
        sensitivities are only as accurate as its tolerances: pass yours.

    ``dynamics`` (and ``stage_cost``, ``constraints``) may also be a
    ``casadi.Function``: called positionally ``(x, u)``, or, for an
    integrator, as ``F(x0=x, p=u)["xf"]``.  It is expanded to SX where CasADi
    can (an integrator of the ``rk`` or ``collocation`` plugin created with
    ``simplify=True``); if an embedded call remains, a warning gives its cost
    per evaluation and the fix (:meth:`from_ode`).

    Notes
    -----
    The constraint function of the paper's eq. (2) is stacked as

    .. math:: g(x,u) = \begin{bmatrix} x - x_{ub} \\ x_{lb} - x \\ u - u_{ub} \\ u_{lb} - u \\ h(x,u)
              \end{bmatrix} \le 0,

    so :math:`g_x^\top \mu = \mu_{x,ub} - \mu_{x,lb} + h_x^\top \mu_h`.  Rows of
    infinite bounds are kept (their multiplier is always 0) so that every
    ``mu`` array has the same length :math:`n_g = 2 n_x + 2 n_u + n_h`.

    Examples
    --------
    A scalar tank whose level ``x`` is filled by ``u`` and that earns ``x``
    but pays ``10u²``:

    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.9 * x + u, lambda x, u: -x[0] + 10 * u[0] ** 2,
    ...                       nx=1, nu=1, x_bounds=([0], [10]), u_bounds=([0], [2]), name="tank")
    >>> prob.ng, prob.g_names()
    (4, ['x[0] <= ub', 'x[0] >= lb', 'u[0] <= ub', 'u[0] >= lb'])
    >>> ss = lq.solve_steady_state(prob)
    >>> print(ss.x, ss.u)
    [5.] [0.5]

    Inconsistent data is refused with one line:

    >>> lq.EconomicOCP(lambda x, u: x, lambda x, u: x[0], nx=1, nu=1, x_bounds=([1], [0]))
    Traceback (most recent call last):
        ...
    lqempc.exceptions.ModelError: x_bounds: lower bound exceeds upper bound at index [0] (lb=[1.0], ub=[0.0])
    """

    dynamics: Callable
    stage_cost: Callable
    nx: int
    nu: int
    x_bounds: Optional[tuple] = None
    u_bounds: Optional[tuple] = None
    constraints: Optional[Callable] = None
    name: str = "model"
    x_names: Optional[Sequence[str]] = None
    u_names: Optional[Sequence[str]] = None
    sample_box: Optional[tuple] = None
    continuous: Optional[dict] = None
    jacobian_rtol: Optional[float] = None
    evaluation: str = "expand"

    def __post_init__(self) -> None:
        _check_arguments(self)
        _check_evaluation(self)
        xlb, xub = _bounds(self.x_bounds, self.nx, "x_bounds")
        ulb, uub = _bounds(self.u_bounds, self.nu, "u_bounds")
        for attr, value in (("_box", _sample_box(self.sample_box, self.nx, self.nu)), ("_xlb", xlb), ("_xub", xub),
                            ("_ulb", ulb), ("_uub", uub)):
            object.__setattr__(self, attr, value)
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu)
        f = _evaluate("dynamics", self.dynamics, x, u, self.nx)
        ell = _evaluate("stage_cost", self.stage_cost, x, u, 1)
        h = _evaluate("constraints", self.constraints, x, u, None) if self.constraints is not None else ca.SX(0, 1)
        object.__setattr__(self, "nh", int(h.shape[0]))
        object.__setattr__(self, "_f", ca.Function("f", [x, u], [f], ["x", "u"], ["xf"]))
        object.__setattr__(self, "_l", ca.Function("l", [x, u], [ell], ["x", "u"], ["l"]))
        object.__setattr__(self, "_h", ca.Function("h", [x, u], [h], ["x", "u"], ["h"]))

    # -- CasADi functions of the model (built once) ----------------------
    @property
    def f(self) -> ca.Function:
        """CasADi function ``f(x, u)``."""
        return self._f

    @property
    def ell(self) -> ca.Function:
        """CasADi function ``ℓ(x, u)``."""
        return self._l

    @property
    def h(self) -> ca.Function:
        """CasADi function of the user path constraints ``h(x, u) <= 0``."""
        return self._h

    @property
    def embedded(self) -> tuple:
        """Class names of the functions the model's dynamics, cost and constraints still call
        (e.g. ``("CvodesInterface",)``); empty when the model is plain SX."""
        return tuple(sorted(set(embedded_functions(self._f) + embedded_functions(self._l)
                                + embedded_functions(self._h))))

    @property
    def derivative_rtol(self) -> float:
        """Relative accuracy of the model's Jacobians (``jacobian_rtol``, or its default)."""
        if self.jacobian_rtol is not None:
            return float(self.jacobian_rtol)
        return ADAPTIVE_INTEGRATOR_RTOL if any(c in _ADAPTIVE for c in self.embedded) else 0.0

    def __reduce__(self):
        """Pickle through the model's CasADi functions (serialised expression graphs).

        User callables (lambdas, closures) need not be picklable: a model sent
        to a worker process is rebuilt from ``f``, ``ℓ`` and ``h`` as CasADi
        functions, which evaluate on symbols exactly like the originals.
        """
        cont = None if self.continuous is None else {k: v for k, v in self.continuous.items()
                                                      if k not in ("ode", "stage_cost")}
        return (_rebuild, (self._f, self._l, self._h if self.nh else None, self.nx, self.nu,
                           (self._xlb, self._xub), (self._ulb, self._uub), self.name,
                           self.x_names, self.u_names, self.sample_box, self.jacobian_rtol, cont, self.evaluation))

    def __repr__(self) -> str:
        return f"EconomicOCP(name={self.name!r}, nx={self.nx}, nu={self.nu}, nh={self.nh})"


def _check_arguments(m: "EconomicOCP") -> None:
    """Dimensions, callables, names and ``jacobian_rtol`` of a new model; the names normalised to tuples."""
    for attr in ("nx", "nu"):
        v = getattr(m, attr)
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
            raise ModelError(f"{attr} must be an integer >= 1, got {v!r}")
    for attr in ("dynamics", "stage_cost"):
        if not callable(getattr(m, attr)):
            raise ModelError(f"{attr} must be callable f(x, u), got {getattr(m, attr)!r}")
    if m.constraints is not None and not callable(m.constraints):
        raise ModelError(f"constraints must be callable h(x, u) or None, got {m.constraints!r}")
    for attr, n, pre in (("x_names", m.nx, "x"), ("u_names", m.nu, "u")):
        names = getattr(m, attr)
        if names is None:
            names = [f"{pre}[{i}]" for i in range(n)]
        elif isinstance(names, str) or len(list(names)) != n:
            raise ModelError(f"{attr} must be a sequence of {n} names, got {names!r}")
        object.__setattr__(m, attr, tuple(str(v) for v in names))
    if m.jacobian_rtol is not None and not (np.isfinite(m.jacobian_rtol) and 0 <= m.jacobian_rtol < 1):
        raise ModelError(f"jacobian_rtol must be a number in [0, 1), got {m.jacobian_rtol!r}")


def _evaluate(part: str, fun: Callable, x, u, n: Optional[int]):
    """``fun`` on SX symbols, flattened to plain SX where CasADi can (:func:`_flatten_calls`)."""
    if isinstance(fun, ca.Function):
        out = _call_function(part, fun, x, u)
    else:
        try:
            out = fun(x, u)
        except Exception as exc:  # user code: report which part failed
            raise ModelError(f"{part}(x, u) failed on CasADi symbols: {type(exc).__name__}: {exc}") from exc
    out = _column(part, out, n)
    return _flatten_calls(part, fun, out, x, u, n)


def _rebuild(f, ell, h, nx, nu, xb, ub, name, x_names=None, u_names=None, sample_box=None,
             jacobian_rtol=None, continuous=None, evaluation="expand") -> EconomicOCP:
    return EconomicOCP(f, ell, nx, nu, x_bounds=xb, u_bounds=ub, constraints=h, name=name,
                       x_names=x_names, u_names=u_names, sample_box=sample_box, jacobian_rtol=jacobian_rtol,
                       continuous=continuous, evaluation=evaluation)


def _check_evaluation(m: "EconomicOCP") -> None:
    """``evaluation`` is one of the two, and ``"compose"`` has the substeps to compose."""
    from .evaluation import COMPOSE_METHODS

    if m.evaluation not in ("expand", "compose"):
        raise ModelError(f"evaluation must be 'expand' or 'compose', got {m.evaluation!r}")
    if m.evaluation == "compose":
        c = m.continuous or {}
        if "fc" not in c or c.get("method") not in COMPOSE_METHODS:
            raise ModelError("evaluation='compose' needs a model of EconomicOCP.from_ode with an explicit scheme "
                             f"({', '.join(COMPOSE_METHODS)}); this one is not")


def _sample_box(box, nx: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` over ``[x; u]`` from a ``sample_box`` argument (NaN where not given)."""
    lo, hi = np.full(nx + nu, np.nan), np.full(nx + nu, np.nan)
    if box is None:
        return lo, hi
    try:
        blo, bhi = box
    except (TypeError, ValueError) as exc:
        raise ModelError(f"sample_box must be a pair (lo, hi), got {box!r}") from exc
    for side, out in ((blo, lo), (bhi, hi)):
        if side is None:
            continue
        arr = np.array([np.nan if v is None else v for v in np.atleast_1d(np.asarray(side, dtype=object))],
                       dtype=float)
        if arr.size == 1:
            arr = np.full(nx, arr[0])
        if arr.size not in (nx, nx + nu):
            raise ModelError(f"sample_box sides must have length {nx} or {nx + nu}, got {arr.size}")
        out[:arr.size] = arr
    bad = np.isfinite(lo) & np.isfinite(hi) & (lo >= hi)
    if bad.any():
        raise ModelError(f"sample_box: lo must be below hi at index {np.nonzero(bad)[0].tolist()}")
    return lo, hi


_WARNED: set = set()
#: relative accuracy assumed for derivatives through an adaptive integrator (CasADi's default CVODES/IDAS reltol)
ADAPTIVE_INTEGRATOR_RTOL = 1e-6
_ADAPTIVE = ("CvodesInterface", "IdasInterface")


def _call_function(part: str, fun: "ca.Function", x, u):
    """A CasADi Function on SX symbols: positionally ``(x, u)``, or as an integrator ``(x0=x, p=u)["xf"]``."""
    try:
        fe = fun.expand()
    except Exception:  # e.g. CVODES/IDAS integrators: no SX form
        fe = fun
    names_in = fe.name_in()
    try:
        if "x0" in names_in and "p" in names_in and "xf" in fe.name_out():
            return fe(x0=x, p=u)["xf"]
        if fe.n_in() == 2:
            return fe(x, u)
    except Exception as exc:
        raise ModelError(f"{part}: calling the casadi.Function {fun.name()} failed: {exc}") from exc
    raise ModelError(f"{part}: a casadi.Function must take (x, u) or be an integrator with inputs "
                     f"x0, p; got inputs {names_in}")


def _column(part: str, out, n: Optional[int]):
    try:
        if isinstance(out, (list, tuple)):
            out = ca.vertcat(*out)
        out = ca.SX(out) if not isinstance(out, ca.SX) else out
    except Exception as exc:
        raise ModelError(f"{part}(x, u) must return a CasADi expression, got {type(out).__name__}") from exc
    if out.shape[1] != 1 and out.shape[0] == 1:
        out = out.T
    if out.shape[1] != 1:
        raise ModelError(f"{part}(x, u) must return a column, got shape {out.shape}")
    if n is not None and out.shape[0] != n:
        raise ModelError(f"{part}(x, u) must return {plural(n, 'entry')}, got shape {out.shape}")
    return out


def _n_calls(f: "ca.Function") -> int:
    return sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) == ca.OP_CALL)


def _flatten_calls(part: str, fun, out, x, u, n: Optional[int]):
    """Remove embedded call nodes (an integrator called inside a user's function) where CasADi can.

    A call left in the graph is evaluated, and differentiated, through the
    called function at every solver iteration (about 20× slower for an
    integrator than the same map in SX).  A lambda and a ``casadi.Function``
    get the same treatment: evaluated on MX symbols and expanded; what still
    calls out (CVODES, IDAS, integrators without ``simplify=True``) is kept,
    with one warning that states its cost per evaluation and the fix.
    """
    probe = ca.Function("probe", [x, u], [out])
    if not _n_calls(probe):
        return out
    if not isinstance(fun, ca.Function):
        try:
            X, U = ca.MX.sym("x", x.shape[0]), ca.MX.sym("u", u.shape[0])
            fm = ca.Function("flat", [X, U], [_column(part, fun(X, U), n)]).expand()
            if not _n_calls(fm):
                return fm(x, u)
        except Exception:  # the function does not evaluate on MX: keep the SX graph with its calls
            pass
    name = fun.name() if isinstance(fun, ca.Function) else getattr(fun, "__name__", part)
    key = (part, name, tuple(f.class_name() for f in probe.find_functions()))
    if key not in _WARNED:
        import time
        import warnings

        _WARNED.add(key)
        xv, uv = np.ones(x.shape[0]) * 0.5, np.ones(u.shape[0]) * 0.5
        t0 = time.perf_counter()
        try:
            for _ in range(20):
                probe(xv, uv)
            per = f"{(time.perf_counter() - t0) / 20 * 1e3:.3g} ms"
        except Exception:  # 0.5 may lie outside the integrator's domain
            per = "an unmeasured time"
        kinds = embedded_functions(probe)
        warnings.warn(f"{part}: {name!r} keeps {_n_calls(probe)} embedded call node(s) that CasADi cannot "
                      f"expand to SX ({per} per evaluation, and every derivative is evaluated through it); "
                      + "; ".join(call_advice(k) for k in kinds or ("Function",))
                      + "; lqempc evaluates each stage apart and remembers the points it met", stacklevel=5)
    return out


#: what each kind of CasADi function left as a call node is, and what can be done about it
CALL_ADVICE = {
    "RungeKutta": "an integrator of the 'rk' plugin: created with the option simplify=True it is the same "
                  "fixed-step scheme written out in SX",
    "Collocation": "an integrator of the 'collocation' plugin: created with the option simplify=True it is the "
                   "same scheme written out in SX",
    "CvodesInterface": "a CVODES integrator (adaptive steps, no SX form): for SX, a fixed-step scheme of the ODE, "
                       "lqempc.EconomicOCP.from_ode(ode, ..., method='rk4' or 'collocation')",
    "IdasInterface": "an IDAS integrator (adaptive steps, no SX form): for SX, a fixed-step scheme, "
                     "lqempc.EconomicOCP.from_ode(..., method='collocation')",
    "LinearInterpolant": "a linear interpolant: casadi.pw_lin(x, grid, values) is its exact SX form (1-D)",
    "BSplineInterpolant": "a B-spline interpolant: CasADi has no SX form of it; a polynomial fit of the table in "
                          "SX costs a few operations per evaluation (its accuracy is the fit's), casadi.pw_lin "
                          "is exact on the grid but its derivatives jump there",
    "External": "compiled external code: no SX form; give it its Jacobian (and Hessian) for exact derivatives",
    "GenericExternal": "compiled external code: no SX form; give it its Jacobian (and Hessian) for exact "
                       "derivatives",
}


def call_advice(kind: str) -> str:
    """What an embedded call node of class ``kind`` is and what applies to it (:data:`CALL_ADVICE`).

    Examples
    --------
    >>> call_advice("LinearInterpolant")
    'a linear interpolant: casadi.pw_lin(x, grid, values) is its exact SX form (1-D)'
    >>> call_advice("MyThing").startswith("a MyThing function")
    True
    """
    return CALL_ADVICE.get(kind, f"a {kind} function: if it is built from SX-able operations, pass it "
                                 "f.expand(); otherwise it stays a call")


def embedded_functions(f: "ca.Function") -> tuple:
    """Class names of the functions that ``f`` calls (empty for a plain SX graph)."""
    if not _n_calls(f):
        return ()
    wrappers = ("SXFunction", "MXFunction")  # graphs of their own, not external code
    return tuple(sorted({g.class_name() for g in f.find_functions() if g.class_name() not in wrappers}))


def check_state(prob: EconomicOCP, x0: object, name: str = "x0") -> np.ndarray:
    """Validate an initial state: shape ``(nx,)``, finite, inside the state bounds."""
    try:
        arr = np.asarray(x0, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name} must be numeric with {prob.nx} entries, got {x0!r}") from exc
    if arr.size != prob.nx or arr.ndim > 2 or (arr.ndim == 2 and 1 not in arr.shape):
        raise ModelError(f"{name} must have shape ({prob.nx},), got shape {arr.shape}")
    arr = arr.reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} must be finite, got {arr.tolist()}")
    out = (arr < prob._xlb - 1e-12) | (arr > prob._xub + 1e-12)
    if out.any():
        raise ModelError(
            f"{name} = {arr.tolist()} lies outside the state bounds "
            f"[{prob._xlb.tolist()}, {prob._xub.tolist()}] at index {np.nonzero(out)[0].tolist()}"
        )
    return arr
