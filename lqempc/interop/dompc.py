r"""do-mpc models in, scheme (iii)'s terminal penalty back out.

:func:`from_do_mpc` reads a `do-mpc <https://www.do-mpc.com>`_ ``Model``
(continuous or discrete) and, optionally, the ``MPC`` built on it — bounds,
nonlinear constraints, stage cost — into an :class:`lqempc.EconomicOCP`, so
that lqempc can compute the optimal steady state, its multiplier ``λ̄``, the
LQ approximation and the paper's checks.  :func:`terminal_penalty` returns
``λ̄ᵀx`` as a CasADi expression or function for do-mpc's ``mterm``: scheme
(iii) in do-mpc.  :func:`dompc_settings` gives the ``MPC.set_param``
arguments under which do-mpc's OCP is the lqempc model's OCP.

do-mpc is not imported here: the objects are read through their attributes
(``model._x``, ``model._rhs_fun``, ``mpc.bounds``, ``mpc.lterm_fun``,
``mpc.nl_cons_list``), those of do-mpc 4.6–5.1.
"""

from __future__ import annotations

import warnings
from typing import Any, Callable, Mapping, Optional, Union

import casadi as ca
import numpy as np

from ..exceptions import ModelError
from ..model.problem import EconomicOCP
from ..steady.sop import SteadyState
from ..core.wording import plural

__all__ = ["from_do_mpc", "terminal_penalty", "dompc_settings"]

_EMPTY = ca.DM.zeros(0, 1)


# -- reading a do-mpc model ---------------------------------------------------------------
def _check_model(model: Any) -> None:
    needed = ("model_type", "_x", "_u", "_z", "_p", "_tvp", "_w", "flags")
    if not all(hasattr(model, a) for a in needed):
        raise ModelError(f"model must be a do_mpc.model.Model, got {type(model).__name__}")
    if not model.flags.get("setup", False) or not hasattr(model, "_rhs_fun"):
        raise ModelError("the do-mpc model is not set up: call model.setup() before from_do_mpc")
    if model.model_type not in ("continuous", "discrete"):
        raise ModelError(f"unknown do-mpc model_type {model.model_type!r}: expected 'continuous' or 'discrete'")


def _entries(struct) -> list[tuple[str, tuple]]:
    """``(name, shape)`` of the non-empty entries of a do-mpc (CasADi) structure, in its order."""
    out = []
    for key in struct.keys():
        shape = tuple(struct[key].shape)
        if int(np.prod(shape)) > 0:
            out.append((key, shape))
    return out


def _labels(struct) -> list[str]:
    """One label per scalar: the variable's name, ``name[i]`` for a vector or matrix (column-major)."""
    names = []
    for key, shape in _entries(struct):
        n = int(np.prod(shape))
        names += [key] if n == 1 else [f"{key}[{i}]" for i in range(n)]
    return names


def _fixed_values(model: Any, p: Optional[Mapping[str, Any]]) -> tuple[ca.DM, ca.DM]:
    """Numeric ``_p`` and ``_tvp`` vectors from ``p={name: value}``; every parameter needs a value."""
    p = dict(p or {})
    known = {}
    for kind, struct in (("_p", model._p), ("_tvp", model._tvp)):
        for key, shape in _entries(struct):
            known.setdefault(key, []).append((kind, shape))
    unknown = sorted(set(p) - set(known))
    if unknown:
        raise ModelError(f"p: {', '.join(map(repr, unknown))} is not a parameter of the do-mpc model "
                         f"(its parameters: {', '.join(sorted(known)) or 'none'})")
    missing = [(kind, key) for key, kinds in known.items() for kind, _ in kinds if key not in p]
    if missing:
        kind, key = missing[0]
        what = "time-varying parameter" if kind == "_tvp" else "parameter"
        raise ModelError(f"do-mpc {what} {key!r} has no value: pass p={{{key!r}: value}} "
                         f"(lqempc's OCP has fixed parameters)")
    vals = {}
    for kind, struct in (("_p", model._p), ("_tvp", model._tvp)):
        num = struct(0.0)                       # a numeric structure of the same layout
        for key, shape in _entries(struct):
            n = int(np.prod(shape))
            try:
                v = np.asarray(p[key], dtype=float)
            except (TypeError, ValueError) as exc:
                raise ModelError(f"p[{key!r}] must be numeric, got {p[key]!r}") from exc
            if v.size == 1:
                v = np.full(shape, float(v.reshape(-1)[0]))
            elif v.size != n:
                raise ModelError(f"p[{key!r}] must have {plural(n, 'entry')} (shape {shape}), got shape {np.shape(p[key])}")
            if not np.all(np.isfinite(v)):
                raise ModelError(f"p[{key!r}] must be finite, got {v.tolist()}")
            num[key] = ca.DM(v.reshape(shape))
        vals[kind] = ca.DM(num.cat)
    return vals["_p"], vals["_tvp"]


def _model_function(name: str, model: Any, expr, what: str) -> ca.Function:
    """``expr`` (in the model's ``_x, _u, _z, _tvp, _p``) as a CasADi function of them."""
    try:
        return ca.Function(name, [model._x, model._u, model._z, model._tvp, model._p], [expr],
                           ["_x", "_u", "_z", "_tvp", "_p"], [name])
    except Exception as exc:  # free symbols, wrong symbol type
        msg = str(exc).strip().splitlines()
        detail = next((line for line in msg if "free" in line.lower()), msg[-1] if msg else "")
        raise ModelError(f"{what} must be an expression in the do-mpc model's variables "
                         f"(_x, _u, _tvp, _p): {detail.strip()}") from exc


def _sx_friendly(f: ca.Function) -> ca.Function:
    """An MX function expanded to SX where CasADi can (do-mpc models built with symvar_type='MX')."""
    if f.is_a("MXFunction"):
        try:
            return f.expand()
        except Exception:  # keep the MX function: lqempc warns about the remaining call
            return f
    return f


def _bounds_of(mpc: Any, var_type: str, struct) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of ``_x`` or ``_u`` from ``mpc.bounds`` (``±inf`` where none is set)."""
    lo, hi = [], []
    for key, shape in _entries(struct):
        for side, out in (("lower", lo), ("upper", hi)):
            val = np.asarray(ca.DM(mpc.bounds[side, var_type, key]).full(), dtype=float)
            out.append(val.reshape(-1, order="F"))
    lb = np.concatenate(lo) if lo else np.zeros(0)
    ub = np.concatenate(hi) if hi else np.zeros(0)
    return lb, ub


def _stage_cost(model: Any, mpc: Any, lterm: Any, p_val: ca.DM, tvp_val: ca.DM) -> Callable:
    """The running cost as a callable ``(x, u) -> scalar``: ``lterm`` if given, else the MPC's."""
    if lterm is None:
        if mpc is None or not getattr(mpc, "flags", {}).get("set_objective", False) \
                or not hasattr(mpc, "lterm_fun"):
            raise ModelError("no stage cost: pass lterm= (a CasADi expression in the model's variables, or "
                             "a callable (x, u) -> scalar), or an MPC on which set_objective was called")
        fun = mpc.lterm_fun
    elif isinstance(lterm, (ca.SX, ca.MX, ca.DM)) or hasattr(lterm, "cat"):
        expr = lterm.cat if hasattr(lterm, "cat") else lterm
        if expr.numel() != 1:
            raise ModelError(f"lterm must be a scalar expression, got shape {expr.shape}")
        fun = _model_function("lterm", model, expr, "lterm")
    elif callable(lterm):
        return lterm
    else:
        raise ModelError(f"lterm must be a CasADi expression in the model's variables or a callable "
                         f"(x, u) -> scalar, got {type(lterm).__name__}")
    fun = _sx_friendly(fun)
    return lambda x, u: fun(x, u, _EMPTY, tvp_val, p_val)


def _constraints(model: Any, mpc: Any, p_val: ca.DM, tvp_val: ca.DM) -> Optional[Callable]:
    """``h(x, u) = m(x, u) - m_ub <= 0`` from ``mpc.set_nl_cons`` (rows with ``m_ub = inf`` dropped)."""
    exprs, ubs = [], []
    for item in getattr(mpc, "nl_cons_list", []):
        expr = item["expr"]
        expr = expr.cat if hasattr(expr, "cat") else expr
        if expr.numel() == 0:
            continue
        ub = np.broadcast_to(np.asarray(ca.DM(item["ub"]).full() if isinstance(item["ub"], ca.DM)
                                        else item["ub"], dtype=float).reshape(-1), (expr.numel(),))
        if np.any(np.isneginf(ub)) or np.any(np.isnan(ub)):
            raise ModelError(f"nonlinear constraint {item['expr_name']!r} has upper bound {ub.tolist()}: "
                             "it can never hold")
        keep = np.nonzero(np.isfinite(ub))[0]
        if keep.size:
            exprs.append(ca.vec(expr)[keep.tolist()])
            ubs.append(ub[keep])
    soft = [s["slack_name"] for s in getattr(mpc, "slack_vars_list", []) if s.get("slack_name") != "default"]
    if soft:
        warnings.warn(f"do-mpc soft constraint(s) {', '.join(map(repr, soft))}: lqempc's OCP takes them as "
                      "hard constraints h(x, u) <= ub (the slack and its penalty are left out)", stacklevel=3)
    if not exprs:
        return None
    fun = _sx_friendly(_model_function("h", model, ca.vertcat(*exprs), "a nonlinear constraint"))
    ub = ca.DM(np.concatenate(ubs))
    return lambda x, u: fun(x, u, _EMPTY, tvp_val, p_val) - ub


def _mpc_settings(mpc: Any):
    return getattr(mpc, "settings", None) or getattr(mpc, "_settings", None)


def from_do_mpc(model: Any, *, t_step: Optional[float] = None, mpc: Any = None,
                lterm: Union[Callable, "ca.SX", "ca.MX", None] = None, p: Optional[Mapping[str, Any]] = None,
                method: str = "rk4", steps: int = 1, degree: int = 3, cost: str = "integrate",
                name: Optional[str] = None, **kwargs) -> EconomicOCP:
    r"""An :class:`lqempc.EconomicOCP` from a do-mpc ``Model`` (and its ``MPC``).

    Parameters
    ----------
    model : do_mpc.model.Model
        After ``model.setup()``; ``'continuous'`` (``ẋ = rhs``) or
        ``'discrete'`` (``x⁺ = rhs``).  States and inputs keep their order and
        names (``name[i]`` for the entries of a vector variable); process noise
        ``_w`` is set to zero.
    t_step : float, optional
        Sampling time, in the model's time unit.  Needed for a continuous
        model; taken from ``mpc`` when not given (a different value is refused).
        Unused for a discrete model.
    mpc : do_mpc.controller.MPC, optional
        Read for the box bounds ``mpc.bounds`` of ``_x`` and ``_u`` (``±inf``
        where none is set), the constraints of ``mpc.set_nl_cons``
        (``m(x, u) <= ub`` becomes ``h = m - ub <= 0``; soft constraints are
        taken as hard ones, with a warning), and the stage cost ``lterm``
        of ``mpc.set_objective``.  The MPC's ``mterm``, ``rterm``, scaling and
        terminal bounds are not part of the model (lqempc's schemes set the
        terminal ingredients).  The MPC may or may not be set up.
    lterm : casadi.SX or casadi.MX or callable, optional
        The running cost ``ℓ_c``: an expression in the model's variables
        (``model.x['name']``, ``model.u['name']``, ``model.p`` ...) or a callable
        ``(x, u) -> scalar`` on stacked CasADi columns.  Replaces the MPC's.
    p : dict, optional
        ``{name: value}`` for every parameter ``_p`` and time-varying
        parameter ``_tvp`` of the model (scalars or arrays of the variable's
        shape).  lqempc's OCP has fixed parameters: one without a value is
        refused, and so is an unknown name.
    method : {"rk4", "euler", "collocation", "mpc"}
        Discretisation of a continuous model (:meth:`EconomicOCP.from_ode`);
        ``"mpc"`` takes do-mpc's own: Radau collocation of the MPC's
        ``collocation_deg`` on ``collocation_ni`` elements per interval.
    steps, degree : int
        Integrator steps per interval, collocation degree (ignored with ``"mpc"``).
    cost : {"integrate", "sample"}
        The sampled stage cost: ``∫₀ʰ ℓ_c dt`` (default) or ``h·ℓ_c(x_k, u_k)``.
        do-mpc adds ``lterm(x_k, u_k)`` once per interval, so ``"sample"``
        (with ``method="mpc"``) is do-mpc's OCP, up to the constant factor ``h``.
    name : str, optional
        Model label (default ``"do-mpc"``).
    **kwargs
        Any other argument of :class:`EconomicOCP` or :meth:`EconomicOCP.from_ode`
        (``sample_box``, ``newton``, ``jacobian_rtol``; ``x_bounds``, ``u_bounds``,
        ``constraints`` replace what was read from the MPC).

    Returns
    -------
    EconomicOCP

    Raises
    ------
    ModelError
        One line naming the cause: an algebraic state ``_z`` (lqempc's models
        are ODEs or difference equations), a parameter without a value, an
        integer input, a missing stage cost or sampling time.

    Notes
    -----
    A continuous model ``ẋ = f_c(x, u, p)`` with running cost
    ``ℓ_c(x, u, p)`` becomes, at the fixed parameter values,

    .. math:: x_{k+1} = F_h(x_k, u_k), \qquad \ell(x_k, u_k) = \int_0^h \ell_c(x(t), u_k)\,dt

    by :meth:`EconomicOCP.from_ode`; a discrete model is ``x⁺ = f(x, u, p)``
    with ``ℓ = lterm``.  do-mpc's own OCP is
    :math:`\min \sum_{k=0}^{N-1} \ell_c(x_k, u_k) + m(x_N)` over its
    collocation: with ``method="mpc", cost="sample"`` the two OCPs have the
    same dynamics and a stage cost that differs by the factor ``h``, which
    :func:`terminal_penalty` takes into account (``t_step=h``).

    Examples
    --------
    The paper's reactor in continuous time, written as a do-mpc user would:

    >>> import pytest
    >>> do_mpc = pytest.importorskip("do_mpc")
    >>> import lqempc as lq
    >>> from lqempc.interop import from_do_mpc
    >>> model = do_mpc.model.Model("continuous")
    >>> xA, xB = model.set_variable("_x", "x_A"), model.set_variable("_x", "x_B")
    >>> u = model.set_variable("_u", "u")
    >>> model.set_rhs("x_A", u * (1 - xA) / 10 - 1.2 * xA)
    >>> model.set_rhs("x_B", -u * xB / 10 + 1.2 * xA)
    >>> model.setup()
    >>> prob = from_do_mpc(model, t_step=0.1, lterm=-2 * u * xB + 0.5 * u + 0.1 * (u - 12) ** 2,
    ...                    x_bounds=([0, 0], [1, 1]), u_bounds=([0], [20]))
    >>> prob.x_names, prob.u_names
    (('x_A', 'x_B'), ('u',))
    >>> print(lq.solve_steady_state(prob).x)
    [0.5 0.5]

    A parameter needs a value:

    >>> m = do_mpc.model.Model("continuous")
    >>> x = m.set_variable("_x", "x"); k = m.set_variable("_p", "k"); v = m.set_variable("_u", "v")
    >>> m.set_rhs("x", -k * x + v); m.setup()
    >>> from_do_mpc(m, t_step=0.1, lterm=x ** 2 + v ** 2)
    Traceback (most recent call last):
        ...
    lqempc.exceptions.ModelError: do-mpc parameter 'k' has no value: pass p={'k': value} (lqempc's OCP has fixed parameters)
    >>> from_do_mpc(m, t_step=0.1, lterm=x ** 2 + v ** 2, p={"k": 2.0}).nx
    1
    """
    _check_model(model)
    z_names = _labels(model._z)
    if z_names:
        raise ModelError(f"the do-mpc model has algebraic state(s) {', '.join(map(repr, z_names))}: lqempc needs "
                         "an ODE or a difference equation; eliminate them (solve the algebraic equations) first")
    integer = list(getattr(model, "integer", []) or [])
    if integer:
        raise ModelError(f"integer input(s) {', '.join(map(repr, integer))}: lqempc's OCP is continuous")
    nx, nu = int(model._x.shape[0]), int(model._u.shape[0])
    if nu < 1:
        raise ModelError("the do-mpc model has no input: lqempc's OCP needs at least one")
    p_val, tvp_val = _fixed_values(model, p)
    n_w = int(model._w.shape[0])
    w0 = ca.DM.zeros(n_w, 1)
    rhs = _sx_friendly(model._rhs_fun)

    def dynamics(x, u):
        return rhs(x, u, _EMPTY, tvp_val, p_val, w0)

    stage = _stage_cost(model, mpc, lterm, p_val, tvp_val)
    opts: dict = {"x_names": _labels(model._x), "u_names": _labels(model._u), "name": name or "do-mpc"}
    if mpc is not None:
        opts["x_bounds"] = _bounds_of(mpc, "_x", model._x)
        opts["u_bounds"] = _bounds_of(mpc, "_u", model._u)
        h_fun = _constraints(model, mpc, p_val, tvp_val)
        if h_fun is not None:
            opts["constraints"] = h_fun
        rf = getattr(mpc, "rterm_factor", None)
        if getattr(mpc, "flags", {}).get("rterm_fun", False) or (
                rf is not None and np.any(np.asarray(ca.DM(rf.cat).full()) != 0)):
            warnings.warn("do-mpc's rterm (a penalty on input changes) is not part of lqempc's OCP and is left out",
                          stacklevel=2)
    opts.update(kwargs)
    if model.model_type == "discrete":
        return EconomicOCP(dynamics, stage, nx, nu, **opts)

    settings = _mpc_settings(mpc) if mpc is not None else None
    mpc_h = getattr(settings, "t_step", None) if settings is not None else None
    if t_step is None:
        t_step = mpc_h
    if t_step is None:
        raise ModelError("t_step is needed for a continuous do-mpc model: pass t_step=, or an MPC whose t_step is set")
    if mpc_h is not None and not np.isclose(float(mpc_h), float(t_step), rtol=1e-12, atol=0.0):
        raise ModelError(f"t_step={t_step!r} differs from the MPC's t_step={mpc_h!r}")
    if method == "mpc":
        if settings is None:
            raise ModelError("method='mpc' reads do-mpc's collocation settings: pass mpc=")
        if getattr(settings, "collocation_type", "radau") != "radau":
            raise ModelError(f"lqempc's collocation is Radau IIA; the MPC uses {settings.collocation_type!r} "
                             "collocation: set collocation_type='radau'")
        method, degree, steps = "collocation", int(settings.collocation_deg), int(settings.collocation_ni)
    return EconomicOCP.from_ode(dynamics, stage, nx, nu, float(t_step), method=method, steps=steps,
                                degree=degree, cost=cost, **opts)


# -- scheme (iii) back into do-mpc ----------------------------------------------------------
def terminal_penalty(ss: SteadyState, x: Any = None, *, t_step: Optional[float] = None):
    r"""Scheme (iii)'s terminal cost ``V_f(x) = λ̄ᵀx``, for do-mpc's ``mterm``.

    Parameters
    ----------
    ss : SteadyState
        A successful :func:`lqempc.solve_steady_state` of the model; ``λ̄ = ss.lam``.
    x : casadi.SX or casadi.MX or do-mpc structure or array_like, optional
        The state: e.g. do-mpc's ``model.x`` (its stacked ``.cat`` is used).
        Without it, a ``casadi.Function`` of ``x`` is returned.
    t_step : float, optional
        Divide by the sampling time: pass it when the lqempc model came from
        a *continuous* do-mpc model, whose OCP adds ``lterm`` once per interval
        without the factor ``h`` (see Notes).  Leave it out for a discrete model.

    Returns
    -------
    casadi.Function or casadi.SX or casadi.MX or float
        ``V_f`` as a function ``(x) -> scalar``; or ``λ̄ᵀx / t_step`` as an
        expression of ``x`` (a float for a numeric ``x``).

    Notes
    -----
    lqempc's Lagrangian is :math:`\ell + \lambda^\top (f(x, u) - x)` (README,
    "Multiplier convention"), so the rotated cost telescopes to
    :math:`\sum_k \tilde\ell = \sum_k \ell(x_k, u_k) + \bar\lambda^\top x_N - \bar\lambda^\top x_0`
    and scheme (iii) minimises :math:`\sum_k \ell + \bar\lambda^\top x_N` —
    a plus sign, :math:`\bar\lambda` as returned.  For a continuous model
    lqempc's stage cost is :math:`\int_0^h \ell_c\,dt \approx h\,\ell_c`, and
    :math:`\bar\lambda` is measured in the units of that cost.  do-mpc's
    objective :math:`\sum_k \ell_c(x_k,u_k) + m(x_N)` is :math:`1/h` times
    lqempc's, so its terminal cost is :math:`m(x) = \bar\lambda^\top x / h`.

    Examples
    --------
    >>> import numpy as np
    >>> import casadi as ca
    >>> import lqempc as lq
    >>> from lqempc.interop import terminal_penalty
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> Vf = terminal_penalty(ss)
    >>> float(Vf([0.5, 0.5]))                      # λ̄ = [-100, -200]
    -150.0
    >>> x = ca.SX.sym("x", 2)
    >>> print(terminal_penalty(ss, x))
    ((-100*x_0)+(-200*x_1))

    It is the terminal cost of lqempc's scheme (iii): the OCP with it in the
    objective of scheme (ii) has the same solution.

    >>> a = lq.solve_ocp(prob, [0.3, 0.6], 5, "iii", steady_state=ss)
    >>> J = sum(float(prob.ell(a.x[k], a.u[k])) for k in range(5)) + terminal_penalty(ss, a.x[5])
    >>> bool(abs(J - a.cost) < 1e-8)
    True
    """
    if not isinstance(ss, SteadyState):
        raise ModelError(f"ss must be a lqempc.SteadyState, got {type(ss).__name__}")
    if not ss.success:
        raise ModelError(f"the steady-state solve failed ({ss.status}): its λ̄ is no terminal penalty")
    scale = 1.0
    if t_step is not None:
        if isinstance(t_step, bool) or not (isinstance(t_step, (int, float, np.floating)) and np.isfinite(t_step)
                                             and t_step > 0):
            raise ModelError(f"t_step must be a positive number, got {t_step!r}")
        scale = float(t_step)
    lam = np.asarray(ss.lam, float).reshape(-1) / scale
    nx = lam.size
    if x is None:
        xs = ca.SX.sym("x", nx)
        return ca.Function("V_f", [xs], [ca.dot(ca.DM(lam), xs)], ["x"], ["V_f"])
    if hasattr(x, "cat"):            # a do-mpc / casadi.tools structure
        x = x.cat
    elif isinstance(x, (list, tuple)) and any(isinstance(v, (ca.SX, ca.MX)) for v in x):
        x = ca.vertcat(*x)
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        if x.numel() != nx:
            raise ModelError(f"x must have {plural(nx, 'entry')}, got shape {x.shape}")
        out = ca.mtimes(ca.DM(lam).T, ca.vec(x))
        return float(out) if isinstance(out, ca.DM) else out
    try:
        xv = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"x must be a CasADi expression or numeric with {plural(nx, 'entry')}, got {type(x).__name__}") from exc
    if xv.size != nx:
        raise ModelError(f"x must have {plural(nx, 'entry')}, got shape {np.shape(x)}")
    return float(lam @ xv)


def dompc_settings(prob: EconomicOCP, kind: str = "mpc") -> dict:
    r"""do-mpc settings under which do-mpc's OCP (or plant) is that of ``prob``.

    Parameters
    ----------
    prob : EconomicOCP
        A model made by :meth:`EconomicOCP.from_ode` (or :func:`from_do_mpc`)
        with ``method="collocation"``: do-mpc discretises continuous models by
        orthogonal collocation only.
    kind : {"mpc", "simulator"}
        Arguments of ``MPC.set_param`` (default), or of ``Simulator.set_param``
        for a plant that is the model's sampled map ``prob.f``.

    Returns
    -------
    dict
        ``"mpc"``: ``t_step``, ``state_discretization``, ``collocation_type``,
        ``collocation_deg``, ``collocation_ni`` and the two constraint
        placements ``cons_check_colloc_points=False`` (bounds at the interval
        boundaries ``x_k``, as in lqempc) and ``use_terminal_bounds=True``
        (the state bounds at ``x_N`` too).  ``"simulator"``: ``t_step``,
        ``integration_tool="collocation"`` and its ``integration_opts``
        (Radau, same degree and number of finite elements).

    Notes
    -----
    With these settings do-mpc's collocation equations are lqempc's Radau IIA
    steps (:mod:`lqempc.model.discretize`), which lqempc solves by ``newton``
    Newton iterations written out in SX and do-mpc as NLP constraints (the
    simulator: CasADi's collocation integrator with a rootfinder), so the
    maps agree to the Newton residual.  The stage costs agree for a model
    built with ``cost="sample"`` (``h·ℓ_c(x_k, u_k)``; do-mpc adds
    ``lterm(x_k, u_k)``, hence ``t_step`` in :func:`terminal_penalty`); with
    ``cost="integrate"`` they differ at ``O(h)``.  do-mpc's ``set_nl_cons``
    rows hold at ``k = 0..N-1``, lqempc's ``h`` at ``k = 0..N`` (with an
    auxiliary ``u_N``): the OCPs differ there when such a row is active at
    ``x_N``.

    Examples
    --------
    >>> import casadi as ca
    >>> import lqempc as lq
    >>> from lqempc.interop import dompc_settings
    >>> prob = lq.EconomicOCP.from_ode(lambda x, u: ca.vertcat(-x[0] + u[0]), lambda x, u: x[0] ** 2 + u[0] ** 2,
    ...                                nx=1, nu=1, h=0.5, method="collocation", degree=3, steps=2)
    >>> s = dompc_settings(prob)
    >>> s["t_step"], s["collocation_deg"], s["collocation_ni"]
    (0.5, 3, 2)
    >>> dompc_settings(prob, "simulator")["integration_opts"]
    {'collocation_scheme': 'radau', 'interpolation_order': 3, 'number_of_finite_elements': 2}
    """
    if kind not in ("mpc", "simulator"):
        raise ModelError(f"unknown kind {kind!r}: expected 'mpc' or 'simulator'")
    info = getattr(prob, "continuous", None)
    if not info:
        raise ModelError(f"{prob.name} is not a sampled ODE: build it with EconomicOCP.from_ode or from_do_mpc")
    if info.get("method") != "collocation":
        raise ModelError(f"{prob.name} is discretised by {info.get('method')!r}; do-mpc discretises continuous "
                         "models by collocation only: build the model with method='collocation' (or 'mpc')")
    h, deg, ni = float(info["h"]), int(info["degree"]), int(info["steps"])
    if kind == "simulator":
        return {"t_step": h, "integration_tool": "collocation",
                "integration_opts": {"collocation_scheme": "radau", "interpolation_order": deg,
                                     "number_of_finite_elements": ni}}
    return {"t_step": h, "state_discretization": "collocation", "collocation_type": "radau",
            "collocation_deg": deg, "collocation_ni": ni, "cons_check_colloc_points": False,
            "use_terminal_bounds": True}
