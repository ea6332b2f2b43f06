"""Figures (matplotlib, Agg backend when no display is set).

:func:`plot_min_time` and :func:`plot_deviation_fit` are the paper's Figure 1
(left and right); :func:`plot_adjoints` shows the adjoint invariance,
:func:`plot_lq_errors` and :func:`plot_lq_trajectories` the LQ-vs-nonlinear
comparison.  Each returns its ``matplotlib`` figure.
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["plot_lq_errors", "plot_lq_trajectories", "plot_adjoints", "plot_min_time",
           "plot_deviation_fit", "plot_feasible_sets", "plot_regret"]

_LABELS = {"x": r"$\|x_{LQ}-x\|_\infty$", "u": r"$\|u_{LQ}-u\|_\infty$",
           "lam": r"$\|\lambda_{LQ}-\lambda\|_\infty$", "mu": r"$\|\mu_{LQ}-\mu\|_\infty$"}


_GREEK = {"α": r"\alpha", "β": r"\beta", "γ": r"\gamma", "δ": r"\delta", "ε": r"\varepsilon",
          "ϵ": r"\epsilon", "ζ": r"\zeta", "η": r"\eta", "θ": r"\theta", "ϑ": r"\vartheta", "κ": r"\kappa",
          "λ": r"\lambda", "μ": r"\mu", "ν": r"\nu", "ξ": r"\xi", "π": r"\pi", "ρ": r"\rho", "σ": r"\sigma",
          "τ": r"\tau", "φ": r"\phi", "ϕ": r"\phi", "χ": r"\chi", "ψ": r"\psi", "ω": r"\omega",
          "Γ": r"\Gamma", "Δ": r"\Delta", "Θ": r"\Theta", "Λ": r"\Lambda", "Σ": r"\Sigma", "Φ": r"\Phi",
          "Ψ": r"\Psi", "Ω": r"\Omega"}
_ACCENTS = {"\u0307": r"\dot", "\u0304": r"\bar", "\u0303": r"\tilde", "\u0302": r"\hat", "\u0308": r"\ddot"}
_SYMBOL = re.compile(r"(?P<base>[^\W\d_][\u0300-\u036f]*)(?:(?P<digits>\d+)|_(?P<sub>[^\W_]+)|\[(?P<idx>\d+)\])?")


def _tex_name(name: str) -> str:
    r"""A variable name as matplotlib mathtext: ``x_A`` → ``$x_{A}$``, ``x[0]`` → ``$x_{0}$``.

    A name that is one letter (Greek letters and accents such as ``Q̇``
    included) with an optional subscript (``_A0``, ``[2]`` or trailing
    digits), possibly two of them joined by ``/``, and optionally followed
    by a description in brackets (``x_1 (density)``), is set in maths.  Any
    other name is set upright, its underscores escaped, so that no label
    shows a raw underscore.

    Examples
    --------
    >>> from lqempc.plotting import _tex_name
    >>> _tex_name("x_A"), _tex_name("x[0]"), _tex_name("Q̇_K"), _tex_name("u_1 (feed flow)")
    ('$x_{A}$', '$x_{0}$', '$\\dot{Q}_{K}$', '$u_{1}$ (feed flow)')
    >>> _tex_name("feed_rate")
    '$\\mathrm{feed\\_rate}$'
    """
    name = str(name).strip()
    m = re.fullmatch(r"(?P<sym>[^\s(]+)(?P<rest>\s+\(.*\))?", name)
    if m:
        out = []
        for part in re.split(r"(/)", m["sym"]):
            if part == "/":
                out.append("/")
                continue
            s = _SYMBOL.fullmatch(part)
            if not s:
                break
            base = s["base"][0]
            tex = _GREEK.get(base, base)
            for mark in s["base"][1:]:
                tex = f"{_ACCENTS[mark]}{{{tex}}}" if mark in _ACCENTS else tex
            sub = s["digits"] or s["sub"] or s["idx"]
            out.append(tex + (f"_{{{sub}}}" if sub else ""))
        else:
            return "$" + "".join(out) + "$" + (m["rest"] or "").replace("$", r"\$")
    esc = name.replace("\\", "").replace("$", r"\$").replace("_", r"\_").replace(" ", r"\ ")
    return rf"$\mathrm{{{esc}}}$"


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
                lab = _LABELS[k] + (" mod unobservable subspace" if k == "lam" and c.unobservable_basis is not None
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
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    if left_out:
        ax.text(1.02, 0.0, "\n".join(f"({k}) left out: {v}" for k, v in left_out.items()),
                transform=ax.transAxes, fontsize=8, va="bottom", wrap=True)
    fig.tight_layout()
    return fig


def plot_lq_trajectories(nl, lq, x_bar=None, u_bar=None, lam_bar=None, title: str = "", *,
                         x_names=None, u_names=None):
    """LQ and nonlinear trajectories of ``x``, ``u``, ``λ`` overlaid for one ``x̂``.

    Solid lines are the nonlinear OCP, dashed the LQ-OCP (same colour per
    component); dotted grey lines are ``x̄``, ``ū``, ``λ̄``.  The style key
    sits above the panels and each panel's components are named below it,
    outside the axes, so no legend covers a curve; the limits leave a margin
    so that no curve runs along the frame.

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
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    plt = _plt()
    nx, nu = nl.x.shape[1], nl.u.shape[1]
    x_names = [_tex_name(n) for n in (x_names or [f"x[{i}]" for i in range(nx)])]
    u_names = [_tex_name(n) for n in (u_names or [f"u[{i}]" for i in range(nu)])]
    fig, axs = plt.subplots(1, 3, figsize=(10.5, 4.2))
    k = np.arange(nl.x.shape[0])
    groups = ((nl.x, lq.x, x_names, x_bar, k, "x", r"state $x_k$"),
              (nl.u, lq.u, u_names, u_bar, k[:-1], "u", r"input $u_k$"),
              (nl.lam, lq.lam, [f"of {n}" for n in x_names], lam_bar, k, r"\lambda", r"adjoint $\lambda_k$"))
    for ax, (a, b, names, bar, kk, sym, ylabel) in zip(axs, groups):
        a, b = np.asarray(a, float), np.asarray(b, float)
        ref = np.zeros(a.shape[1]) if bar is None else np.broadcast_to(np.asarray(bar, float), a.shape[1:])
        # components of very different size: each is drawn as its deviation from the steady state
        # divided by its largest one, so that every curve is visible (the divisor is in the legend)
        dev = np.maximum(np.nanmax(np.abs(a - ref), axis=0), np.nanmax(np.abs(b - ref), axis=0))
        scaled = len(names) > 1 and dev.max() > 0 and dev.max() > 8 * dev.min()
        if scaled:  # a component that hardly moves is not blown up to full size
            dev = np.maximum(dev, 1e-3 * dev.max())
            a, b = (a - ref) / dev, (b - ref) / dev
            ylabel = rf"$({sym}_k - \bar {sym})/d$ per component"
        handles = []
        for i, name in enumerate(names):
            c = f"C{i % 10}"
            ax.plot(kk, a[:, i], "-", color=c, lw=1.8)
            ax.plot(kk, b[:, i], "--", color=c, lw=1.8)
            handles.append(Line2D([], [], color=c, lw=2.5, label=name + (f", $d$ = {dev[i]:.2g}" if scaled else "")))
        if scaled:
            ax.axhline(0.0, color="0.45", lw=1.0, ls=":")
        elif bar is not None:
            for v in np.atleast_1d(bar):
                ax.axhline(v, color="0.45", lw=1.0, ls=":")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.margins(x=0.03, y=0.12)  # no curve along the frame
        lo, hi = ax.get_ylim()
        if hi - lo < 1e-9 * max(1.0, abs(lo), abs(hi)):  # a constant: a readable span around it
            mid = 0.5 * (lo + hi)
            ax.set_ylim(mid - 0.05 * max(1.0, abs(mid)), mid + 0.05 * max(1.0, abs(mid)))
        if len(names) > 1:
            ax.legend(handles=handles, fontsize=9.5, loc="upper center", bbox_to_anchor=(0.5, -0.2),
                      ncol=min(len(names), 2 if scaled else 4), frameon=False, handlelength=1.5)
        elif sym == "u" and names[0] not in ("$u$", "$u_{0}$"):
            ylabel += f" ({names[0]})"
        ax.set_xlabel("$k$", fontsize=10)
        ax.set_ylabel(ylabel, fontsize=10)
        ax.grid(alpha=0.3)
    style = [Line2D([], [], color="k", lw=1.8, ls="-", label="nonlinear OCP"),
             Line2D([], [], color="k", lw=1.8, ls="--", label="LQ-OCP"),
             Line2D([], [], color="0.45", lw=1.0, ls=":", label=r"steady state $\bar x$, $\bar u$, $\bar\lambda$")]
    top = 1.0 - 0.32 / fig.get_figheight()            # under the suptitle, if any
    if title:
        fig.suptitle(title, fontsize=11, y=0.99, va="top")
        top -= 0.3 / fig.get_figheight()
    fig.legend(handles=style, loc="upper center", bbox_to_anchor=(0.5, top + 0.28 / fig.get_figheight()),
               ncol=3, fontsize=9.5, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, top + 0.12 / fig.get_figheight()), pad=0.4)
    return fig


#: one look per scheme, so that coinciding curves stay visible: scheme (i)
#: large open circles on even k under a thick line, scheme (iii) small filled
#: triangles on odd k on top, scheme (ii) squares dashed
SCHEME_STYLE = {"i": dict(color="C0", marker="o", ls="-", ms=9, mfc="none", mew=1.6, lw=3.0, zorder=2,
                          markevery=(0, 2)),
                "ii": dict(color="C1", marker="s", ls="--", ms=5, lw=1.6, zorder=3),
                "iii": dict(color="C2", marker="^", ls=":", ms=7, lw=2.0, zorder=4, markevery=(1, 2),
                            mec="k", mew=0.6)}


def _stage_axis(ax) -> None:
    """Integer ticks of the stage ``k``, margins, and a readable span around a constant curve."""
    from matplotlib.ticker import MaxNLocator

    ax.set_xlabel("$k$", fontsize=10)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.margins(x=0.04, y=0.1)
    lo, hi = ax.get_ylim()
    if hi - lo < 1e-9 * max(1.0, abs(lo), abs(hi)):  # a constant: a readable span around it
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.05 * max(1.0, abs(mid)), mid + 0.05 * max(1.0, abs(mid)))
    ax.grid(alpha=0.3)


def plot_adjoints(results: dict, lam_bar, u_bar, note: str = "", *, raw: bool = False,
                  x_names=None, u_names=None):
    """λ_k and u_k of the three schemes started at ``x̄``, with ``λ̄`` and ``ū`` drawn in.

    Schemes (i) and (iii) coincide with ``λ̄`` and ``ū`` on the paper's
    reactor; their markers alternate (open circles of (i) on even ``k``,
    filled triangles of (iii) on odd ``k``, drawn on top), so both stay
    visible.  One legend for all panels sits below them.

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
    from matplotlib.lines import Line2D

    plt = _plt()
    nx, nu = len(lam_bar), len(u_bar)
    x_names = [_tex_name(n) for n in (x_names or [f"x[{i}]" for i in range(nx)])]
    u_names = [_tex_name(n) for n in (u_names or [f"u[{i}]" for i in range(nu)])]
    n = nx + nu
    ncols = min(n, 3)
    nrows = -(-n // ncols)
    fig, axs = plt.subplots(nrows, ncols, figsize=(3.4 * ncols + 0.6, 3.1 * nrows + 1.2), squeeze=False)
    axs = axs.ravel()
    for ax in axs[n:]:
        ax.set_visible(False)
    axs = axs[:n]
    handles = {}
    for s, res in results.items():
        key = str(getattr(s, "value", s))
        st = SCHEME_STYLE.get(key, {})
        lam = getattr(res, "lam_canonical", None)
        lam = res.lam if lam is None else lam
        label = f"scheme ({key})" + (", canonical λ" if key == "i" and lam is not res.lam else "")
        k = np.arange(lam.shape[0])
        for i in range(nx):
            (h,) = axs[i].plot(k, lam[:, i], label=label, **st)
            if raw and key == "i" and lam is not res.lam:
                (hr,) = axs[i].plot(k, res.lam[:, i], color="0.6", lw=0.8, label="scheme (i), raw λ")
                handles["raw"] = hr
        ku = np.arange(res.u.shape[0])  # u_k for k = 0..N-1 only
        for j in range(nu):
            axs[nx + j].plot(ku, res.u[:, j], label=f"scheme ({key})", **st)
        handles[key] = h
    for i in range(nx):
        axs[i].axhline(lam_bar[i], color="k", lw=1.0, ls=(0, (1, 2)), zorder=1)
        axs[i].set_ylabel(rf"adjoint $\lambda_k$ of {x_names[i]}", fontsize=10)
    for j in range(nu):
        axs[nx + j].axhline(u_bar[j], color="k", lw=1.0, ls=(0, (1, 2)), zorder=1)
        name = u_names[j]
        axs[nx + j].set_ylabel(r"input $u_k$" + ("" if nu == 1 and name in ("$u$", "$u_{0}$") else f" ({name})"),
                               fontsize=10)
    for ax in axs:
        _stage_axis(ax)
    handles["bar"] = Line2D([], [], color="k", lw=1.0, ls=(0, (1, 2)),
                            label=r"steady state $\bar\lambda$, $\bar u$")
    h = fig.get_figheight()
    fig.suptitle(r"Open-loop solutions from $\hat x = \bar x$: adjoints and inputs", fontsize=11,
                 y=1 - 0.05 / h, va="top")
    bottom = (0.3 if note else 0.0) / h
    fig.legend(handles=list(handles.values()), loc="lower center", bbox_to_anchor=(0.5, bottom),
               ncol=len(handles), fontsize=9.5, frameon=False)
    if note:
        fig.text(0.5, 0.08 / h, note, ha="center", va="bottom", fontsize=8.5, wrap=True)
    fig.tight_layout(rect=(0, bottom + 0.34 / h, 1, 1 - 0.2 / h), pad=0.5)
    return fig


def plot_min_time(points, values, tol: float, N_max: int, x_bar=None, labels=None, *, sampling: str = "",
                  n_reach: "int | None" = None):
    """Figure 1 left: the minimal horizon ``N_x̄⁰(x̂)`` of scheme (i) over initial states.

    A discrete colour scale for the integer ``N``, with ticks at the values
    that occur; one value only gets a legend entry instead of a colour bar.
    A state at ``x̄`` (``N = 0``) is the star.  States from which ``x̄`` is
    not reachable within ``N_max`` are red crosses; the legend sits outside
    the data.  One state: ``N`` against ``x̂`` with integer ticks.  More than
    two states: the pairwise projections (up to three panels), each marker
    one sample, with the sample count in the title.

    Parameters
    ----------
    n_reach : int, optional
        The number of states that reach ``x̄`` to print in the title (the
        study passes its report's count, so that the title and Table 1 say
        the same); by default the finite ``values`` are counted.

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

    plt = _plt()
    pts = np.asarray(points, float)
    vals = np.array([np.nan if v is None else v for v in values], float)
    nx = pts.shape[1]
    labels = [_tex_name(n) for n in (labels or [f"x[{i}]" for i in range(nx)])]
    feas = np.isfinite(vals)
    n_reach = int(feas.sum()) if n_reach is None else int(n_reach)
    title = (rf"Scheme (i): minimal horizon $N^0_{{\bar x}}(\hat x)$, $|x_N-\bar x|_\infty \leq$ {tol:.0e}; "
             rf"{n_reach} of {len(vals)} states reach $\bar x$")
    unreach = rf"$\bar x$ not reachable with $N \leq {N_max}$"
    if nx == 1:
        return _min_time_line(plt, pts, vals, feas, N_max, x_bar, labels, title, unreach)
    pairs = [(0, 1)] if nx == 2 else [(0, 1), (0, 2), (1, 2)]
    fig, axs = plt.subplots(1, len(pairs), figsize=(4.3 * len(pairs) + 1.4, 4.6), squeeze=False,
                            layout="constrained")
    axs = axs[0]
    # a state at x̄ itself (N = 0) is the star, not a colour
    at_bar = feas & (vals == 0) if x_bar is not None else np.zeros_like(feas)
    coloured = feas & ~at_bar
    used = np.unique(vals[coloured]).astype(int)
    # every integer between the smallest and largest N gets a band, present or not, so equal steps
    # of N are equal steps of the colour bar; ticks only at the values that occur
    levels = np.arange(used.min(), used.max() + 1) if used.size else np.array([0])
    bounds = np.concatenate([levels - 0.5, [levels[-1] + 0.5]])
    cmap = plt.get_cmap("viridis", max(len(levels), 2))
    norm = BoundaryNorm(bounds, cmap.N)
    sc = None
    for ax, (i, j) in zip(axs, pairs):
        if coloured.any():
            sc = ax.scatter(pts[coloured, i], pts[coloured, j], c=vals[coloured], cmap=cmap, norm=norm, s=34,
                            marker="s", edgecolors="none")
        if (~feas).any():
            ax.scatter(pts[~feas, i], pts[~feas, j], marker="x", c="red", s=18, lw=0.8)
        if x_bar is not None:
            ax.plot(x_bar[i], x_bar[j], "k*", ms=12)
        ax.set_xlabel(labels[i])
        ax.set_ylabel(labels[j])
        ax.grid(alpha=0.2)
    _min_time_keys(fig, axs, sc, used, cmap, norm, feas, at_bar, x_bar, unreach)
    note = (f"\npairwise projections of {len(vals)} samples" + (f" ({sampling})" if sampling else "")
            + "; each marker is one sample") if nx > 2 else ""
    fig.suptitle(title + note, fontsize=9.5)
    return fig


def _min_time_line(plt, pts, vals, feas, N_max, x_bar, labels, title, unreach):
    """:func:`plot_min_time` for one state: ``N`` against ``x̂`` with integer ticks."""
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(pts[feas, 0], vals[feas], "s", ms=5, label=r"$N^0_{\bar x}(\hat x)$")
    if (~feas).any():
        ax.plot(pts[~feas, 0], np.full((~feas).sum(), N_max + 1), "x", c="red", ms=7,
                label=unreach + f" (drawn at {N_max + 1})")
    if x_bar is not None:
        ax.axvline(x_bar[0], color="k", ls=":", lw=0.8, label=r"$\bar x$")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(f"initial state {labels[0]}")
    ax.set_ylabel(r"$N^0_{\bar x}(\hat x)$")
    ax.set_title(title, fontsize=8.5)
    ax.legend(fontsize=8.5, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _min_time_keys(fig, axs, sc, used, cmap, norm, feas, at_bar, x_bar, unreach) -> None:
    """The colour bar (several values of ``N``) or legend entries (one value), the crosses and the star."""
    from matplotlib.lines import Line2D

    handles = []
    if sc is not None and used.size > 1:
        ticks = used[::int(np.ceil(used.size / 15))]
        cb = fig.colorbar(sc, ax=list(axs), ticks=ticks, pad=0.02)
        cb.set_label(r"$N^0_{\bar x}(\hat x)$")
        cb.minorticks_off()
        cb.ax.tick_params(labelsize=8)
    elif sc is not None:
        handles.append(Line2D([], [], ls="", marker="s", ms=7, color=cmap(norm(used[0])),
                              label=rf"$N^0_{{\bar x}}(\hat x) = {used[0]}$"))
    if (~feas).any():
        handles.append(Line2D([], [], ls="", marker="x", ms=6, mew=0.8, color="red", label=unreach))
    if x_bar is not None:
        handles.append(Line2D([], [], ls="", marker="*", ms=11, color="k",
                              label=r"$\bar x$" + (r" ($N = 0$)" if at_bar.any() else "")))
    if handles:
        fig.legend(handles=handles, fontsize=9, loc="outside lower center", ncol=len(handles), frameon=False)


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
    ax.set_xlabel("horizon $N$")
    ax.set_ylabel(r"eventual deviation $\rho = |x - \bar x|$")
    ax.set_title("Scheme (ii): practical stability")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_feasible_sets(outline: dict, path=None, N_max: "int | None" = None):
    """Figure 1 (left) of the paper carried further: scheme (i)'s LQ feasible sets for several N, nested, with
    the set of (ii)/(iii) and the viability kernel (``outline`` from the study's "feasible sets" stage).

    Examples
    --------
    >>> import lqempc as lq
    >>> from lqempc.plotting import plot_feasible_sets
    >>> prob = lq.models.cstr()
    >>> S = {str(N): lq.feasible_set(prob, N, "i").boundary().tolist() for N in (1, 3)}
    >>> box = lq.feasible_set(prob, 3, "ii").boundary().tolist()
    >>> fig = plot_feasible_sets({"i": S, "ii_iii": box, "kernel": box, "x_bar": [0.5, 0.5],
    ...                           "names": ["x_A", "x_B"]}, N_max=3)
    >>> [t.get_text() for t in fig.axes[0].get_legend().get_texts()][:3]
    ['(ii)/(iii), N = 3', 'viability kernel', '(i), N = 1']
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.2, 4.4))
    poly = lambda v: np.asarray(v, float).reshape(-1, 2)
    for key, style, label in (("ii_iii", dict(color="0.85", zorder=1),
                               "(ii)/(iii)" + (f", N = {N_max}" if N_max else "")),
                              ("kernel", dict(color="none", edgecolor="k", hatch="//", zorder=2),
                               "viability kernel")):
        V = poly(outline[key])
        if len(V) >= 3:
            ax.fill(V[:, 0], V[:, 1], label=label, **style)
    cmap = plt.get_cmap("viridis")
    Ns = sorted(int(n) for n in outline["i"])
    for j, N in enumerate(Ns):
        V = poly(outline["i"][str(N)])
        c = cmap(j / max(1, len(Ns) - 1))
        if len(V) >= 3:
            ax.fill(V[:, 0], V[:, 1], facecolor="none", edgecolor=c, lw=1.6, zorder=3 + j, label=f"(i), N = {N}")
        elif len(V) == 2:  # a segment: offset in width so that nested segments stay visible
            ax.plot(V[:, 0], V[:, 1], color=c, lw=2 + 1.5 * (len(Ns) - j), solid_capstyle="butt",
                    zorder=3 + j, label=f"(i), N = {N}")
        elif len(V) == 1:
            ax.plot(V[0, 0], V[0, 1], "o", color=c, zorder=3 + j, label=f"(i), N = {N}")
    xb = outline["x_bar"]
    ax.plot(xb[0], xb[1], "r*", ms=12, zorder=20, label=r"$\bar x$")
    names = outline.get("names") or ["x[0]", "x[1]"]
    ax.set_xlabel(_tex_name(names[0]))
    ax.set_ylabel(_tex_name(names[1]))
    ax.set_title("feasible sets of the LQ approximation" + (f"\n(a slice {outline['slice']})"
                                                             if outline.get("slice") else ""))
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8, frameon=False)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=130, bbox_inches="tight")
        plt.close(fig)
    return fig


def plot_regret(summary: list, path=None):
    """Closed-loop regret against N, one curve per scheme (mean and worst over the initial states).

    A regret at or below 0 is the solvers' tolerance (the benchmark is a lower bound): on a log axis it is drawn
    hollow, at the bottom of the axis, and said so in the legend.

    Examples
    --------
    >>> from lqempc.plotting import plot_regret
    >>> fig = plot_regret([{"scheme": "ii", "N": n, "mean": 10.0 / n, "worst": 12.0 / n, "count": 2}
    ...                    for n in (1, 2, 5)])
    >>> fig.axes[0].get_xlabel()
    'horizon N'
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.4, 3.8))
    colors = {"i": "C0", "ii": "C1", "iii": "C2"}
    rows = {s: sorted((r for r in summary if r["scheme"] == s and r["count"]), key=lambda r: r["N"])
            for s in ("i", "ii", "iii")}
    vals = np.array([r[k] for rs in rows.values() for r in rs for k in ("mean", "worst")], float)
    pos = vals[vals > 0]
    log = pos.size > 0 and pos.max() / pos.min() > 100
    floor = 0.3 * pos.min() if pos.size else 1.0
    hollow = False
    for s, rs in rows.items():
        if not rs:
            continue
        N = np.array([r["N"] for r in rs])
        for key, style in (("worst", "o-"), ("mean", "s--")):
            v = np.array([r[key] for r in rs], float)
            low = v <= 0
            hollow |= bool(low.any()) and log
            shown = np.where(low, floor, v) if log else v
            ax.plot(N, shown, style, color=colors[s], alpha=1.0 if key == "worst" else 0.6, label=f"({s}) {key}")
            if log and low.any():
                ax.plot(N[low], shown[low], "o", mfc="white", mec=colors[s], zorder=5)
    if log:
        ax.set_yscale("log")
    if hollow:
        ax.plot([], [], "o", mfc="white", mec="0.3", label="≤ 0 (solver tolerance)")
    Ns = sorted({r["N"] for rs in rows.values() for r in rs})
    ax.set_xticks(Ns)
    ax.set_xlabel("horizon N")
    ax.set_ylabel("regret (cost units)")
    ax.set_title("closed-loop economic regret against the best T-step input")
    ax.legend(fontsize=8, ncol=2, frameon=False)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=130, bbox_inches="tight")
        plt.close(fig)
    return fig
