"""What a reader sees in the study's figures (issue 21, items 15–17).

Figure 1 left counts the states that reach x̄ as Table 1 does, and its colour
bar marks only values that occur; the adjoint figure keeps scheme (iii)
visible where it coincides with scheme (i); the LQ-vs-nonlinear trajectories
keep every curve off the frame and every legend off the curves; no label
shows a raw underscore.
"""

from __future__ import annotations

import concurrent.futures
import re
import types

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.text import Text  # noqa: E402

import lqempc as lq  # noqa: E402
from lqempc import plotting  # noqa: E402
from lqempc.study import figures  # noqa: E402


def raw_underscores(s: str) -> bool:
    """Whether ``s`` shows an underscore as such: one outside ``$…$`` maths (an escaped ``\\_`` is meant)."""
    plain = re.sub(r"\$[^$]*\$", "", s)
    return "_" in plain.replace("\\_", "")


def texts(fig) -> list:
    return [t.get_text() for t in fig.findobj(Text) if t.get_text()]


def legend_texts(fig) -> list:
    return [t.get_text() for leg in fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
            for t in leg.get_texts()]


@pytest.mark.parametrize("s,raw", [("x_A", True), ("$x_A$", False), ("λ_k component of x_A", True),
                                   (r"$\mathrm{feed\_rate}$", False), ("u (u_k)", True), ("input $u_k$", False)])
def test_the_underscore_check(s, raw):
    assert raw_underscores(s) is raw


@pytest.mark.parametrize("name", ["x_A", "x[0]", "Q̇_K", "ϑ_K", "F/V_R", "u_1 (feed flow)", "X2", "feed_rate",
                                  "x (capital)", "c_A0"])
def test_state_names_become_maths(name):
    tex = plotting._tex_name(name)
    assert tex.startswith("$") and not raw_underscores(tex)
    fig = Figure()
    fig.text(0, 0, tex)
    fig.canvas.draw()  # mathtext parses it


# --- Figure 1 left ----------------------------------------------------------------------------------------

def _grid(values):
    g = np.array([[a, b] for a in np.linspace(0, 1, 5) for b in np.linspace(0, 1, 5)])
    return g, [values.get(i) for i in range(len(g))]


def test_fig1_left_colour_bar_ticks_only_values_that_occur():
    pts, vals = _grid({0: 2, 3: 5, 7: 5, 12: 0, 20: 9})  # 12 is x̄ = [0.5, 0.5], N = 0
    fig = plotting.plot_min_time(pts, vals, 1e-6, 20, x_bar=[0.5, 0.5], labels=["x_A", "x_B"])
    cbar_ax = fig.axes[-1]
    ticks = {int(round(t)) for t in cbar_ax.get_yticks()
             if cbar_ax.get_ylim()[0] <= t <= cbar_ax.get_ylim()[1]}
    assert ticks and ticks <= {2, 5, 9}  # not 0 (x̄ is the star), not 3, 4, 6, 7, 8
    assert ticks == {2, 5, 9}
    assert "5 of 25 states reach" in fig._suptitle.get_text()
    assert any(r"$\bar x$ ($N = 0$)" in t for t in legend_texts(fig))
    assert not any(raw_underscores(t) for t in texts(fig))
    assert fig.axes[0].get_xlabel() == "$x_{A}$" and fig.axes[0].get_ylabel() == "$x_{B}$"


def test_fig1_left_one_value_has_no_colour_bar():
    pts, vals = _grid({0: 6, 24: 6})
    fig = plotting.plot_min_time(pts, vals, 1e-6, 20, x_bar=[0.5, 0.5])
    assert len(fig.axes) == 1  # no colour bar axes
    assert any("= 6$" in t for t in legend_texts(fig))


def test_fig1_left_title_counts_as_table1(quick_report):
    _, rep = quick_report
    prob = lq.models.cstr()
    ctx = types.SimpleNamespace(rep=rep, prob=prob, ss=types.SimpleNamespace(x=np.array(rep["steady_state"]["x"])),
                                settings=types.SimpleNamespace(**rep["settings"]))
    fig = figures._fig1_left(ctx, None)
    t1 = rep["table1"]["i"]
    m = re.search(r"(\d+) of (\d+) states reach", fig._suptitle.get_text())
    assert m, fig._suptitle.get_text()
    assert (int(m[1]), int(m[2])) == (t1["feasible_states"], t1["sampled_states"])
    assert int(m[1]) == figures.reach_count(rep, rep["settings"]["tol"])
    # without Table 1 (its stage not run) the same number comes from the tolerance table
    assert figures.reach_count({k: v for k, v in rep.items() if k != "table1"}, rep["settings"]["tol"]) == int(m[1])


# --- the adjoint figure --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def reactor():
    prob = lq.models.cstr()
    return prob, lq.solve_steady_state(prob)


def test_adjoints_scheme_iii_stays_visible_on_scheme_i(reactor):
    prob, ss = reactor
    inv = lq.adjoint_invariance(prob, 10, steady_state=ss)
    fig = plotting.plot_adjoints(inv, ss.lam, ss.u, x_names=prob.x_names, u_names=prob.u_names)
    for ax in fig.axes:
        by = {ln.get_label(): ln for ln in ax.get_lines()}
        i = next(ln for lab, ln in by.items() if lab.startswith("scheme (i)"))
        iii = by["scheme (iii)"]
        assert np.allclose(i.get_ydata(), iii.get_ydata())  # the reactor: they coincide
        assert i.get_marker() != iii.get_marker() and iii.get_zorder() > i.get_zorder()
        # markers on different k: (i) on even, (iii) on odd
        n = len(i.get_xdata())
        on = lambda ln: set(np.arange(n)[slice(ln.get_markevery()[0], None, ln.get_markevery()[1])])
        assert on(i) and on(iii) and not on(i) & on(iii)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert not any(raw_underscores(t) for t in texts(fig))
    assert labels[-1] == r"input $u_k$" and r"$x_{A}$" in labels[0]


# --- LQ and nonlinear trajectories ---------------------------------------------------------------------------

def _boxes_overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.parametrize("model", ["cstr", "van_de_vusse"])
def test_trajectories_keep_curves_off_the_frame_and_legends_off_the_curves(model):
    prob = getattr(lq.models, model)()
    ss = lq.solve_steady_state(prob)
    lo, hi = prob.finite_box()
    span = hi[:prob.nx] - lo[:prob.nx]
    x0 = np.clip(ss.x + 0.15 * span * np.array([1.0] + [-1.0] * (prob.nx - 1)), prob.x_lb, prob.x_ub)
    nl = lq.solve_ocp(prob, x0, 10, "iii", steady_state=ss)
    lqs = lq.solve_lq_ocp(lq.linearize(prob, ss), x0, 10, "iii")
    fig = plotting.plot_lq_trajectories(nl, lqs, ss.x, ss.u, ss.lam, title="t", x_names=prob.x_names,
                                        u_names=prob.u_names)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        y0, y1 = ax.get_ylim()
        pad = 0.04 * (y1 - y0)
        for ln in ax.get_lines():
            y = np.asarray(ln.get_ydata(), float)
            assert np.all(y > y0 + pad) and np.all(y < y1 - pad), (ax.get_ylabel(), ln.get_label())
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends
    for leg in legends:
        box = leg.get_window_extent(renderer)
        assert not any(_boxes_overlap(box, ax.get_window_extent(renderer)) for ax in fig.axes)
        assert min(t.get_fontsize() for t in leg.get_texts()) >= 9
    assert not any(raw_underscores(t) for t in texts(fig))


# --- drawing on the study's executor ---------------------------------------------------------------------

class _BrokenExecutor(concurrent.futures.Executor):
    def submit(self, fn, *args, **kwargs):
        raise concurrent.futures.BrokenExecutor("a worker died")


def test_figures_are_drawn_here_when_the_executor_fails(quick_report, tmp_path):
    """A broken executor (a dead worker, a lost cluster) loses no figure: they are drawn in the driver, the
    same PNGs as drawn without an executor."""
    _, rep = quick_report
    prob = lq.models.cstr()
    ss = lq.solve_steady_state(prob)

    def ctx(out, executor):
        (tmp_path / out).mkdir()
        return types.SimpleNamespace(rep=rep, prob=prob, ss=ss, settings=types.SimpleNamespace(**rep["settings"]),
                                     paper=True, out=tmp_path / out, executor=executor)

    a, b = ctx("serial", None), ctx("broken", _BrokenExecutor())
    drawn_a, failed_a = figures.study_figures(a)
    drawn_b, failed_b = figures.study_figures(b)
    assert set(drawn_a) == {n for n, _, _ in figures.FIGURES} and not failed_a
    assert drawn_b == drawn_a and not failed_b
    for name in drawn_a:
        assert (b.out / f"{name}.png").read_bytes() == (a.out / f"{name}.png").read_bytes()
