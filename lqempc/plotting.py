"""Figures (matplotlib, Agg backend when no display is set).

:func:`plot_min_time` and :func:`plot_deviation_fit` are the paper's Figure 1
(left and right); :func:`plot_adjoints` shows the adjoint invariance,
:func:`plot_lq_errors` and :func:`plot_lq_trajectories` the LQ-vs-nonlinear
comparison.  Each returns its ``matplotlib`` figure.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_lq_errors", "plot_lq_trajectories", "plot_adjoints", "plot_min_time",
           "plot_deviation_fit"]

_LABELS = {"x": r"$\|x_{LQ}-x\|_\infty$", "u": r"$\|u_{LQ}-u\|_\infty$",
           "lam": r"$\|\lambda_{LQ}-\lambda\|_\infty$", "mu": r"$\|\mu_{LQ}-\mu\|_\infty$"}


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            matplotlib.use("Agg")
        except Exception:  # pragma: no cover - a GUI backend already in use
            pass
    import matplotlib.pyplot as plt

    return plt


def plot_lq_errors(comparisons, ax=None, left_out: "dict | None" = None):
    """Error against radius on log-log axes with a reference slope 2.

    Parameters
    ----------
    comparisons : LQComparison or sequence of them
        One line per quantity and comparison; each scheme has its own line
        style, each quantity its own marker.
    left_out : dict, optional
        ``scheme → reason`` for schemes not compared; said in the figure.

    Examples
    --------
    >>> import lqempc as lq
    >>> c = lq.compare_lq_nl(lq.models.cstr(), 10, "iii")
    >>> fig = lq.plotting.plot_lq_errors(c)
    >>> fig.axes[0].get_xscale(), fig.axes[0].get_yscale()
    ('log', 'log')
    """
    plt = _plt()
    comps = comparisons if isinstance(comparisons, (list, tuple)) else [comparisons]
    if ax is None:
        fig, ax = plt.subplots(figsize=(8.2, 4.4))
    else:
        fig = ax.figure
    markers = {"x": "o", "u": "s", "lam": "^"}
    for c in comps:
        key = str(c.scheme)
        st = SCHEME_STYLE.get(key, {})
        for k, m in markers.items():
            e = np.asarray(c.errors[k])
            ok = np.isfinite(e) & (e > 0)
            if ok.any():
                lab = _LABELS[k] + (" mod V" if k == "lam" and c.unobservable_basis is not None
                                    and c.unobservable_basis.shape[1] else "")
                ax.loglog(c.radii[ok], e[ok], ls=st.get("ls", "-"), color=None, marker=m, ms=4,
                          label=f"({key}) {lab}, slope {c.order[k]:.2f}")
    if comps:
        r = comps[0].radii
        ref = (r / r[0]) ** 2
        ax.loglog(r, ref * 1e-3, "k-", lw=0.8, alpha=0.6, label=r"reference slope 2")
        ax.set_title(f"LQ-OCP vs nonlinear OCP, N = {comps[0].N}")
    ax.set_xlabel(r"$\|\hat x - \bar x\|$")
    ax.set_ylabel("max-norm error over the horizon")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    if left_out:
        ax.text(1.02, 0.0, "\n".join(f"({k}) left out: {v}" for k, v in left_out.items()),
                transform=ax.transAxes, fontsize=6.5, va="bottom", wrap=True)
    fig.tight_layout()
    return fig


def plot_lq_trajectories(nl, lq, x_bar=None, u_bar=None, lam_bar=None, title: str = "", *,
                         x_names=None, u_names=None):
    """LQ and nonlinear trajectories of ``x``, ``u``, ``λ`` overlaid for one ``x̂``.

    Solid lines are the nonlinear OCP, dashed the LQ-OCP (same colour per
    component); dotted grey lines are ``x̄``, ``ū``, ``λ̄``.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> nl = lq.solve_ocp(prob, [0.3, 0.6], 10, "iii", steady_state=ss)
    >>> lqs = lq.solve_lq_ocp(lq.linearize(prob, ss), [0.3, 0.6], 10, "iii")
    >>> fig = lq.plotting.plot_lq_trajectories(nl, lqs, ss.x, ss.u, ss.lam)
    >>> len(fig.axes)
    3
    """
    from matplotlib.ticker import MaxNLocator

    plt = _plt()
    nx, nu = nl.x.shape[1], nl.u.shape[1]
    x_names = list(x_names or [f"x[{i}]" for i in range(nx)])
    u_names = list(u_names or [f"u[{i}]" for i in range(nu)])
    fig, axs = plt.subplots(1, 3, figsize=(12, 3.6))
    k = np.arange(nl.x.shape[0])
    groups = ((nl.x, lq.x, x_names, x_bar, k), (nl.u, lq.u, u_names, u_bar, k[:-1]),
              (nl.lam, lq.lam, [f"λ of {n}" for n in x_names], lam_bar, k))
    for ax, (a, b, names, bar, kk) in zip(axs, groups):
        for i, name in enumerate(names):
            c = f"C{i % 10}"
            ax.plot(kk, a[:, i], "-", color=c, label=f"{name} nonlinear")
            ax.plot(kk, b[:, i], "--", color=c, label=f"{name} LQ")
        if bar is not None:
            for j, v in enumerate(np.atleast_1d(bar)):
                ax.axhline(v, color="grey", lw=0.8, ls=":", label="steady state" if j == 0 else None)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax, name in zip(axs, (r"state $x_k$", r"input $u_k$", r"adjoint $\lambda_k$")):
        ax.set_xlabel("k")
        ax.set_ylabel(name)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


#: one look per scheme, so that coinciding curves stay visible
SCHEME_STYLE = {"i": dict(color="C0", marker="o", ls="-", ms=6, mfc="none", lw=2.2),
                "ii": dict(color="C1", marker="s", ls="--", ms=4, lw=1.4),
                "iii": dict(color="C2", marker="^", ls=":", ms=4, lw=1.4)}


def plot_adjoints(results: dict, lam_bar, u_bar, note: str = "", *, raw: bool = False,
                  x_names=None, u_names=None):
    """λ_k and u_k of the three schemes started at ``x̄``, with ``λ̄`` and ``ū`` drawn in.

    Parameters
    ----------
    results : dict
        ``scheme → InvarianceResult`` (or anything with ``.lam`` and ``.u``),
        solved from ``x̂ = x̄``.  Where a result has ``lam_canonical`` that is
        drawn: for scheme (i) the representative of ``λ`` modulo the
        unobservable subspace that agrees with ``λ̄`` there.
    raw : bool
        Also draw scheme (i)'s raw solver adjoint (thin, grey).
    x_names, u_names : list of str, optional
        Labels of the state components (of ``λ``) and inputs.

    Examples
    --------
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> ss = lq.solve_steady_state(prob)
    >>> fig = lq.plotting.plot_adjoints(lq.adjoint_invariance(prob, 10, steady_state=ss), ss.lam, ss.u)
    >>> len(fig.axes) >= 2
    True
    """
    plt = _plt()
    nx, nu = len(lam_bar), len(u_bar)
    x_names = x_names or [f"x[{i}]" for i in range(nx)]
    u_names = u_names or [f"u[{i}]" for i in range(nu)]
    fig, axs = plt.subplots(1, nx + nu, figsize=(3.9 * (nx + nu), 3.6), squeeze=False)
    axs = axs[0]
    for s, res in results.items():
        key = str(getattr(s, "value", s))
        st = SCHEME_STYLE.get(key, {})
        lam = getattr(res, "lam_canonical", None)
        lam = res.lam if lam is None else lam
        label = f"scheme ({key})" + (" canonical λ" if key == "i" and lam is not res.lam else "")
        k = np.arange(lam.shape[0])
        for i in range(nx):
            axs[i].plot(k, lam[:, i], label=label, **st)
            if raw and key == "i" and lam is not res.lam:
                axs[i].plot(k, res.lam[:, i], color="0.6", lw=0.8, label="scheme (i) raw λ")
        ku = np.arange(res.u.shape[0])  # u_k for k = 0..N-1 only
        for j in range(nu):
            axs[nx + j].plot(ku, res.u[:, j], label=f"scheme ({key})", **st)
    for i in range(nx):
        axs[i].axhline(lam_bar[i], color="k", lw=0.9, ls=(0, (1, 2)), label=r"$\bar\lambda$")
        axs[i].set_ylabel(f"λ_k component of {x_names[i]}")
    for j in range(nu):
        axs[nx + j].axhline(u_bar[j], color="k", lw=0.9, ls=(0, (1, 2)), label=r"$\bar u$")
        axs[nx + j].set_ylabel(f"{u_names[j]} (u_k)")
    from matplotlib.ticker import MaxNLocator

    for ax in axs:
        ax.set_xlabel("k")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7, loc="best")
    axs[nx].legend(fontsize=7, loc="best")
    fig.suptitle(r"Open-loop solutions from $\hat x = \bar x$: adjoints and inputs")
    if note:
        fig.text(0.5, 0.005, note, ha="center", va="bottom", fontsize=8, wrap=True)
    fig.tight_layout(rect=(0, 0.07 if note else 0, 1, 1))
    return fig


def plot_min_time(points, values, tol: float, N_max: int, x_bar=None, labels=None, *, sampling: str = ""):
    """Figure 1 left: the minimal horizon ``N_x̄⁰(x̂)`` of scheme (i) over initial states.

    A discrete colour scale for the integer ``N``; states from which ``x̄`` is
    not reachable within ``N_max`` are red crosses; the legend sits outside
    the data.  One state: ``N`` against ``x̂`` with integer ticks.  More than
    two states: the pairwise projections (up to three panels), each marker
    one sample, with the sample count in the title.

    Examples
    --------
    >>> import numpy as np
    >>> import lqempc as lq
    >>> prob = lq.models.cstr()
    >>> X = lq.grid_states(prob, 3)
    >>> N = [lq.min_time_horizon(prob, x, N_max=8) for x in X]
    >>> fig = lq.plotting.plot_min_time(X, [np.nan if n is None else n for n in N], 1e-6, 8, x_bar=[0.5, 0.5])
    >>> fig.axes[0].get_xlabel() != ""
    True
    """
    from matplotlib.colors import BoundaryNorm
    from matplotlib.ticker import MaxNLocator

    plt = _plt()
    pts = np.asarray(points, float)
    vals = np.array([np.nan if v is None else v for v in values], float)
    nx = pts.shape[1]
    labels = list(labels or [f"x[{i}]" for i in range(nx)])
    feas = np.isfinite(vals)
    title = (rf"Scheme (i): minimal horizon, $|x_N-\bar x|_\infty \leq$ {tol:.0e}; "
             f"{feas.sum()} of {len(vals)} states reach x̄")
    if nx == 1:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        ax.plot(pts[feas, 0], vals[feas], "s", ms=5, label=r"$N^0_{\bar x}(\hat x)$")
        if (~feas).any():
            ax.plot(pts[~feas, 0], np.full((~feas).sum(), N_max + 1), "x", c="red", ms=7,
                    label=rf"not reachable for $N \leq {N_max}$ (drawn at {N_max + 1})")
        if x_bar is not None:
            ax.axvline(x_bar[0], color="k", ls=":", lw=0.8, label=r"$\bar x$")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(f"initial state {labels[0]}")
        ax.set_ylabel(r"$N^0_{\bar x}(\hat x)$")
        ax.set_title(title, fontsize=8)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        return fig
    pairs = [(0, 1)] if nx == 2 else [(0, 1), (0, 2), (1, 2)]
    fig, axs = plt.subplots(1, len(pairs), figsize=(4.3 * len(pairs) + 1.4, 4.4), squeeze=False,
                            layout="constrained")
    axs = axs[0]
    # every integer between the smallest and largest N gets a band, present or not,
    # so equal steps of N are equal steps of the colour bar
    levels = (np.arange(int(vals[feas].min()), int(vals[feas].max()) + 1) if feas.any()
              else np.array([0]))
    ticks = levels[::int(np.ceil(len(levels) / 12))]
    bounds = np.concatenate([levels - 0.5, [levels[-1] + 0.5]])
    cmap = plt.get_cmap("viridis", max(len(levels), 2))
    norm = BoundaryNorm(bounds, cmap.N)
    sc = None
    for ax, (i, j) in zip(axs, pairs):
        if feas.any():
            sc = ax.scatter(pts[feas, i], pts[feas, j], c=vals[feas], cmap=cmap, norm=norm, s=30, marker="s",
                            edgecolors="none")
        if (~feas).any():
            ax.scatter(pts[~feas, i], pts[~feas, j], marker="x", c="red", s=16, lw=0.8,
                       label=rf"not reachable for $N \leq {N_max}$")
        if x_bar is not None:
            ax.plot(x_bar[i], x_bar[j], "k*", ms=11, label=r"$\bar x$")
        ax.set_xlabel(labels[i])
        ax.set_ylabel(labels[j])
        ax.grid(alpha=0.2)
    if sc is not None:
        cb = fig.colorbar(sc, ax=list(axs), ticks=ticks, label=r"$N^0_{\bar x}(\hat x)$", pad=0.02)
        cb.ax.tick_params(labelsize=7)
    handles, labs = axs[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labs, fontsize=7, loc="outside lower center", ncol=len(handles))
    note = f"\npairwise projections of {len(vals)} samples ({sampling}); each marker is one sample" if nx > 2 else ""
    fig.suptitle(title + note, fontsize=9)
    return fig


def plot_deviation_fit(N_values, deviations, fit=None, paper=(7.6e-2, 0.29)):
    """Figure 1 right: eventual deviation ρ against N for scheme (ii), integer ticks on N.

    Examples
    --------
    >>> import lqempc as lq
    >>> fig = lq.plotting.plot_deviation_fit([1, 2, 4], [0.057, 0.042, 0.023], {"c": 0.077, "a": 0.30})
    >>> fig.axes[0].get_yscale()
    'log'
    """
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator, MaxNLocator, NullFormatter

    plt = _plt()
    N = np.asarray(N_values, float)
    d = np.asarray(deviations, float)
    fig, ax = plt.subplots(figsize=(5.6, 4.0))
    ok = np.isfinite(d) & (d > 0)
    ax.semilogy(N[ok], d[ok], "o", label=r"computed $\rho(N)$")
    grid = np.linspace(N.min(), N.max(), 100)
    if fit is not None and np.isfinite(fit.get("c", np.nan)):
        sign = "-" if fit["a"] >= 0 else "+"
        ax.semilogy(grid, fit["c"] * np.exp(-fit["a"] * grid), "-",
                    label=rf"fit ${fit['c']:.2g}\,e^{{{sign}{abs(fit['a']):.2f}N}}$")
    if paper is not None:
        ax.semilogy(grid, paper[0] * np.exp(-paper[1] * grid), "k--",
                    label=rf"paper ${paper[0]:.2g}\,e^{{-{paper[1]:.2f}N}}$")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(LogLocator(base=10, numticks=12))
    decades = np.log10(d[ok].max() / d[ok].min()) if ok.sum() > 1 else 0.0
    if decades < 2.5:  # few decades: label 2× and 5× too, or the axis may show one label only
        ax.yaxis.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0), numticks=12))
        ax.yaxis.set_minor_formatter(LogFormatterSciNotation(labelOnlyBase=False,
                                                             minor_thresholds=(np.inf, np.inf)))
    else:
        ax.yaxis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10) * 0.1, numticks=12))
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("horizon N")
    ax.set_ylabel(r"eventual deviation $\rho = |x - \bar x|$")
    ax.set_title("Scheme (ii): practical stability")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
