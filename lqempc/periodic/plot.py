"""The orbit figure: states and inputs over one period, the steady state dashed."""

from __future__ import annotations

import pathlib
from typing import Optional

import numpy as np

from ..steady.sop import SteadyState
from .orbit import PeriodicOrbit

__all__ = ["plot_orbit"]


def plot_orbit(orbit: PeriodicOrbit, steady_state: Optional[SteadyState], path, *, dpi: int = 150) -> pathlib.Path:
    """Draw ``orbit`` over one period (``k = 0..P``, ``x_P = x_0``) with ``x̄``, ``ū`` dashed; save to ``path``.

    One panel per state (markers joined by lines) and per input (held over
    each step); the time axis has integer ticks, the axes the model's state
    and input names, and the legend sits above the panels, clear of the curves.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import lqempc as lq
    >>> prob = lq.EconomicOCP(lambda x, u: 0.5 * x + u, lambda x, u: x[0] ** 2 - 3 * u[0] ** 2, 1, 1,
    ...                       x_bounds=([-1], [1]), u_bounds=([-1], [1]), x_names=["level"], u_names=["flow"])
    >>> orb = lq.solve_periodic_orbit(prob, 2)
    >>> out = lq.plot_orbit(orb, lq.solve_steady_state(prob), pathlib.Path(tempfile.mkdtemp()) / "orbit.png")
    >>> out.exists()
    True
    """
    from matplotlib.figure import Figure  # no pyplot: no global backend or figure state is touched
    from matplotlib.ticker import MaxNLocator

    P, nx, nu = orbit.period, orbit.x.shape[1], orbit.u.shape[1]
    xn = list(orbit.x_names) or [f"x[{i}]" for i in range(nx)]
    un = list(orbit.u_names) or [f"u[{i}]" for i in range(nu)]
    k = np.arange(P + 1)
    X = np.vstack([orbit.x, orbit.x[:1]])
    U = np.vstack([orbit.u, orbit.u[-1:]])
    fig = Figure(figsize=(6.4, 1.55 * (nx + nu) + 0.9))
    axes = fig.subplots(nx + nu, 1, sharex=True, squeeze=False)[:, 0]
    for i in range(nx + nu):
        ax = axes[i]
        if i < nx:
            ax.plot(k, X[:, i], "o-", color="C0", lw=1.5, ms=3.5, label="orbit")
            bar = steady_state.x[i] if steady_state is not None else None
            ax.set_ylabel(xn[i])
        else:
            ax.step(k, U[:, i - nx], where="post", color="C1", lw=1.5, label="orbit (input held)")
            bar = steady_state.u[i - nx] if steady_state is not None else None
            ax.set_ylabel(un[i - nx])
        if bar is not None:
            ax.axhline(bar, color="0.35", ls="--", lw=1.2, label="steady state")
        ax.grid(alpha=0.3)
        ax.margins(y=0.15)
    axes[-1].set_xlabel("time step k (one period; k = P is k = 0 again)")
    axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[-1].set_xlim(0, P)
    handles = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    gain = f", {100 * orbit.gain:.3g} % cheaper than the steady state" if np.isfinite(orbit.gain) else ""
    fig.suptitle(f"{orbit.model_name}: period-{P} orbit{gain}", fontsize=10)
    fig.legend(handles.values(), handles.keys(), loc="upper center", ncol=len(handles), frameon=False,
               bbox_to_anchor=(0.5, 1.0 - 0.3 / fig.get_figheight()), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.45 / fig.get_figheight()))
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
