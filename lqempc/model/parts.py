"""The parts of :class:`lqempc.EconomicOCP` that are not its validation: its boxes and its other constructors.

- :class:`ModelBoxes`: the bounds and the boxes every sampler uses;
- :class:`ModelRows`: the stacked constraint function ``g`` and its row labels;
- :class:`ModelConstructors`: a model from an ODE, a copy with changes; the deprecated shims ``from_do_mpc`` and
  ``lift`` (of :func:`lqempc.interop.from_do_mpc` and :func:`lqempc.periodic.lift_model`).

They are mixins of :class:`lqempc.EconomicOCP` (a frozen dataclass that sets
``_xlb``, ``_xub``, ``_ulb``, ``_uub`` and ``_box`` in ``__post_init__``);
they hold no fields.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

import casadi as ca
import numpy as np

if TYPE_CHECKING:  # annotations only: problem.py imports this module
    from .problem import EconomicOCP

__all__ = ["ModelBoxes", "ModelConstructors"]


class ModelBoxes:
    """The bounds of ``x`` and ``u`` and the boxes of the samplers."""

    @property
    def sample_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` over ``z = [x; u]`` from ``sample_box`` (NaN where it gives no value)."""
        return self._box[0].copy(), self._box[1].copy()

    def finite_box(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` over ``z = [x; u]``: bounds where finite, else the ``sample_box``
        (``±inf`` where neither gives a value)."""
        lb = np.concatenate([self._xlb, self._ulb])
        ub = np.concatenate([self._xub, self._uub])
        blo, bhi = self._box
        lo = np.where(np.isfinite(lb), lb, np.where(np.isfinite(blo), blo, -np.inf))
        hi = np.where(np.isfinite(ub), ub, np.where(np.isfinite(bhi), bhi, np.inf))
        return lo, hi

    def sampling_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite ``(lo, hi)`` over ``z = [x; u]`` for samplers.

        Bounds where finite, else the ``sample_box``, else a unit interval
        next to a finite side (or ``[-1, 1]``).
        """
        lb = np.concatenate([self._xlb, self._ulb])
        ub = np.concatenate([self._xub, self._uub])
        blo, bhi = self._box
        lo = np.where(np.isfinite(lb), lb, blo)
        hi = np.where(np.isfinite(ub), ub, bhi)
        lo = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi - 2.0, -1.0))
        hi = np.where(np.isfinite(hi), hi, lo + 2.0)
        return lo, hi

    # -- the bounds (copies) ---------------------------------------------
    @property
    def x_lb(self) -> np.ndarray:
        return self._xlb.copy()

    @property
    def x_ub(self) -> np.ndarray:
        return self._xub.copy()

    @property
    def u_lb(self) -> np.ndarray:
        return self._ulb.copy()

    @property
    def u_ub(self) -> np.ndarray:
        return self._uub.copy()


class ModelRows:
    """The stacked constraint function ``g = (x - x_ub, x_lb - x, u - u_ub, u_lb - u, h)`` and its row labels."""

    @property
    def ng(self) -> int:
        """Number of rows of the stacked constraint function ``g``."""
        return 2 * self.nx + 2 * self.nu + self.nh

    def g_names(self) -> list[str]:
        """Labels of the rows of ``g`` in lqempc's fixed order."""
        return (
            [f"x[{i}] <= ub" for i in range(self.nx)]
            + [f"x[{i}] >= lb" for i in range(self.nx)]
            + [f"u[{i}] <= ub" for i in range(self.nu)]
            + [f"u[{i}] >= lb" for i in range(self.nu)]
            + [f"h[{i}] <= 0" for i in range(self.nh)]
        )

    def g(self, x, u):
        """The stacked constraint function ``g(x, u)`` (CasADi or numeric)."""
        return ca.vertcat(
            x - self._xub, self._xlb - x, u - self._uub, self._ulb - u, self._h(x, u)
        )


class ModelConstructors:
    """A model from an ODE or a do-mpc model; a copy with changes; the ``P``-step model."""

    @classmethod
    def from_ode(cls, ode: Callable, stage_cost: Callable, nx: int, nu: int, h: float, *,
                 method: str = "rk4", steps: int = 1, degree: int = 3, newton: int = 4,
                 cost: str = "integrate", evaluation: str = "auto", **kwargs) -> "EconomicOCP":
        """A model from a continuous-time ODE ``ẋ = ode(x, u)`` sampled with period ``h``.

        Parameters
        ----------
        ode, stage_cost : callable
            ``ẋ`` and the running cost ``ℓ_c(x, u)`` on CasADi symbols.
        nx, nu : int
        h : float
            Sampling time; the input is held constant over each interval.
        method : {"euler", "rk4", "collocation"}
            Explicit Euler, classical Runge–Kutta (default) or Radau IIA
            collocation of degree ``degree``.
        steps : int
            Integrator steps per interval.
        degree, newton : int
            Collocation degree and Newton iterations on its equations.
        cost : {"integrate", "sample"}
            ``"integrate"`` (default): the stage cost is ``∫_0^h ℓ_c dt`` by the
            same scheme; ``"sample"``: ``h·ℓ_c(x_k, u_k)``.
        evaluation : {"auto", "expand", "compose"}
            How derivatives are evaluated (:mod:`lqempc.model.evaluation`):
            ``"expand"`` writes the sampled map out in SX and differentiates
            it symbolically; ``"compose"`` (explicit schemes) composes the
            substeps from the compiled right-hand side; ``"auto"`` (default)
            composes where the map written out has more than
            :data:`lqempc.model.evaluation.COMPOSE_NODES` nodes.  The values of
            ``f`` and ``ℓ`` are the same either way.
        **kwargs
            Any other :class:`EconomicOCP` argument (bounds, names, …).

        Returns
        -------
        EconomicOCP
            Its ``dynamics`` and ``stage_cost`` are plain SX functions (no
            call nodes); ``continuous`` keeps the ODE, ``h`` and the method.

        Notes
        -----
        See :func:`lqempc.model.discretize.discretize` for the schemes and their orders.

        Examples
        --------
        >>> import casadi as ca
        >>> import lqempc as lq
        >>> prob = lq.EconomicOCP.from_ode(lambda x, u: ca.vertcat(-x[0] + u[0]),
        ...                                lambda x, u: (x[0] - 1) ** 2 + u[0] ** 2,
        ...                                nx=1, nu=1, h=0.1, method="rk4")
        >>> x1 = float(prob.f([1.0], [0.0]))      # exact: exp(-0.1)
        >>> round(x1, 6)
        0.904837
        >>> prob.continuous["method"], prob.continuous["h"]
        ('rk4', 0.1)
        """
        from .discretize import discretize, right_hand_side
        from .evaluation import EVALUATIONS, choose_evaluation
        from ..exceptions import ModelError

        if evaluation not in EVALUATIONS:
            raise ModelError(f"evaluation must be one of {EVALUATIONS}, got {evaluation!r}")
        F, L = discretize(ode, stage_cost, nx, nu, h, method=method, steps=steps, degree=degree,
                          newton=newton, cost=cost)
        info = {"ode": ode, "stage_cost": stage_cost, "h": float(h), "method": method, "steps": steps,
                "degree": degree, "newton": newton, "cost": cost, "fc": right_hand_side(ode, stage_cost, nx, nu)}
        ev = choose_evaluation(evaluation, F.n_nodes(), method)
        return cls(F, L, nx, nu, continuous=info, evaluation=ev, **kwargs)

    @classmethod
    def from_do_mpc(cls, model, **kwargs) -> "EconomicOCP":
        """Deprecated (goes in the next release): :func:`lqempc.interop.from_do_mpc`, which it calls.

        A constructor of the interop layer, kept here for one release as a shim: the one documented call of
        the model layer into a layer above it (``tests/test_api_layers.py``).

        Examples
        --------
        >>> import lqempc as lq
        >>> callable(lq.EconomicOCP.from_do_mpc)
        True
        """
        from .._compat import warn_renamed
        from ..interop.dompc import from_do_mpc

        warn_renamed("EconomicOCP.from_do_mpc(model, ...)", "lqempc.interop.from_do_mpc(model, ...)")

        return from_do_mpc(model, **kwargs)

    def replace(self, **changes) -> "EconomicOCP":
        """Return a copy with some constructor arguments changed."""
        kw = dict(
            dynamics=self.dynamics, stage_cost=self.stage_cost, nx=self.nx, nu=self.nu,
            x_bounds=self.x_bounds, u_bounds=self.u_bounds,
            constraints=self.constraints, name=self.name, x_names=self.x_names,
            u_names=self.u_names, sample_box=self.sample_box, continuous=self.continuous,
            jacobian_rtol=self.jacobian_rtol, evaluation=self.evaluation,
        )
        kw.update(changes)
        return type(self)(**kw)

    def lift(self, P: int) -> "EconomicOCP":
        """Deprecated (goes in the next release): :func:`lqempc.periodic.lift_model`, which it calls.

        The ``P``-step model, whose steady states are this model's ``P``-periodic orbits.  A constructor of the
        periodic layer, kept here for one release as a shim: the one other documented call of the model layer
        into a layer above it (``tests/test_api_layers.py``).

        Examples
        --------
        >>> import warnings
        >>> import lqempc as lq
        >>> with warnings.catch_warnings(record=True) as w:
        ...     warnings.simplefilter("always")
        ...     lifted = lq.models.cstr().lift(3)
        >>> lifted.nx, lifted.nu, lifted.name, w[0].category.__name__
        (2, 3, 'cstr-lift3', 'DeprecationWarning')
        """
        from .._compat import warn_renamed
        from ..periodic.lift import lift_model

        warn_renamed("EconomicOCP.lift(P)", "lqempc.periodic.lift_model(prob, P)")

        return lift_model(self, P)
