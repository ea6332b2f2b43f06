"""The paper's study end to end: ``lqempc reproduce`` and ``lqempc analyze``.

:func:`run_study` runs the stages of :mod:`lqempc.study` for one model and
writes ``report.json``, ``report.md`` (:mod:`lqempc.report`) and the figures
(:mod:`lqempc.study.figures`); with ``paper=True`` (the reactor) the paper's
numbers are put beside the computed ones.  Every stage runs on its own: one
that fails is recorded as "not computed" with its reason, and the rest still
run.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..exceptions import StudyError
from ..model.problem import EconomicOCP
from ..report import PAPER, render_html, render_markdown, table1_markdown

__all__ = ["StudySettings", "run_study", "reproduce", "PAPER", "versions", "table1_markdown",
           "render_markdown"]


@dataclass
class StudySettings:
    """Everything needed to rerun a study (stored in ``report.json``)."""

    N: int = 10
    grid: int = 21
    N_max: int = 30
    tol: float = 1e-6
    tol_sweep: tuple = (1e-4, 1e-2)
    N_ii: tuple = tuple(range(1, 21))
    N_iii: tuple = (1, 2, 3, 4, 5)
    n_states: int = 4
    seed: int = 0
    steps: int = 400
    fixed_point_tol: float = 1e-10
    rho: float = 1e-8
    rho_ii: float = 0.1
    radii: int = 8
    workers: int = 0
    quick: bool = False
    samples: Optional[int] = None
    sobol: int = 48
    cl_states_i: int = 20
    periods: tuple = tuple(range(1, 21))
    turnpike_N: tuple = (10, 20, 40, 80)
    sized: str = ""

    @classmethod
    def make(cls, quick: bool = False, workers: int = 0, N: Optional[int] = None,
             samples: Optional[int] = None, periods=None) -> "StudySettings":
        """Defaults of the full study, or of ``--quick``; ``samples`` overrides the sample count,
        ``periods`` the periods searched for a cheaper periodic operation (``"1:20"``, a range, …).

        Up to two states the initial states are a regular grid (``grid`` points
        per axis); beyond, ``sobol`` scrambled Sobol points: the budget does
        not grow with ``nx``.
        """
        s = cls(quick=quick, workers=workers, samples=samples)
        if quick:
            s.grid, s.N_max, s.tol_sweep, s.sobol, s.cl_states_i = 11, 20, (1e-2,), 16, 5
            s.N_ii, s.N_iii, s.n_states, s.steps, s.radii = tuple(range(1, 9)), (1, 2), 2, 300, 5
            s.periods = tuple(range(1, 11))
        if periods is not None:
            from ..periodic import as_periods

            s.periods = as_periods(periods)
        if N is not None:
            s.N = int(N)
        return s

    def sized_to(self, prob: EconomicOCP) -> "StudySettings":
        """These settings, or fewer samples and horizons where each OCP solve is expensive.

        A composed model (``evaluation="compose"``, a large sampled map) costs seconds per
        nonlinear OCP solve, so the sampled sweeps, the closed loops and the periodic search are
        thinned to a bounded count; the reduction is recorded in ``sized`` and named in the report.
        Settings a user chose (``samples``, ``periods``) are kept.

        Notes
        -----
        With ``n`` initial states, ``|N_ii| + |N_iii|`` horizons and ``T`` closed-loop steps, the
        horizon study costs about ``n (|N_ii| + |N_iii|) T`` OCP solves (warm-started, a few
        Newton steps each); the reduced settings keep that below a few hundred.
        """
        if getattr(prob, "evaluation", "expand") != "compose" or self.sized:
            return self
        from dataclasses import replace

        thin = lambda Ns, k: tuple(Ns[:: max(1, -(-len(Ns) // k))])
        new = replace(self, sobol=min(self.sobol, 4), cl_states_i=min(self.cl_states_i, 1),
                      n_states=min(self.n_states, 1), N_ii=thin(self.N_ii, 4), N_iii=self.N_iii[:2],
                      steps=min(self.steps, 40), tol_sweep=(), radii=min(self.radii, 4),
                      N_max=min(self.N_max, 10), turnpike_N=tuple(n for n in self.turnpike_N if n <= 20))
        if self.samples is None:
            new = replace(new, samples=2)
        if tuple(self.periods) == tuple(type(self)().periods) or tuple(self.periods) == tuple(range(1, 11)):
            new = replace(new, periods=tuple(range(1, 5)))
        what = ", ".join(f"{k} {getattr(self, k)!r} → {getattr(new, k)!r}" for k in
                         ("samples", "sobol", "n_states", "cl_states_i", "N_ii", "N_iii", "steps", "radii",
                          "N_max", "tol_sweep", "periods", "turnpike_N") if getattr(self, k) != getattr(new, k))
        return replace(new, sized=(f"composed model ({prob.nx} states): each nonlinear OCP solve costs seconds, "
                                   f"so the study is thinned ({what})"))

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["N_ii"], d["N_iii"], d["tol_sweep"] = list(self.N_ii), list(self.N_iii), list(self.tol_sweep)
        d["periods"] = list(self.periods)
        d["turnpike_N"] = list(self.turnpike_N)
        return d


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("lqempc", "casadi", "osqp", "clarabel", "cvxpy", "control", "numpy", "scipy",
                "matplotlib", "tqdm", "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


#: settings that do not change the results (a resumed study may differ in them)
_NEUTRAL = ("workers",)


def _identity(prob: EconomicOCP, st: StudySettings, paper: bool) -> dict:
    d = {k: v for k, v in st.to_dict().items() if k not in _NEUTRAL}
    return {**d, "model": prob.name, "nx": prob.nx, "nu": prob.nu, "paper": paper,
            "sample_box": None if prob.sample_box is None else [np.asarray(v, dtype=object).tolist()
                                                                 for v in prob.sample_box]}


def _load_resume(out: Path, ident: dict) -> dict:
    from . import check_stores, load_report

    rep = load_report(out)
    old = rep.get("study", {})
    diff = [k for k in sorted(set(old) | set(ident)) if json.dumps(old.get(k)) != json.dumps(ident.get(k))]
    if diff:
        desc = ", ".join(f"{k}: {old.get(k)!r} there, {ident.get(k)!r} now" for k in diff[:4])
        raise StudyError(f"--resume: {out}/report.json is a different study ({desc})")
    check_stores(out)
    return rep


def run_study(prob: EconomicOCP, out: "str | Path", settings: Optional[StudySettings] = None, *,
              paper: bool = False, quiet: bool = False, resume: bool = False, verbose: bool = False,
              scheduler: Optional[str] = None) -> dict:
    """Run the full study for ``prob`` and write the report into ``out``.

    Parameters
    ----------
    prob : EconomicOCP
    out : path
        Output folder (created; must be writable).
    settings : StudySettings, optional
    paper : bool
        Put the paper's numbers beside the computed ones (the reactor).
    quiet : bool
        No progress output.
    resume : bool
        Continue the study in ``out`` from its ``report.json`` (and the sweeps'
        SQLite stores): finished stages are kept, the others run.  A report of
        a different study is refused.
    verbose : bool
        Show CasADi's and the solvers' messages instead of counting them.
    scheduler : str, optional
        Address of a Dask ``distributed`` scheduler: the sweeps run on its
        workers instead of a local process pool (the results are the same).

    Returns
    -------
    dict
        The content of ``report.json``; ``rep["stages"]`` says which stages
        were computed, and ``rep["not_computed"]`` lists the others.

    Raises
    ------
    StudyError
        When ``out`` cannot be written, is in use by another run, ``resume``
        finds another study or a damaged file, or ``scheduler`` cannot be
        reached.
    """
    from . import check_writable, study_lock

    st = (settings or StudySettings()).sized_to(prob)
    out = Path(out)
    check_writable(out)
    with study_lock(out, f"a study of {prob.name}"):
        rep = _run_locked(prob, out, st, paper=paper, quiet=quiet, resume=resume, verbose=verbose,
                          scheduler=scheduler)
    return rep


def _start(prob: EconomicOCP, out: Path, st: StudySettings, paper: bool, resume: bool) -> tuple[dict, set]:
    """The report to fill: a resumed one (checked), or a new one (the old sweep stores removed)."""
    ident = _identity(prob, st, paper)
    if resume:
        rep = _load_resume(out, ident)
        done = {k for k, v in rep.get("stages", {}).items() if v.get("status") == "done"}
    else:
        for f in out.glob("sweep_*.sqlite"):
            f.unlink()
        rep, done = {"model": prob.name, "study": ident}, set()
    rep["versions"] = versions()
    rep["names"] = {"x": list(prob.x_names), "u": list(prob.u_names)}
    rep["settings"] = {**st.to_dict(), "model": prob.name, "paper": paper}
    if paper:
        rep["paper"] = PAPER
    return rep, done


def _run_locked(prob, out: Path, st: StudySettings, *, paper, quiet, resume, verbose, scheduler) -> dict:
    from ..loops.parallel import study_executor
    from . import STAGES, StudyContext, quiet_solvers, restore, run_stages, write_report, write_text

    t_start = time.perf_counter()
    rep, done = _start(prob, out, st, paper, resume)
    rep["executor"] = {"scheduler": scheduler} if scheduler else {"workers": st.workers or os.cpu_count() or 1}
    with study_executor(st.workers or os.cpu_count() or 1, scheduler) as ex:
        ctx = StudyContext(prob=prob, settings=st, out=out, paper=paper, quiet=quiet, executor=ex, rep=rep)
        write_report(out, rep)
        with quiet_solvers(verbose) as noise:
            ctx.noise = noise
            if resume:
                restore(ctx)
            run_stages(ctx, STAGES, done)
    prev = rep.get("timing", {}).get("total_s", 0.0) if resume else 0.0
    rep["timing"] = {"total_s": round(prev + time.perf_counter() - t_start, 2),
                     "stages_s": {k: v.get("time_s") for k, v in rep["stages"].items()}}
    rep["not_computed"] = [k for k, v in rep["stages"].items() if v.get("status") != "done"]
    write_report(out, rep)
    md = render_markdown(rep, paper)
    write_text(out / "report.md", md)
    write_text(out / "report.html", render_html(md, out, title=f"lqempc report: {prob.name}"))
    return rep


def reproduce(out: "str | Path" = "lqempc-report", *, quick: bool = False, workers: int = 0,
              quiet: bool = False, resume: bool = False, verbose: bool = False,
              scheduler: Optional[str] = None) -> dict:
    """Reproduce the paper's study for its reactor (:func:`lqempc.models.cstr`)."""
    from ..models import cstr

    return run_study(cstr(), out, StudySettings.make(quick=quick, workers=workers), paper=True, quiet=quiet,
                     resume=resume, verbose=verbose, scheduler=scheduler)
